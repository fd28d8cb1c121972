"""How many CPU threads a command computes with (``--threads``), in torch's and OpenCV's pools.

Set before torch is imported where possible: torch sizes its pool from ``OMP_NUM_THREADS`` when it
loads, and commands that never need torch (``prepare``, ``score``) should not pay its import to
say so. Child processes (``score``'s and ``synth``'s workers) inherit the setting.
"""

from __future__ import annotations

import os
import sys

import cv2


def usable_cores() -> int:
    """The CPU cores this process may run on (its affinity mask: a container's or ``taskset``'s limit)."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def use_threads(threads: int | None = None) -> int:
    """Compute with ``threads`` CPU threads (default and at most: :func:`usable_cores`) and return
    the number used. On a busy machine fewer threads than cores can be faster; more never are (the
    threads of one pool then wait on each other, far slower with thousands)."""
    threads = min(threads or usable_cores(), usable_cores())
    os.environ["OMP_NUM_THREADS"] = str(threads)  # read by torch when it is imported, and by children
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(threads)
    cv2.setNumThreads(threads)
    return threads
