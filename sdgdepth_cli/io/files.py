"""Reading user files: regular files only, and text that must be UTF-8, as one-line input errors."""

from __future__ import annotations

import stat
from pathlib import Path

from sdgdepth_cli.core.errors import InputError


def check_regular_file(path: str | Path, what: str = "file") -> Path:
    """``path`` if it is a regular file; :class:`InputError` for a missing file, a folder, or a
    FIFO or device (reading one would block or never end)."""
    try:
        mode = Path(path).stat().st_mode
    except OSError:
        raise InputError(path, "file not found") from None
    if not stat.S_ISREG(mode):
        article = "an" if what[:1].lower() in "aeiou" else "a"
        raise InputError(path, f"not a regular file but {_kind_of(mode)}; expected {article} {what}")
    return Path(path)


def _kind_of(mode: int) -> str:
    """What a file that is not regular is, for messages: ``"a FIFO"``, ``"a folder"``, ..."""
    kinds = ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a FIFO"), (stat.S_ISSOCK, "a socket"),
             (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"))
    return next((name for test, name in kinds if test(mode)), "a special file")


def read_bytes(path: str | Path, what: str = "file") -> bytes:
    """The content of the regular file ``path`` (see :func:`check_regular_file`)."""
    check_regular_file(path, what)
    try:
        return Path(path).read_bytes()
    except OSError as exc:
        raise InputError(path, f"cannot read this {what} ({exc.strerror or exc})") from None


def read_text(path: str | Path, what: str = "file") -> str:
    """The UTF-8 text of the regular file ``path``; :class:`InputError` naming the first bad byte
    of a file that is not UTF-8 (a binary file given by mistake)."""
    data = read_bytes(path, what)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputError(path, f"not a UTF-8 text {what} (byte 0x{data[exc.start]:02x} at offset {exc.start})") from None
