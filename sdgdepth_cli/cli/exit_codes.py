"""The exit statuses of every ``sdgdepth`` command, and the outcomes that end a command with them.

Commands report, then raise :class:`SomeFailed` or :class:`GateFailed`; the boundary in
:mod:`sdgdepth_cli.cli.main` turns these, :class:`~sdgdepth_cli.errors.InputError` and every
other exception into one of the codes below, so the same mistake gets the same code everywhere.
"""

from __future__ import annotations

from enum import IntEnum


class ExitCode(IntEnum):
    """What a command's exit status means (documented in the README and in every ``--help``)."""

    OK = 0
    FATAL = 1         # nothing (more) could be done: bad input file or value, unwritable output, internal error
    USAGE = 2         # bad command line (click's own code for usage errors)
    SOME_FAILED = 3   # some frames or files failed (listed); the others were written
    GATE = 4          # score: a --fail-if condition holds
    INTERRUPTED = 130  # Ctrl-C or SIGTERM; finished files are kept


EXIT_STATUS_HELP = ("Exit status: 0 ok; 1 fatal error (bad input, unwritable output); 2 bad command line; "
                    "3 some frames or files failed, the others were written; 4 a --fail-if condition "
                    "holds (score); 130 interrupted. Add --debug before the command for a traceback.")


class SomeFailed(Exception):
    """The command did part of its work; the failures have been reported."""

    def __init__(self, failed: int) -> None:
        self.failed = failed
        super().__init__(f"{failed} failed")


class GateFailed(Exception):
    """A ``score --fail-if`` condition holds; the conditions have been reported."""
