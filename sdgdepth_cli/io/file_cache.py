"""Caching what was read from files by the files' identity, not their names.

Calibration files are shared by many frames, so their readers are cached. A cache keyed by the
path alone would go on serving the old values to a long-lived process (a notebook, a service
that prepares folder after folder) after a file was edited in place or replaced; keyed by
:func:`file_identity` the next read after a change reads the file again. (An edit that keeps the
size and lands within the file system's timestamp resolution of the previous write goes unseen,
as with any check of a file's status.)
"""

from __future__ import annotations

import os
from collections.abc import Callable
from functools import lru_cache, wraps
from pathlib import Path
from typing import TypeVar

T = TypeVar("T")
FileIdentity = tuple[str, int, int, int]


def file_identity(path: str | os.PathLike[str] | None) -> FileIdentity | None:
    """``(resolved path, inode, st_mtime_ns, st_size)`` of a file; None for None. A file that
    cannot be stat'ed gets ``-1`` fields, so the reader runs and reports it in its own words."""
    if path is None:
        return None
    resolved = Path(path).resolve()
    try:
        info = resolved.stat()
    except OSError:
        return str(resolved), -1, -1, -1
    return str(resolved), info.st_ino, info.st_mtime_ns, info.st_size


def cached_by_file_identity(maxsize: int) -> Callable[[Callable[..., T]], Callable[..., T]]:
    """Decorate ``read(*paths)`` (positional paths, or None) with an LRU cache of ``maxsize``
    results keyed by each path's :func:`file_identity`. Errors are not cached."""

    def decorate(read: Callable[..., T]) -> Callable[..., T]:
        @lru_cache(maxsize=maxsize)
        def cached(identities: tuple[FileIdentity | None, ...], *paths: str | os.PathLike[str] | None) -> T:
            return read(*paths)

        @wraps(read)
        def reader(*paths: str | os.PathLike[str] | None) -> T:
            return cached(tuple(file_identity(path) for path in paths), *paths)

        return reader

    return decorate
