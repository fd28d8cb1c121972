"""``sdgdepth prepare``: a dataset folder -> sparse hint maps + ``manifest.jsonl`` (see :mod:`sdgdepth_cli.datasets.prepare`)."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import click

from sdgdepth_cli.cli.exit_codes import ExitCode, SomeFailed, exit_status_help
from sdgdepth_cli.cli.groups import option, option_group
from sdgdepth_cli.cli.options import (
    HINT_PATTERNS,
    FiniteFloat,
    json_option,
    layout_field,
    out_folder_option,
    seed_field,
    split_field,
    threads_option,
)

if TYPE_CHECKING:
    from sdgdepth_cli.datasets.options import LayoutOptions

# Kept literal so that ``sdgdepth --help`` does not import the dataset code (checked by a test).
HINT_SAMPLING_CHOICES = ("per-frame", "authors")  # datasets.record.HINT_SAMPLERS, literal for the same reason
MAX_LISTED_SKIPS = 20


@dataclass(frozen=True, kw_only=True)
class PrepareSource:
    """The dataset folder: its layout, the parts taken, and where its KITTI raw drives are."""

    layout: str = layout_field("Dataset layout; 'auto' detects it from the folder structure and says which.")
    splits: tuple[str, ...] = split_field(
        "Part(s) to take; repeat or comma-separate. kitti-completion: train, val, val_selection_cropped. ms2: train, "
        "test, val (300 of the test frames) or a sequence. kitti-raw: a date or drive name. vkitti2: train, test, "
        "SceneNN, a variation or SceneNN/variation. Default: all.")
    raw_root: Path | None = option(
        "raw-root", type=click.Path(exists=True, file_okay=False, path_type=Path), default=None,
        help="kitti-completion: folder of the KITTI raw date folders (images, calibration) when they are not under "
             "SOURCE.")


@dataclass(frozen=True, kw_only=True)
class HintMaking:
    """How each frame's hints are made: drawn from dense ground truth (vkitti2, middlebury), or
    projected from raw LiDAR scans."""

    hint_density: float = option("hint-density", type=FiniteFloat(0, 1, min_open=True), default=0.05,
                                 help="vkitti2, middlebury: fraction of the pixels sampled from ground truth as hints.")
    hint_pattern: str = option(
        "hints", type=click.Choice(HINT_PATTERNS), default="uniform",
        help="vkitti2, middlebury: the pattern of the hints drawn from ground truth: uniform pixels, or LiDAR-like "
             "scan lines (one point per column, as many lines as give --hint-density).")
    seed: int = seed_field("vkitti2, middlebury: seed of the hint sampling.")
    hint_sampling: str = option(
        "hint-sampling", type=click.Choice(HINT_SAMPLING_CHOICES), default="per-frame",
        help="vkitti2: per-frame = seeded by --seed and the frame id; authors = the SDG-Depth authors' draw (seed "
             "1000 for every frame), for exactly their inputs.")
    remove_see_through: bool = option(
        "remove-see-through/keep-see-through", default=True,
        help="Raw LiDAR scans: drop points hidden from the camera by nearer objects (the LiDAR-camera offset lets "
             "the LiDAR see behind them).")


@dataclass(frozen=True, kw_only=True)
class MiddleburyCalibration:
    """The calibration of Middlebury scenes whose folder does not give it."""

    focal_px: float | None = option("focal", type=FiniteFloat(0, min_open=True), default=None,
                                    help="middlebury: focal length [px] of the scenes without a calib.txt.")
    baseline_m: float | None = option("baseline", type=FiniteFloat(0, min_open=True), default=None,
                                      help="middlebury: baseline [m] of the scenes without a calib.txt.")
    disparity_scale: float | None = option(
        "gt-scale", type=FiniteFloat(0, min_open=True), default=None,
        help="middlebury: what PNG/PGM ground truth is divided by to give pixels, where a scene's calib.txt has no "
             "disp_scale (Tsukuba 16, Venus 8, 2003 quarter size 4, 2005/2006 half size 2).")


@dataclass(frozen=True, kw_only=True)
class PrepareFrames:
    """Which frames are written: the first N, those prepared before again, those whose inputs disagree."""

    limit: int | None = option("limit", type=click.IntRange(min=1), default=None,
                               help="Take only the first N frames (in id order).")
    overwrite: bool = option("overwrite", default=False, help="Redo frames that an earlier run already prepared.")
    strict: bool = option("strict", default=False,
                          help="Skip the frames whose inputs disagree (hints against stereo, swapped or unrectified "
                               "views) instead of warning about them.")


def layout_options(source: PrepareSource, hints: HintMaking, calibration: MiddleburyCalibration) -> LayoutOptions:
    """How ``sdgdepth prepare`` reads its dataset, made of its parts."""
    from sdgdepth_cli.datasets.options import LayoutOptions

    return LayoutOptions(
        splits=source.splits, raw_root=source.raw_root, hint_density=hints.hint_density, seed=hints.seed,
        remove_see_through=hints.remove_see_through, hint_sampling=hints.hint_sampling,
        hint_pattern=hints.hint_pattern, focal_px=calibration.focal_px, baseline_m=calibration.baseline_m,
        disparity_scale=calibration.disparity_scale)


@click.command("prepare", epilog=exit_status_help(ExitCode.SOME_FAILED))
@click.argument("source", type=click.Path(exists=True, file_okay=False, path_type=Path))
@out_folder_option("Output folder: hints/, manifest.jsonl (created; a rerun resumes here).", name="out_dir")
@option_group(PrepareSource, "dataset")
@option_group(HintMaking, "hints")
@option_group(MiddleburyCalibration, "calibration")
@option_group(PrepareFrames, "frames")
@threads_option()
@json_option("Print the summary as JSON on stdout; no progress bar.")
def prepare(source: Path, out_dir: Path, dataset: PrepareSource, hints: HintMaking,
            calibration: MiddleburyCalibration, frames: PrepareFrames, as_json: bool) -> None:
    """Read a stereo-LiDAR dataset in SOURCE and write sparse hints and a manifest to --out.

    Writes, per frame, hints/<id>_depth.png (metres x 256) and hints/<id>_disparity.png
    (pixels x 256), and one line per frame in manifest.jsonl, which `infer` and `score` read.
    Images and ground truth are referenced in place. Frames that cannot be prepared are skipped
    and listed; the exit status is then 3 (0 = all frames prepared).

    Layouts: kitti-completion (train/, val/, val_selection_cropped/ + raw drives), ms2
    (sync_data/<seq>/rgb/img_left + proj_depth/), kitti-raw (<date>/<drive>_sync with
    velodyne_points), vkitti2 (Scene*/<variation>/frames), generic (left/, right/, lidar/,
    calib.json), middlebury (scene folders: im0/im1/disp0GT.pfm/calib.txt, or view<N>|im<N> with
    disp<N>; hints drawn from the ground truth). Examples:

    \b
        sdgdepth prepare data/kitti_depth --out prepared/kitti --split val
        sdgdepth prepare data/middlebury --layout middlebury --hints lines --out prepared/mb
    """
    from rich.console import Console

    from sdgdepth_cli.cli.progress import DeferredProgress, ProgressObserver
    from sdgdepth_cli.core.consistency import CheckPolicy
    from sdgdepth_cli.datasets.prepare import prepare_dataset

    options = layout_options(dataset, hints, calibration)
    with DeferredProgress("frames", enabled=not as_json) as display:
        summary = prepare_dataset(source, out_dir, dataset.layout, options, frames.limit, frames.overwrite,
                                  ProgressObserver(display), CheckPolicy(strict=frames.strict))
    if as_json:
        click.echo(json.dumps(summary.to_json()))
    else:
        _print_summary(Console(), summary)
    if summary.skipped:
        raise SomeFailed(len(summary.skipped))


def _shown(frame_id: str) -> str:
    """``frame_id`` as printed: quoted and escaped when it holds a tab or another control character."""
    return frame_id if frame_id.isprintable() else repr(frame_id)


def _print_summary(console, summary) -> None:
    from rich.table import Table

    how = "detected" if summary.layout_detected else "as given"
    table = Table(title="sdgdepth prepare", show_header=False)
    density = "n/a" if summary.hint_density is None else f"{100 * summary.hint_density:.2f} % of pixels"
    for name, value in (
        ("layout", f"{summary.layout} ({how})"),
        ("frames", str(summary.frames)),
        ("written", str(len(summary.written))),
        ("already prepared", str(len(summary.reused))),
        ("redone (made from other inputs)", str(len(summary.redone))),
        ("skipped", str(len(summary.skipped))),
        ("frames with warnings", str(len({frame_id for frame_id, _ in summary.frame_warnings}))),
        ("hint density (written)", density),
        ("manifest", str(summary.manifest)),
    ):
        table.add_row(name, value)
    console.print(table)
    if summary.frame_warnings:
        console.print("warnings (one line each: frame: what):")
        for frame_id, finding in summary.frame_warnings[:MAX_LISTED_SKIPS]:
            console.print(f"  {frame_id}: {finding.message}", soft_wrap=True, markup=False, highlight=False)
    for frame_id, reason in list(summary.redone.items())[:MAX_LISTED_SKIPS]:
        console.print(f"  redone {frame_id}: {reason}", soft_wrap=True, markup=False, highlight=False)
    if summary.skipped:
        console.print("skipped frames (one line each: file: why):")
        for frame in summary.skipped[:MAX_LISTED_SKIPS]:
            console.print(f"  {_shown(frame.id)}  {frame.reason}", soft_wrap=True, markup=False, highlight=False)
        more = len(summary.skipped) - MAX_LISTED_SKIPS
        if more > 0:
            console.print(f"  ... and {more} more (--json lists them all)")
