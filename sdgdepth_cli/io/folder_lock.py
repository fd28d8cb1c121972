"""One writer per output folder: a second run into a folder that a run is writing fails at once.

Each command that writes an output folder holds :func:`folder_lock` while it runs: an ``flock``
on ``<folder>/.sdgdepth/lock``, a file holding the holder's pid for the message. The kernel drops
the lock when its process ends, however it ends, so a lock file a killed run left behind never
blocks. The processes of one run that write one folder together (``infer --shard``, ``torchrun``)
each hold the folder's lock shared and their own part's lock (``lock.<part>``) exclusively, so two
runs of one part, or a whole run and a part, still exclude each other.
"""

from __future__ import annotations

import fcntl
import os
import re
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.io.provenance import RECORDS_FOLDER

LOCK_NAME = "lock"
PID_WIDTH = 10
"""The pid is written padded to this width, so a rewrite never leaves digits of an earlier one."""


def _holder(path: Path) -> str:
    """``"another run (pid N)"`` from the pid a lock file holds (``"another run"`` when unreadable)."""
    try:
        return f"another run (pid {int(path.read_text(encoding='ascii').strip())})"
    except (OSError, ValueError):
        return "another run"


def _acquire(path: Path, mode: int) -> int | None:
    """An fd holding ``path`` locked in ``mode`` (``LOCK_EX`` / ``LOCK_SH``) with this pid written
    in it, None while another process holds it. A lock file that its holder removed on release
    between our open and our lock (or its folder with it) is made again."""
    while True:
        path.parent.mkdir(parents=True, exist_ok=True)
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        except FileNotFoundError:
            continue
        try:
            fcntl.flock(fd, mode | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            return None
        try:
            current = os.stat(path).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            current = False
        if current:
            pid = f"{os.getpid():>{PID_WIDTH}}\n".encode("ascii")
            os.pwrite(fd, pid, 0)
            os.ftruncate(fd, len(pid))
            return fd
        os.close(fd)


def _lock(folder: Path, name: str, mode: int, what: str) -> int:
    """:func:`_acquire` ``<folder>/.sdgdepth/<name>``, or :class:`InputError` naming the holder."""
    path = folder / RECORDS_FOLDER / name
    try:
        fd = _acquire(path, mode)
    except OSError as exc:
        raise InputError(folder, f"cannot write here ({exc.strerror or exc})") from None
    if fd is None:
        raise InputError(folder, f"{_holder(path)} is writing {what}; wait for it to end or choose another "
                                 "output folder")
    return fd


@contextmanager
def folder_lock(folder: str | os.PathLike[str], part: str | None = None) -> Iterator[Path]:
    """Hold ``folder``'s lock (the folder created if need be) while the block runs; yield the folder.

    ``part`` (e.g. ``"shard 1/4"``) locks only that part of the folder, beside the other parts of
    the same run. Raises :class:`InputError` naming the folder and the other run's pid when a run
    holds it. On release the lock files that no other process can hold are removed, and so is the
    records folder when nothing else is in it; when the block fails, so are the folders this call
    created, if they hold nothing, so that a refused command leaves no trace.
    """
    folder = Path(folder)
    created = [p for p in (folder, *folder.parents) if not p.exists()]
    held: list[tuple[int, Path | None]] = []  # (fd, the lock file to remove on release, if ours alone)
    try:
        if part is None:
            held.append((_lock(folder, LOCK_NAME, fcntl.LOCK_EX, "into this folder"), folder / RECORDS_FOLDER / LOCK_NAME))
        else:
            held.append((_lock(folder, LOCK_NAME, fcntl.LOCK_SH, "into this folder"), None))
            name = f"{LOCK_NAME}.{re.sub(r'[^A-Za-z0-9_]+', '-', part)}"
            held.append((_lock(folder, name, fcntl.LOCK_EX, f"{part} into this folder"), folder / RECORDS_FOLDER / name))
    except InputError:
        _release(held, [])
        raise
    try:
        yield folder
    except BaseException:
        _release(held, [folder / RECORDS_FOLDER, *created])
        raise
    _release(held, [folder / RECORDS_FOLDER])


def _release(held: list[tuple[int, Path | None]], empty_folders: list[Path]) -> None:
    """Remove the lock files of ``held`` that are ours alone (while still held, so that nobody
    takes a lock on a file about to go), unlock, then remove ``empty_folders`` in order while
    they are empty."""
    for fd, path in reversed(held):
        if path is not None:
            path.unlink(missing_ok=True)
        os.close(fd)
    for path in empty_folders:
        try:
            path.rmdir()
        except OSError:
            return
