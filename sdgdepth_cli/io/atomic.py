"""Atomic file output: write a locked temporary sibling, flush it to disk, then rename it.

A file under its final name is therefore complete: the bytes were written, flushed and
``fsync``-ed and their size checked before the rename, so a full disk or a killed process
leaves at most a temporary ``.<stem>.<hex>.tmp<suffix>`` behind, never a truncated file under
the final name. Each temporary is held under an exclusive ``flock`` while it is written, so
:func:`remove_stale_temporaries` can tell those of a killed run (nobody holds the lock) from
those another process is writing right now.
"""

from __future__ import annotations

import errno
import fcntl
import os
import re
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from sdgdepth_cli.core.errors import InputError

TEMPORARY_NAME = re.compile(r"^\..+\.[0-9a-f]{8}\.tmp(\.[A-Za-z0-9]+)?$")


def _temporary_name(target: Path) -> Path:
    return target.with_name(f".{target.stem}.{uuid.uuid4().hex[:8]}.tmp{target.suffix}")


def _create_locked(target: Path) -> tuple[Path, int]:
    """A new temporary beside ``target`` and an fd holding its exclusive lock."""
    while True:
        tmp = _temporary_name(target)
        fd = os.open(tmp, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o644)
        fcntl.flock(fd, fcntl.LOCK_EX)
        try:  # a cleaner may have removed it between creation and locking: start again
            if os.stat(tmp).st_ino == os.fstat(fd).st_ino:
                return tmp, fd
        except FileNotFoundError:
            pass
        os.close(fd)


def _sync_folder(folder: Path) -> None:
    fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextmanager
def atomic_path(target: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path beside ``target`` (same suffix); on success flush it to disk and
    rename it to ``target``. Writers may open the path by name (OpenEXR, ``torch.save``).

    Raises ``OSError`` when the data cannot be written (a full disk: ``ENOSPC``) or when
    ``target`` is a folder. On any exception the temporary is removed and
    ``target`` is untouched.
    """
    target = Path(target)
    if target.is_dir():
        raise IsADirectoryError(errno.EISDIR, "is a folder, not a file name", str(target))
    with _naming(target):
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp, fd = _create_locked(target)
    try:
        with _naming(target):
            yield tmp
            os.fsync(fd)  # the writer's data, whatever handle it used, reaches the disk or fails here
            os.replace(tmp, target)
            _sync_folder(target.parent)
    finally:
        try:
            tmp.unlink(missing_ok=True)
        finally:
            os.close(fd)


@contextmanager
def _naming(target: Path) -> Iterator[None]:
    """An ``OSError`` inside names ``target``, the file the user asked for, not the hidden temporary
    or a parent that is a file: ``cannot write here (Read-only file system)``, with its errno (so a
    full disk stays ``ENOSPC``)."""
    try:
        yield
    except OSError as exc:
        if exc.filename == str(target):
            raise
        raise OSError(exc.errno, f"cannot write here ({exc.strerror or exc})", str(target)) from None


def write_bytes_atomic(target: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``target`` atomically; the written size is checked before the rename."""
    with atomic_path(target) as tmp, open(tmp, "wb") as handle:
        handle.write(data)
        handle.flush()
        os.fsync(handle.fileno())
        if os.fstat(handle.fileno()).st_size != len(data):
            raise OSError(errno.EIO, f"wrote {os.fstat(handle.fileno()).st_size} of {len(data)} bytes", str(target))


def write_text_atomic(target: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` (UTF-8) to ``target`` atomically."""
    write_bytes_atomic(target, text.encode("utf-8"))


def remove_stale_temporaries(folder: str | os.PathLike[str]) -> int:
    """Delete the temporaries that interrupted writes left under ``folder`` (recursively) and
    return how many; a temporary that another process is still writing is left alone."""
    folder = Path(folder)
    if not folder.is_dir():
        return 0
    removed = 0
    for path in folder.rglob(".*.tmp*"):
        if not TEMPORARY_NAME.match(path.name) or not path.is_file():
            continue
        try:
            fd = os.open(path, os.O_RDONLY)
        except OSError:
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            continue  # being written right now
        else:
            path.unlink(missing_ok=True)
            removed += 1
        finally:
            os.close(fd)
    return removed


def output_folder(folder: str | os.PathLike[str], clean_temporaries: bool = True) -> Path:
    """Make ``folder`` ready before any long work: create it, prove a file can be written there,
    and (``clean_temporaries``) remove the temporaries killed runs left in it.

    Raises :class:`InputError` naming the folder and the reason (permissions, a read-only file
    system, a file in the way).
    """
    folder = Path(folder)
    probe = folder / f".sdgdepth-write-check-{uuid.uuid4().hex[:8]}"
    try:
        folder.mkdir(parents=True, exist_ok=True)
        write_bytes_atomic(probe, b"ok\n")
        probe.unlink()
    except OSError as exc:
        raise InputError(folder, f"cannot write here ({exc.strerror or exc})") from None
    if clean_temporaries:
        remove_stale_temporaries(folder)
    return folder
