"""``sdgdepth synth``: render synthetic stereo + LiDAR frames with exact ground truth."""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

import click

from sdgdepth_cli.errors import InputError

_LAYOUTS = ("kitti-raw", "kitti-completion", "generic")


def _parse_size(ctx: click.Context, param: click.Parameter, value: str) -> tuple[int, int]:
    match = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", value)
    if not match:
        raise click.BadParameter(f"{value!r} is not HEIGHTxWIDTH, e.g. 375x1242")
    height, width = int(match.group(1)), int(match.group(2))
    if not (16 <= height <= 4096 and 16 <= width <= 8192):
        raise click.BadParameter(f"{height}x{width} is out of range (16..4096 x 16..8192)")
    return height, width


@click.command()
@click.argument("out", type=click.Path(file_okay=False, path_type=Path))
@click.option("--frames", "-n", type=click.IntRange(min=1), required=True,
              help="Number of frames to write (frames 0..N-1 of the seed).")
@click.option("--size", default="375x1242", show_default=True, callback=_parse_size,
              help="Image size HEIGHTxWIDTH; intrinsics scale with the width (KITTI's field of view).")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True,
              help="Run seed; frame i of seed S is always the same scene. Also names the drive.")
@click.option("--layout", type=click.Choice(_LAYOUTS), default="kitti-raw", show_default=True,
              help="Dataset layout to write (the one `sdgdepth prepare` reads back).")
@click.option("--split", type=click.Choice(("train", "val")), default=None,
              help="kitti-completion only: the split folder the depth maps go to (default: train).")
@click.option("--lidar-noise", type=click.FloatRange(min=0.0), default=0.02, show_default=True,
              help="LiDAR range noise, metres (1 sigma); 0 = exact ranges.")
@click.option("--jobs", type=click.IntRange(min=1), default=None,
              help="Worker processes rendering frames in parallel (default: all cores).")
@click.option("--json", "as_json", is_flag=True, help="Print a JSON summary on stdout, no progress bar.")
def synth(out: Path, frames: int, size: tuple[int, int], seed: int, layout: str, split: str,
          lidar_noise: float, jobs: int | None, as_json: bool) -> None:
    """Render FRAMES synthetic driving scenes into OUT: left/right images ray-cast from their
    own camera centres, a 64-beam LiDAR scan (Velodyne .bin) with KITTI calibration, and exact
    ground-truth depth. Frames already complete in OUT are skipped, so a rerun resumes."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    from sdgdepth_cli.synth.generate import generate
    from sdgdepth_cli.synth.lidar import LidarSpec
    from sdgdepth_cli.synth.rig import Rig

    if split is not None and layout != "kitti-completion":
        raise click.BadParameter(f"only the kitti-completion layout has splits, not {layout}",
                                 param_hint="'--split'")
    split = split or "train"
    console = Console(stderr=True)
    rig = Rig(width=size[1], height=size[0])
    spec = LidarSpec(range_noise_m=lidar_noise)
    progress = Progress(TextColumn("synth"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
                        console=console, disable=as_json or not console.is_terminal)
    try:
        with progress:
            task = progress.add_task("synth", total=frames)
            summary = generate(out, frames, seed, rig, layout, split, spec, jobs=jobs or os.cpu_count() or 1,
                               on_frame=lambda index, rendered: progress.advance(task))
    except InputError as exc:
        raise click.ClickException(str(exc)) from None
    except OSError as exc:
        raise click.ClickException(f"{out}: cannot write ({exc.strerror or exc})") from None
    if as_json:
        click.echo(json.dumps(summary.to_json()))
        return
    speed = f", {summary.seconds_per_frame:.2f} s/frame" if summary.seconds_per_frame else ""
    click.echo(f"{out}: {summary.rendered} frame(s) written, {summary.skipped} already there "
               f"({layout}, seed {seed}, {size[0]}x{size[1]}){speed}")
