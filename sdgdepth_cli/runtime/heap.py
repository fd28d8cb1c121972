"""The process's heap: transparent huge pages for PyTorch's CPU allocator, and handing the C
heap's free memory back to the operating system after a large load.

A forward pass allocates gigabytes of fresh activations, and on Linux each new 4 KiB page costs a
fault; PyTorch asks for huge pages on its blocks of 2 MB and more when ``THP_MEM_ALLOC_ENABLE=1``
(read at its first such block). :func:`prefer_huge_pages` sets that default for the ``sdgdepth``
command and the benchmarks; the library never sets it on import (``docs/lab/benchmarks-log.md`` has the
measurements).

glibc keeps freed blocks below its (self-raising, up to 32 MB) mmap threshold inside the heap.
Loading a checkpoint frees two copies of the weights (the file's tensors and, for an inference-only
model, the network before batch-norm folding), which stay resident
and that the forward pass's differently sized volumes reuse only in part, so peak RSS grows by
most of it. ``malloc_trim`` returns those pages; there is no Python or torch call for it.
"""

from __future__ import annotations

import ctypes
import functools
import os
from collections.abc import Callable

HUGE_PAGES_VARIABLE = "THP_MEM_ALLOC_ENABLE"


def prefer_huge_pages() -> None:
    """Ask PyTorch's CPU allocator for transparent huge pages, unless the environment already says
    (``THP_MEM_ALLOC_ENABLE=0`` turns them off). Call it before the first tensor is allocated; it
    changes the process environment, so entry points call it, never a library module."""
    os.environ.setdefault(HUGE_PAGES_VARIABLE, "1")


@functools.cache
def _malloc_trim() -> Callable[[int], int] | None:
    """glibc's ``malloc_trim`` from the running process, or None where the C library has none."""
    try:
        return getattr(ctypes.CDLL(None), "malloc_trim", None)
    except (OSError, TypeError):  # TypeError: no handle for the process itself (Windows)
        return None


def release_free_memory() -> bool:
    """Return the heap's free pages to the operating system; False where that is not possible."""
    trim = _malloc_trim()
    if trim is None:
        return False
    trim(0)
    return True
