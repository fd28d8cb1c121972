"""The ``sdgdepth`` command group and its one error boundary; each subcommand lives in its own module.

Every subcommand runs inside :meth:`Boundary.invoke`, which maps what the command raises to one
line on stderr (values longer than a file name shortened, :func:`~sdgdepth_cli.core.errors.shorten`)
and one exit status of :class:`~sdgdepth_cli.cli.exit_codes.ExitCode`:

===============================================  =========================================
:class:`~sdgdepth_cli.core.errors.InputError`         1, ``Error: <file>: <problem>``
``OSError`` (a full disk, permissions)           1, ``Error: <file>: <reason>``
any other exception (a bug)                      1, one line; ``--debug`` shows the traceback
click usage errors                               2 (click's own handling)
:class:`~sdgdepth_cli.cli.exit_codes.SomeFailed`  3 (the command listed the failures)
:class:`~sdgdepth_cli.cli.exit_codes.GateFailed`  4 (``score --fail-if``)
Ctrl-C, SIGTERM                                  130
===============================================  =========================================
"""

from __future__ import annotations

import os
import signal
import sys
import threading
from typing import Any, NoReturn

import click

from sdgdepth_cli.cli.exit_codes import EXIT_STATUS_HELP, ExitCode, GateFailed, SomeFailed
from sdgdepth_cli.core.errors import InputError, shorten
from sdgdepth_cli.core.version import __version__
from sdgdepth_cli.runtime.heap import prefer_huge_pages

INTERRUPTED_MESSAGE = "interrupted: finished files are kept; rerun the same command to resume (train: with --resume)"
INTERRUPTED_MESSAGES = {
    "export": "interrupted: nothing was written (a file already there is kept); rerun the same command to export again",
}
"""Commands whose interruption leaves nothing to resume, and what to tell their users instead."""


def _interrupt(signum: int, frame: object) -> NoReturn:
    """SIGTERM (``kill``, schedulers' time limits) stops a command as Ctrl-C does."""
    raise KeyboardInterrupt


def _quiet_opencv() -> None:
    """Keep OpenCV's own ``[ WARN ]`` log lines from the user: every problem is reported by us."""
    os.environ.setdefault("OPENCV_LOG_LEVEL", "ERROR")  # read when cv2 is first imported
    if "cv2" in sys.modules:
        cv2 = sys.modules["cv2"]
        cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR)


def describe(exc: BaseException, command: str | None = None) -> tuple[ExitCode, str | None]:
    """The exit status and the one line to print (None: the command reported it) for ``exc``,
    raised by subcommand ``command``."""
    if isinstance(exc, SomeFailed):
        return ExitCode.SOME_FAILED, None
    if isinstance(exc, GateFailed):
        return ExitCode.GATE, None
    if isinstance(exc, KeyboardInterrupt):
        return ExitCode.INTERRUPTED, INTERRUPTED_MESSAGES.get(command or "", INTERRUPTED_MESSAGE)
    if isinstance(exc, InputError):
        return ExitCode.FATAL, f"Error: {exc}"
    if isinstance(exc, OSError) and exc.strerror:
        where = exc.filename if exc.filename is not None else "output"
        return ExitCode.FATAL, f"Error: {shorten(str(where))}: {shorten(exc.strerror)}"
    reason = " ".join(str(exc).split())[:300] or "no message"
    return ExitCode.FATAL, f"Error: internal error ({type(exc).__name__}: {reason}); rerun with --debug for the traceback"


class Boundary(click.Group):
    """The command group whose ``invoke`` is the single place errors become exit statuses."""

    def invoke(self, ctx: click.Context) -> Any:
        _quiet_opencv()
        prefer_huge_pages()  # before torch allocates: the command's process, not the library's importers
        in_main_thread = threading.current_thread() is threading.main_thread()  # where signals are handled
        previous = signal.signal(signal.SIGTERM, _interrupt) if in_main_thread else None
        try:
            return super().invoke(ctx)
        except (click.exceptions.Exit, click.ClickException, click.Abort):
            raise
        except (Exception, KeyboardInterrupt) as exc:
            if ctx.params.get("debug"):
                raise
            code, message = describe(exc, ctx.invoked_subcommand)
            if message is not None:
                click.echo(message, err=True)
            ctx.exit(int(code))
        finally:
            if in_main_thread:
                signal.signal(signal.SIGTERM, previous)


@click.group(cls=Boundary, context_settings={"help_option_names": ["-h", "--help"]}, epilog=EXIT_STATUS_HELP)
@click.version_option(__version__, prog_name="sdgdepth")
@click.option("--debug", is_flag=True, help="Show the full traceback of an error instead of one line.")
def main(debug: bool) -> None:
    """Dense metric depth from rectified stereo and sparse LiDAR (SDG-Depth)."""


# The subcommand modules import their work lazily, so these imports stay light.
from sdgdepth_cli.cli.adapt import adapt  # noqa: E402
from sdgdepth_cli.cli.convert import convert  # noqa: E402
from sdgdepth_cli.cli.export import export  # noqa: E402
from sdgdepth_cli.cli.infer import infer  # noqa: E402
from sdgdepth_cli.cli.prepare import prepare  # noqa: E402
from sdgdepth_cli.cli.score import score  # noqa: E402
from sdgdepth_cli.cli.synth import synth  # noqa: E402
from sdgdepth_cli.cli.train import train  # noqa: E402

for _command in (prepare, score, synth, infer, convert, train, adapt, export):
    main.add_command(_command)
