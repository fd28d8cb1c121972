"""The one progress display of every long command: a rich bar on stderr, shown only on a terminal.

In a pipe, a CI log or with ``--json`` the commands get :class:`NullProgress` instead, which
accepts the same calls and still prints status lines (``print``) on stderr.
"""

from __future__ import annotations

import sys
from collections.abc import Iterator, Mapping, Sequence
from contextlib import ExitStack, contextmanager
from typing import Any

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    ProgressColumn,
    Task,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)
from rich.text import Text


class RateColumn(ProgressColumn):
    """Items per second since the task started, e.g. ``0.14 frames/s``: the figure the commands'
    summaries give (items done / wall time), not rich's estimate over its last few updates, which
    disagrees with them when the first items were quick."""

    def __init__(self, unit: str) -> None:
        super().__init__()
        self.unit = unit

    def render(self, task: Task) -> Text:
        elapsed = task.finished_time if task.finished else task.elapsed
        if not task.completed or not elapsed:
            return Text("")
        return Text(f"{task.completed / elapsed:.2f} {self.unit}/s", style="progress.data.speed")


class NullProgress:
    """Stand-in with the calls the commands use, for pipes, CI logs and ``--json``."""

    def add_task(self, *args: object, **kwargs: object) -> int:
        return 0

    def update(self, *args: object, **kwargs: object) -> None:
        pass

    def advance(self, *args: object, **kwargs: object) -> None:
        pass

    def print(self, *args: object, **kwargs: object) -> None:
        Console(stderr=True, highlight=False, soft_wrap=True).print(*args, **kwargs)


@contextmanager
def progress_bar(unit: str, enabled: bool = True, columns: Sequence[str] = ()) -> Iterator[Progress | NullProgress]:
    """A progress display on stderr with count, rate, elapsed time and ETA, or a silent stand-in
    when stderr is not a terminal or ``enabled`` is False. ``columns`` are extra text templates
    shown after the count (e.g. ``"loss {task.fields[loss]}"``)."""
    if not (enabled and sys.stderr.isatty()):
        yield NullProgress()
        return
    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
               *(TextColumn(text) for text in columns),
               RateColumn(unit), TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn())
    # Frames can take seconds each: the ETA's rate is estimated over a long window so it stays steady.
    with Progress(*columns, console=Console(stderr=True), speed_estimate_period=300) as progress:
        yield progress


class DeferredProgress:
    """A :func:`progress_bar` opened at its first use and closed by :meth:`close` (or at the end of
    a ``with``): commands whose library call reports progress through it show no bar for the input
    errors found before the work starts."""

    def __init__(self, unit: str, enabled: bool = True, columns: Sequence[str] = ()) -> None:
        self.unit, self.enabled, self.columns = unit, enabled, columns
        self._stack = ExitStack()
        self._bar: Progress | NullProgress | None = None

    @property
    def bar(self) -> Progress | NullProgress:
        if self._bar is None:
            self._bar = self._stack.enter_context(progress_bar(self.unit, self.enabled, self.columns))
        return self._bar

    def close(self) -> None:
        self._stack.close()

    def __enter__(self) -> DeferredProgress:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class ProgressObserver:
    """Every command's :class:`~sdgdepth_cli.core.observer.Observer` on its progress bar: a task per
    stage, the status values in the bar's extra ``columns`` (their ``fields`` start as given), each
    line said printed above the bar."""

    def __init__(self, display: DeferredProgress, fields: Mapping[str, str] | None = None) -> None:
        self.display = display
        self.fields = dict(fields or {})
        self.tasks: dict[str, Any] = {}
        self.current: Any = None

    def stage(self, name: str, total: int | None = None, done: int = 0) -> None:
        bar = self.display.bar
        if name in self.tasks:
            bar.update(self.tasks[name], total=total, completed=done)
        else:
            self.tasks[name] = bar.add_task(name, total=total, completed=done, **self.fields)
        self.current = self.tasks[name]

    def advance(self, items: int = 1, **status: str) -> None:
        self.display.bar.update(self.current, advance=items, **status)

    def say(self, line: str) -> None:
        self.display.bar.print(line, markup=False)
