"""The one exception type for bad user input, so every layer reports problems the same way."""

from __future__ import annotations

from os import PathLike


class InputError(Exception):
    """A problem with a user-supplied file or value, rendered as one line: ``<file>: <problem>``."""

    def __init__(self, source: str | PathLike[str] | None, problem: str) -> None:
        self.source = None if source is None else str(source)
        self.problem = problem
        super().__init__(problem if self.source is None else f"{self.source}: {problem}")
