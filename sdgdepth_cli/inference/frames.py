"""Decoding frames from manifest entries and grouping them into batches of equal size.

Decoding runs in a thread pool ahead of the network: OpenCV releases the GIL while it decodes,
so threads overlap I/O with the forward pass without the start-up cost and tensor pickling of
DataLoader worker processes, and behave the same on CPU and GPU.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterator, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from sdgdepth_cli.core.consistency import Finding, check_frame
from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.io.images import read_rgb
from sdgdepth_cli.io.manifest import ManifestEntry
from sdgdepth_cli.io.maps import read_map


@dataclass(frozen=True)
class Frame:
    """One decoded frame: images uint8 RGB ``(H, W, 3)``, hint disparity float32 ``(H, W)`` px,
    and what :func:`~sdgdepth_cli.core.consistency.check_frame` found wrong with them (when asked)."""

    entry: ManifestEntry
    left: np.ndarray
    right: np.ndarray
    hint_disparity: np.ndarray
    findings: tuple[Finding, ...] = ()


@dataclass(frozen=True)
class FrameFailure:
    """A frame that could not be processed, and why (one line)."""

    id: str
    reason: str


@dataclass(frozen=True)
class LoadedBatch:
    """The decoded frames of one planned batch (all the same size) and those that failed."""

    frames: list[Frame]
    failures: list[FrameFailure]


def load_frame(entry: ManifestEntry, check_inputs: bool = False) -> Frame:
    """Decode left, right and hint of ``entry`` and check their sizes against the manifest;
    ``check_inputs`` also checks that they agree with each other (``Frame.findings``).

    Raises :class:`InputError` naming the offending file for an unreadable image or hint, a
    size mismatch, or an unusable calibration.
    """
    if not entry.focal_baseline > 0:
        raise InputError(None, f"focal x baseline must be positive, got {entry.focal_baseline}")
    expected = (entry.height, entry.width)
    left = read_rgb(entry.left)
    right = read_rgb(entry.right)
    hint = read_map(entry.hint_disparity, "disparity")
    for path, shape in ((entry.left, left.shape[:2]), (entry.right, right.shape[:2]),
                        (entry.hint_disparity, hint.shape)):
        if tuple(shape) != expected:
            raise InputError(path, f"size {shape[1]}x{shape[0]} differs from the manifest's "
                                   f"{entry.width}x{entry.height} (width x height)")
    findings = tuple(check_frame(left, right, hint)) if check_inputs else ()
    return Frame(entry=entry, left=left, right=right, hint_disparity=hint, findings=findings)


def plan_batches(entries: Sequence[ManifestEntry], batch_size: int) -> list[list[ManifestEntry]]:
    """Group entries by image size (order of first appearance kept) into batches of at most
    ``batch_size``; every batch holds frames of one size so they stack without padding."""
    if batch_size < 1:
        raise ValueError(f"batch size must be at least 1, got {batch_size}")
    by_size: dict[tuple[int, int], list[ManifestEntry]] = {}
    for entry in entries:
        by_size.setdefault((entry.height, entry.width), []).append(entry)
    return [group[i:i + batch_size] for group in by_size.values()
            for i in range(0, len(group), batch_size)]


def _failure(entry: ManifestEntry, exc: Exception) -> FrameFailure:
    if isinstance(exc, InputError):
        return FrameFailure(entry.id, str(exc))
    return FrameFailure(entry.id, f"{type(exc).__name__}: {exc}")


class BatchLoader:
    """Iterate planned batches, decoding (and with ``check_inputs`` checking) frames in
    ``workers`` threads up to ``prefetch`` batches ahead of the consumer. A frame that fails to
    load is reported in its batch's ``failures``; it never stops the iteration. Use as a context
    manager so pending work is cancelled."""

    def __init__(self, batches: Sequence[Sequence[ManifestEntry]], workers: int = 2,
                 prefetch: int = 2, check_inputs: bool = False) -> None:
        self._check_inputs = check_inputs
        self._batches = list(batches)
        self._prefetch = max(1, prefetch)
        self._pool = ThreadPoolExecutor(max_workers=max(1, workers),
                                        thread_name_prefix="sdgdepth-load")

    def __enter__(self) -> BatchLoader:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def close(self) -> None:
        """Cancel frames not yet started and wait for those being decoded."""
        self._pool.shutdown(wait=True, cancel_futures=True)

    def __iter__(self) -> Iterator[LoadedBatch]:
        pending: deque[list[tuple[ManifestEntry, Future[Frame]]]] = deque()
        upcoming = iter(self._batches)

        def submit_next() -> None:
            batch = next(upcoming, None)
            if batch is not None:
                pending.append([(entry, self._pool.submit(load_frame, entry, self._check_inputs)) for entry in batch])

        for _ in range(self._prefetch):
            submit_next()
        while pending:
            current = pending.popleft()
            submit_next()
            frames: list[Frame] = []
            failures: list[FrameFailure] = []
            for entry, future in current:
                try:
                    frames.append(future.result())
                except Exception as exc:  # every per-frame problem becomes a reported failure
                    failures.append(_failure(entry, exc))
            yield LoadedBatch(frames, failures)
