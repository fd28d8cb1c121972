"""The one exception type for bad user input, so every layer reports problems the same way."""

from __future__ import annotations

import re
from os import PathLike

SHOWN_CHARS = 80
"""How much of a long value (a frame id, a path) a message shows."""
LONG_CHARS = 256
"""A value longer than this is shortened in messages (a file name has at most 255 bytes)."""
_LONG_VALUE = re.compile("|".join(
    [rf"{q}(?=(?:[^{q}\\]|\\.){{{LONG_CHARS + 1}}})(?:[^{q}\\]++|\\.)*+{q}" for q in "'\""]  # a repr, escapes and all
    + [rf"\S{{{LONG_CHARS + 1},}}"]))


def shorten(message: str) -> str:
    """``message`` with each value longer than :data:`LONG_CHARS` (quoted, or a run of non-blank
    characters) cut to its first :data:`SHOWN_CHARS`, then ``... (N characters)``: a 10-million-
    character frame id still makes one readable line."""
    return _LONG_VALUE.sub(_shortened, message)


def _shortened(match: re.Match[str]) -> str:
    text = match.group(0)
    quote = text[0] if text[0] in "'\"" and text.endswith(text[0]) else ""
    value = text[len(quote):len(text) - len(quote)]
    return f"{quote}{value[:SHOWN_CHARS]}...{quote} ({len(value)} characters)"


LIBRARY_REASON_CHARS = 200
"""The most of a library's own message (torch, onnxruntime) that a one-line error quotes."""


def library_reason(exc: BaseException, limit: int = LIBRARY_REASON_CHARS) -> str:
    """The first line of ``exc``'s message (its type's name when it has none), cut after its last
    whole sentence within ``limit`` characters, or at its last whole word followed by ``...``:
    never in the middle of a word or a sentence."""
    lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
    text = lines[0] if lines else type(exc).__name__
    if len(text) <= limit:
        return text
    head = text[:limit]
    sentence_end = head.rfind(". ")
    if sentence_end > 0:
        return head[:sentence_end + 1]
    return head[:head.rfind(" ")].rstrip(" ,;:") + " ..." if " " in head else head + "..."


class InputError(Exception):
    """A problem with a user-supplied file or value, rendered as one line: ``<file>: <problem>``
    (long values shortened, :func:`shorten`)."""

    def __init__(self, source: str | PathLike[str] | None, problem: str) -> None:
        self.source = None if source is None else shorten(str(source))
        self.problem = shorten(problem)
        super().__init__(self.problem if self.source is None else f"{self.source}: {self.problem}")
