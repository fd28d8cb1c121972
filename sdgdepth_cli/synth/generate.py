"""Generating a synthetic dataset: frames ``0..N-1`` of one seed, resumable, into one layout."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

from sdgdepth_cli.synth.frame import render_frame
from sdgdepth_cli.synth.lidar import LidarSpec
from sdgdepth_cli.synth.rig import Rig
from sdgdepth_cli.synth.writers import frame_outputs, write_calibration, write_frame
from sdgdepth_cli.workers import process_pool


@dataclass(frozen=True)
class SynthSummary:
    """What a run did; ``seconds_per_frame`` is wall time per rendered frame (all ``jobs``)."""

    out: str
    layout: str
    seed: int
    height: int
    width: int
    frames: int
    scenes: str
    rendered: int
    skipped: int
    jobs: int
    seconds: float
    seconds_per_frame: float | None

    def to_json(self) -> dict[str, object]:
        return asdict(self)


def _render_and_write(job: tuple[Path, int, int, Rig, str, str, LidarSpec | None, str, tuple[Path, ...]]) -> int:
    out, seed, index, rig, layout, split, spec, scenes, photos = job
    write_frame(out, layout, render_frame(seed, index, rig, spec, scenes, photos), rig, split)
    return index


def _single_threaded() -> None:
    """Worker initialiser: one OpenCV thread per process, the processes are the parallelism."""
    import cv2

    cv2.setNumThreads(1)


def generate(out: Path, frames: int, seed: int, rig: Rig, layout: str, split: str = "train",
             spec: LidarSpec | None = None, jobs: int = 1,
             on_frame: Callable[[int, bool], None] | None = None,
             scenes: str = "driving", photos: tuple[Path, ...] = ()) -> SynthSummary:
    """Write frames ``0..frames-1`` of ``seed`` with scenes of kind ``scenes`` (``flying`` ones
    textured with ``photos``); frames whose files all exist are skipped (whatever kind they were
    rendered as).

    ``jobs`` > 1 renders frames in that many processes (each frame depends only on its seed
    and index, so the output is the same). ``on_frame(index, rendered)`` is called after each
    frame, in completion order (for progress display).
    """
    start = time.perf_counter()
    write_calibration(out, layout, rig)
    pending = []
    for index in range(frames):
        if all(path.is_file() for path in frame_outputs(out, layout, seed, index, split).values()):
            if on_frame is not None:
                on_frame(index, False)
        else:
            pending.append(index)
    job_list = [(out, seed, index, rig, layout, split, spec, scenes, photos) for index in pending]
    if jobs > 1 and len(pending) > 1:
        # "spawn", not fork: forking a process whose libraries (OpenMP, OpenCV) already run
        # threads can deadlock the children on locks those threads held.
        with process_pool(min(jobs, len(pending)), _single_threaded, "spawn") as pool:
            for index in pool.imap_unordered(_render_and_write, job_list):
                if on_frame is not None:
                    on_frame(index, True)
    else:
        for job in job_list:
            index = _render_and_write(job)
            if on_frame is not None:
                on_frame(index, True)
    rendered = len(pending)
    seconds = time.perf_counter() - start
    return SynthSummary(
        out=str(out), layout=layout, seed=seed, height=rig.height, width=rig.width, frames=frames,
        scenes=scenes,
        rendered=rendered, skipped=frames - rendered, jobs=jobs, seconds=round(seconds, 3),
        seconds_per_frame=round(seconds / rendered, 4) if rendered else None,
    )
