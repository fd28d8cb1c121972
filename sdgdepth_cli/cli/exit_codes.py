"""The exit statuses of every ``sdgdepth`` command, and the outcomes that end a command with them.

Commands report, then raise :class:`SomeFailed` or :class:`GateFailed`; the boundary in
:mod:`sdgdepth_cli.cli.main` turns these, :class:`~sdgdepth_cli.core.errors.InputError` and every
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


MEANINGS = {
    ExitCode.OK: "ok",
    ExitCode.FATAL: "fatal error (bad input, unwritable output)",
    ExitCode.USAGE: "bad command line",
    ExitCode.SOME_FAILED: "some frames or files failed, the others were written",
    ExitCode.GATE: "a --fail-if condition holds",
    ExitCode.INTERRUPTED: "interrupted",
}
"""What each status means, as the ``--help`` footers say it."""


def exit_status_help(*outcomes: ExitCode) -> str:
    """The ``--help`` footer of a command: the statuses every command has, and its own ``outcomes``
    (SOME_FAILED, GATE) among them."""
    codes = sorted({ExitCode.OK, ExitCode.FATAL, ExitCode.USAGE, ExitCode.INTERRUPTED, *outcomes})
    listed = "; ".join(f"{int(code)} {MEANINGS[code]}" for code in codes)
    return f"Exit status: {listed}. Add --debug before the command for a traceback."


EXIT_STATUS_HELP = exit_status_help(*ExitCode)
"""The footer of ``sdgdepth --help``: every status of every command."""


class SomeFailed(Exception):
    """The command did part of its work; the failures have been reported."""

    def __init__(self, failed: int) -> None:
        self.failed = failed
        super().__init__(f"{failed} failed")


class GateFailed(Exception):
    """A ``score --fail-if`` condition holds; the conditions have been reported."""
