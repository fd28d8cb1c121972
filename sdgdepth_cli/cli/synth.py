"""``sdgdepth synth``: render synthetic stereo + LiDAR frames with exact ground truth."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import click

from sdgdepth_cli.cli.exit_codes import exit_status_help
from sdgdepth_cli.cli.options import FiniteFloat, json_option, parse_size, seed_option

_LAYOUTS = ("kitti-raw", "kitti-completion", "generic")
# synth.frame.FRAME_KINDS, literal so that ``sdgdepth --help`` does not import numpy (a test checks).
SCENE_CHOICES = ("driving", "close-range", "mixed", "flying")


@click.command(epilog=exit_status_help())
@click.argument("out", type=click.Path(file_okay=False, path_type=Path))
@click.option("--frames", "-n", type=click.IntRange(min=1), required=True,
              help="Number of frames to write (frames 0..N-1 of the seed).")
@click.option("--size", default="375x1242", show_default=True, callback=parse_size,
              help="Image size HEIGHTxWIDTH; intrinsics scale with the width (KITTI's field of view).")
@seed_option("Run seed; frame i of seed S is always the same scene. Also names the drive.")
@click.option("--layout", type=click.Choice(_LAYOUTS), default="kitti-raw", show_default=True,
              help="Dataset layout to write (the one `sdgdepth prepare` reads back).")
@click.option("--split", type=click.Choice(("train", "val")), default=None,
              help="kitti-completion only: the split folder the depth maps go to (default: train).")
@click.option("--lidar-noise", type=FiniteFloat(min=0.0), default=0.02, show_default=True,
              help="LiDAR range noise, metres (1 sigma); 0 = exact ranges.")
@click.option("--scenes", type=click.Choice(SCENE_CHOICES), default="driving", show_default=True,
              help="Scene kind: streets, close-range yards (objects 1.8-8 m away, disparities "
                   "up to ~210 px), mixed (each frame's kind drawn from its seed), or flying: "
                   "objects textured with real photographs (--photos) over a photograph, "
                   "disparities up to 250 px.")
@click.option("--photos", type=click.Path(file_okay=False, exists=True, path_type=Path), default=None,
              help="flying scenes: folder of photographs (JPEG, PNG, ...; taken in name order) to "
                   "texture the objects and backgrounds with.")
@click.option("--jobs", type=click.IntRange(min=1), default=None,
              help="Worker processes rendering frames in parallel (default: all cores).")
@json_option("Print a JSON summary on stdout, no progress bar.")
def synth(size: tuple[int, int], lidar_noise: float, split: str | None, photos: Path | None, jobs: int | None,
          as_json: bool, **options: Any) -> None:
    """Render FRAMES synthetic driving or close-range scenes into OUT: left/right images
    ray-cast from their own camera centres, a 64-beam LiDAR scan (Velodyne .bin) with KITTI
    calibration, and exact ground-truth depth. Frames already complete in OUT are skipped, so
    a rerun resumes. Example (then `sdgdepth prepare scenes --out prepared/scenes`):

    \b
        sdgdepth synth scenes -n 160 --seed 1 --jobs 2
    """
    from sdgdepth_cli.cli.progress import DeferredProgress, ProgressObserver
    from sdgdepth_cli.io.atomic import output_folder
    from sdgdepth_cli.io.folder_lock import folder_lock
    from sdgdepth_cli.synth.generate import SynthRequest, generate
    from sdgdepth_cli.synth.lidar import LidarSpec
    from sdgdepth_cli.synth.rig import Rig

    if split is not None and options["layout"] != "kitti-completion":
        raise click.BadParameter(f"only the kitti-completion layout has splits, not {options['layout']}",
                                 param_hint="'--split'")
    if (options["scenes"] == "flying") != (photos is not None):
        raise click.BadParameter("flying scenes need --photos, and only they take it", param_hint="'--photos'")
    photo_files = ()
    if photos is not None:
        from sdgdepth_cli.synth.flying import list_photos

        try:
            photo_files = list_photos(photos)
        except ValueError as exc:
            raise click.BadParameter(str(exc), param_hint="'--photos'") from None
    # The other options (out, frames, seed, layout, scenes) are named as the request's fields.
    request = SynthRequest(rig=Rig(width=size[1], height=size[0]), spec=LidarSpec(range_noise_m=lidar_noise),
                           split=split or "train", photos=photo_files, jobs=jobs or os.cpu_count() or 1, **options)
    with folder_lock(request.out), DeferredProgress("frames", enabled=not as_json) as display:
        output_folder(request.out)
        summary = generate(request, ProgressObserver(display))
    if as_json:
        click.echo(json.dumps(summary.to_json()))
        return
    speed = f", {summary.seconds_per_frame:.2f} s/frame" if summary.seconds_per_frame else ""
    click.echo(f"{request.out}: {summary.rendered} frame(s) written, {summary.skipped} already there "
               f"({request.layout}, {request.scenes} scenes, seed {request.seed}, {size[0]}x{size[1]}){speed}")
