"""Worker process pools that end with their command: at once on Ctrl-C, SIGTERM or an error.

``concurrent.futures.ProcessPoolExecutor`` leaving a ``with`` block waits for every task already
queued (``synth -n 100 --jobs 2`` went on rendering after Ctrl-C), and its workers print a traceback of
their own on Ctrl-C. :func:`process_pool` uses ``multiprocessing.Pool``, whose exit terminates the
workers, and starts them with SIGINT ignored, so the command alone reacts to an interrupt.
"""

from __future__ import annotations

import multiprocessing
import multiprocessing.pool
import signal
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Literal


def _start_worker(initializer: Callable[[], None] | None) -> None:
    """In each worker: leave Ctrl-C to the command (it terminates the pool), let the pool's
    SIGTERM kill it outright, then ``initializer``."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if initializer is not None:
        initializer()


@contextmanager
def _default_sigterm_for_children() -> Iterator[None]:
    """SIGTERM at its default action while workers are forked, in the main thread: a forked worker
    inherits the command's SIGTERM handler (a Python function, which raises KeyboardInterrupt)
    until :func:`_start_worker` runs, and a pool terminated within that window once left a worker
    blocked on its queue's lock for good. Elsewhere nothing changes (handlers are per process)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, signal.SIG_DFL)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@contextmanager
def process_pool(processes: int, initializer: Callable[[], None] | None = None,
                 start_method: Literal["spawn", "fork", "forkserver"] | None = None
                 ) -> Iterator[multiprocessing.pool.Pool]:
    """A pool of ``processes`` workers; leaving the block, normally or by an exception, terminates
    them (queued tasks are dropped, running ones killed). Consume its results inside the block."""
    context = multiprocessing.get_context(start_method)
    with _default_sigterm_for_children():
        pool = context.Pool(processes, initializer=_start_worker, initargs=(initializer,))
    with pool:
        yield pool
