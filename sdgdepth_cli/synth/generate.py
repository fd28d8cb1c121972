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


@dataclass(frozen=True)
class SynthSummary:
    """What a run did; ``seconds_per_frame`` counts rendered frames only."""

    out: str
    layout: str
    seed: int
    height: int
    width: int
    frames: int
    rendered: int
    skipped: int
    seconds: float
    seconds_per_frame: float | None

    def to_json(self) -> dict[str, object]:
        return asdict(self)


def generate(out: Path, frames: int, seed: int, rig: Rig, layout: str, split: str = "train",
             spec: LidarSpec | None = None,
             on_frame: Callable[[int, bool], None] | None = None) -> SynthSummary:
    """Write frames ``0..frames-1`` of ``seed``; frames whose files all exist are skipped.

    ``on_frame(index, rendered)`` is called after each frame (for progress display).
    """
    start = time.perf_counter()
    write_calibration(out, layout, rig)
    rendered = skipped = 0
    for index in range(frames):
        if all(path.is_file() for path in frame_outputs(out, layout, seed, index, split).values()):
            skipped += 1
            done = False
        else:
            write_frame(out, layout, render_frame(seed, index, rig, spec), rig, split)
            rendered += 1
            done = True
        if on_frame is not None:
            on_frame(index, done)
    seconds = time.perf_counter() - start
    return SynthSummary(
        out=str(out), layout=layout, seed=seed, height=rig.height, width=rig.width, frames=frames,
        rendered=rendered, skipped=skipped, seconds=round(seconds, 3),
        seconds_per_frame=round(seconds / rendered, 4) if rendered else None,
    )
