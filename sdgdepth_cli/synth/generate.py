"""Generating a synthetic dataset: frames ``0..N-1`` of one seed, resumable, into one layout."""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from pathlib import Path

from sdgdepth_cli.core.observer import SILENT, Observer
from sdgdepth_cli.runtime.workers import process_pool
from sdgdepth_cli.synth.frame import render_frame
from sdgdepth_cli.synth.lidar import LidarSpec
from sdgdepth_cli.synth.rig import Rig
from sdgdepth_cli.synth.writers import frame_outputs, write_calibration, write_frame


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


@dataclass(frozen=True)
class SynthRequest:
    """What to generate: frames ``0..frames-1`` of ``seed``, of scene kind ``scenes`` (``flying``
    ones textured with ``photos``), seen by ``rig`` and ``spec``'s LiDAR, written in ``layout``
    (``split``: kitti-completion's split folder), rendered in ``jobs`` processes."""

    out: Path
    frames: int
    seed: int
    rig: Rig
    layout: str
    split: str = "train"
    spec: LidarSpec | None = None
    scenes: str = "driving"
    photos: tuple[Path, ...] = ()
    jobs: int = 1


def _render_and_write(job: tuple[SynthRequest, int]) -> None:
    request, index = job
    frame = render_frame(request.seed, index, request.rig, request.spec, request.scenes, request.photos)
    write_frame(request.out, request.layout, frame, request.rig, request.split)



def _single_threaded() -> None:
    """Worker initialiser: one OpenCV thread per process, the processes are the parallelism."""
    import cv2

    cv2.setNumThreads(1)


def generate(request: SynthRequest, observer: Observer = SILENT) -> SynthSummary:
    """Write the frames of ``request``; frames whose files all exist are skipped (whatever kind
    they were rendered as).

    ``jobs`` > 1 renders frames in that many processes (each frame depends only on its seed
    and index, so the output is the same). ``observer`` hears of the ``synth`` stage and of each
    frame, skipped or rendered (in completion order).
    """
    start = time.perf_counter()
    r = request
    write_calibration(r.out, r.layout, r.rig)
    observer.stage("synth", r.frames)
    pending = []
    for index in range(r.frames):
        if all(path.is_file() for path in frame_outputs(r.out, r.layout, r.seed, index, r.split).values()):
            observer.advance()
        else:
            pending.append(index)
    job_list = [(r, index) for index in pending]
    if r.jobs > 1 and len(pending) > 1:
        # "spawn", not fork: forking a process whose libraries (OpenMP, OpenCV) already run
        # threads can deadlock the children on locks those threads held.
        with process_pool(min(r.jobs, len(pending)), _single_threaded, "spawn") as pool:
            for _ in pool.imap_unordered(_render_and_write, job_list):
                observer.advance()
    else:
        for job in job_list:
            _render_and_write(job)
            observer.advance()
    rendered = len(pending)
    seconds = time.perf_counter() - start
    return SynthSummary(
        out=str(r.out), layout=r.layout, seed=r.seed, height=r.rig.height, width=r.rig.width, frames=r.frames,
        scenes=r.scenes, rendered=rendered, skipped=r.frames - rendered, jobs=r.jobs, seconds=round(seconds, 3),
        seconds_per_frame=round(seconds / rendered, 4) if rendered else None,
    )
