"""Freed heap memory handed back to the operating system."""

from __future__ import annotations

import resource

import pytest

from sdgdepth_cli.runtime.heap import release_free_memory


def _resident_bytes() -> int:
    with open("/proc/self/statm") as statm:
        return int(statm.read().split()[1]) * resource.getpagesize()


@pytest.mark.skipif(not release_free_memory(), reason="this C library has no malloc_trim")
def test_the_heap_free_pages_go_back_to_the_system():
    blocks = [b"\x01" * 65536 for _ in range(2000)]  # 131 MB in blocks below the mmap threshold: the heap
    pin = b"\x01" * 65536  # above them, so that freeing them cannot just shrink the heap's top
    del blocks
    freed = _resident_bytes()
    assert release_free_memory()
    assert _resident_bytes() < freed - 64_000_000
    del pin
