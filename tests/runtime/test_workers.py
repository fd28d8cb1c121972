"""Worker pools: their workers die on the pool's SIGTERM whatever handler the command installed."""

from __future__ import annotations

import signal

from sdgdepth_cli.runtime.workers import process_pool


def _sigterm_is_default(_: object = None) -> bool:
    return signal.getsignal(signal.SIGTERM) == signal.SIG_DFL


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def test_workers_take_sigterm_at_its_default_even_under_a_python_handler():
    """A worker forked with the command's Python SIGTERM handler could stay blocked on its queue's
    lock when the pool terminated it (a score run hung so); it must die outright instead."""
    previous = signal.signal(signal.SIGTERM, _interrupt)
    try:
        with process_pool(2, start_method="fork") as pool:
            assert pool.map(_sigterm_is_default, range(4)) == [True] * 4
        assert signal.getsignal(signal.SIGTERM) is _interrupt  # the command's own handler is back
    finally:
        signal.signal(signal.SIGTERM, previous)
