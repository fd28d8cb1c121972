"""``sdgdepth synth``: render synthetic stereo + LiDAR frames with exact ground truth."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import click

from sdgdepth_cli.cli.exit_codes import exit_status_help
from sdgdepth_cli.cli.groups import option, option_group
from sdgdepth_cli.cli.options import FiniteFloat, jobs_option, json_option, parse_size, seed_field, size_text

if TYPE_CHECKING:
    from sdgdepth_cli.synth.generate import SynthRequest

_LAYOUTS = ("kitti-raw", "kitti-completion", "generic")
# synth.frame.FRAME_KINDS, literal so that ``sdgdepth --help`` does not import numpy (a test checks).
SCENE_CHOICES = ("driving", "close-range", "mixed", "flying")


@dataclass(frozen=True, kw_only=True)
class SynthLayout:
    """How the frames are written: the dataset layout, and kitti-completion's split folder."""

    layout: str = option("layout", type=click.Choice(_LAYOUTS), default="kitti-raw",
                         help="Dataset layout to write (the one `sdgdepth prepare` reads back).")
    split: str | None = option("split", type=click.Choice(("train", "val")), default=None,
                               help="kitti-completion only: the split folder the depth maps go to (default: train).")

    def __post_init__(self) -> None:
        if self.split is not None and self.layout != "kitti-completion":
            raise click.BadParameter(f"only the kitti-completion layout has splits, not {self.layout}",
                                     param_hint="'--split'")


@dataclass(frozen=True, kw_only=True)
class Scenes:
    """What is rendered: frames 0..N-1 of a seed, of one kind of scene, at one size, with LiDAR noise."""

    frames: int = option("frames", aliases=("-n",), type=click.IntRange(min=1),
                         help="Number of frames to write (frames 0..N-1 of the seed).")
    size: tuple[int, int] = option(
        "size", default=(375, 1242), text=size_text, callback=parse_size,
        help="Image size HEIGHTxWIDTH; intrinsics scale with the width (KITTI's field of view).")
    seed: int = seed_field("Run seed; frame i of seed S is always the same scene. Also names the drive.")
    lidar_noise: float = option("lidar-noise", type=FiniteFloat(min=0.0), default=0.02,
                                help="LiDAR range noise, metres (1 sigma); 0 = exact ranges.")
    kind: str = option(
        "scenes", type=click.Choice(SCENE_CHOICES), default="driving",
        help="Scene kind: streets, close-range yards (objects 1.8-8 m away, disparities up to ~210 px), mixed (each "
             "frame's kind drawn from its seed), or flying: objects textured with real photographs (--photos) over "
             "a photograph, disparities up to 250 px.")
    photos: Path | None = option(
        "photos", type=click.Path(file_okay=False, exists=True, path_type=Path), default=None,
        help="flying scenes: folder of photographs (JPEG, PNG, ...; taken in name order) to texture the objects "
             "and backgrounds with.")

    def __post_init__(self) -> None:
        if (self.kind == "flying") != (self.photos is not None):
            raise click.BadParameter("flying scenes need --photos, and only they take it", param_hint="'--photos'")


def synth_request(out: Path, scenes: Scenes, dataset: SynthLayout, jobs: int | None) -> SynthRequest:
    """The request of ``sdgdepth synth``, made of its parts; photographs it cannot read are a
    command-line error."""
    from sdgdepth_cli.synth.generate import SynthRequest
    from sdgdepth_cli.synth.lidar import LidarSpec
    from sdgdepth_cli.synth.rig import Rig

    photo_files = ()
    if scenes.photos is not None:
        from sdgdepth_cli.synth.flying import list_photos

        try:
            photo_files = list_photos(scenes.photos)
        except ValueError as exc:
            raise click.BadParameter(str(exc), param_hint="'--photos'") from None
    height, width = scenes.size
    return SynthRequest(out=out, frames=scenes.frames, seed=scenes.seed, rig=Rig(width=width, height=height),
                        layout=dataset.layout, split=dataset.split or "train",
                        spec=LidarSpec(range_noise_m=scenes.lidar_noise), scenes=scenes.kind, photos=photo_files,
                        jobs=jobs or os.cpu_count() or 1)


@click.command(epilog=exit_status_help())
@click.argument("out", type=click.Path(file_okay=False, path_type=Path))
@option_group(SynthLayout, "dataset")
@option_group(Scenes, "scenes")
@jobs_option("Worker processes rendering frames in parallel (default: all cores).")
@json_option("Print a JSON summary on stdout, no progress bar.")
def synth(out: Path, dataset: SynthLayout, scenes: Scenes, jobs: int | None, as_json: bool) -> None:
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
    from sdgdepth_cli.synth.generate import generate

    request = synth_request(out, scenes, dataset, jobs)
    with folder_lock(request.out), DeferredProgress("frames", enabled=not as_json) as display:
        output_folder(request.out)
        summary = generate(request, ProgressObserver(display))
    if as_json:
        click.echo(json.dumps(summary.to_json()))
        return
    speed = f", {summary.seconds_per_frame:.2f} s/frame" if summary.seconds_per_frame else ""
    click.echo(f"{request.out}: {summary.rendered} frame(s) written, {summary.skipped} already there "
               f"({request.layout}, {request.scenes} scenes, seed {request.seed}, {size_text(scenes.size)}){speed}")
