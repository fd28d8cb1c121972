"""``sdgdepth prepare``: a dataset folder -> sparse hint maps + ``manifest.jsonl`` (see :mod:`sdgdepth_cli.datasets.prepare`)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import click

from sdgdepth_cli.cli.exit_codes import ExitCode, SomeFailed, exit_status_help
from sdgdepth_cli.cli.options import (
    FiniteFloat,
    json_option,
    layout_option,
    out_folder_option,
    seed_option,
    split_option,
    threads_option,
)

# Kept literal so that ``sdgdepth --help`` does not import the dataset code (checked by a test).
HINT_SAMPLING_CHOICES = ("per-frame", "authors")  # datasets.record.HINT_SAMPLERS, literal for the same reason
HINT_PATTERN_CHOICES = ("uniform", "lines")  # datasets.simulated_lidar.HINT_PATTERNS, literal for the same reason
MAX_LISTED_SKIPS = 20


@click.command("prepare", epilog=exit_status_help(ExitCode.SOME_FAILED))
@click.argument("source", type=click.Path(exists=True, file_okay=False, path_type=Path))
@out_folder_option("Output folder: hints/, manifest.jsonl (created; a rerun resumes here).")
@layout_option("Dataset layout; 'auto' detects it from the folder structure and says which.")
@split_option("Part(s) to take; repeat or comma-separate. kitti-completion: train, val, "
              "val_selection_cropped. ms2: train, test, val (300 of the test frames) or a "
              "sequence. kitti-raw: a date or drive name. vkitti2: train, test, SceneNN, a "
              "variation or SceneNN/variation. Default: all.")
@click.option("--raw-root", type=click.Path(exists=True, file_okay=False, path_type=Path),
              help="kitti-completion: folder of the KITTI raw date folders (images, calibration) "
                   "when they are not under SOURCE.")
@click.option("--hint-density", type=FiniteFloat(0, 1, min_open=True), default=0.05, show_default=True,
              help="vkitti2, middlebury: fraction of the pixels sampled from ground truth as hints.")
@click.option("--hints", "hint_pattern", type=click.Choice(HINT_PATTERN_CHOICES), default="uniform", show_default=True,
              help="vkitti2, middlebury: the pattern of the hints drawn from ground truth: uniform pixels, or "
                   "LiDAR-like scan lines (one point per column, as many lines as give --hint-density).")
@click.option("--focal", "focal_px", type=FiniteFloat(0, min_open=True),
              help="middlebury: focal length [px] of the scenes without a calib.txt.")
@click.option("--baseline", "baseline_m", type=FiniteFloat(0, min_open=True),
              help="middlebury: baseline [m] of the scenes without a calib.txt.")
@click.option("--gt-scale", "disparity_scale", type=FiniteFloat(0, min_open=True),
              help="middlebury: what PNG/PGM ground truth is divided by to give pixels, where a scene's calib.txt "
                   "has no disp_scale (Tsukuba 16, Venus 8, 2003 quarter size 4, 2005/2006 half size 2).")
@seed_option("vkitti2, middlebury: seed of the hint sampling.")
@click.option("--hint-sampling", type=click.Choice(HINT_SAMPLING_CHOICES), default="per-frame", show_default=True,
              help="vkitti2: per-frame = seeded by --seed and the frame id; authors = the SDG-Depth "
                   "authors' draw (seed 1000 for every frame), for exactly their inputs.")
@click.option("--limit", type=click.IntRange(min=1), help="Take only the first N frames (in id order).")
@click.option("--overwrite", is_flag=True, help="Redo frames that an earlier run already prepared.")
@click.option("--remove-see-through/--keep-see-through", default=True, show_default=True,
              help="Raw LiDAR scans: drop points hidden from the camera by nearer objects "
                   "(the LiDAR-camera offset lets the LiDAR see behind them).")
@click.option("--strict", is_flag=True,
              help="Skip the frames whose inputs disagree (hints against stereo, swapped or unrectified views) "
                   "instead of warning about them.")
@threads_option()
@json_option("Print the summary as JSON on stdout; no progress bar.")
def prepare(source: Path, out_dir: Path, layout: str, limit: int | None, overwrite: bool, strict: bool, as_json: bool,
            **layout_options: Any) -> None:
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
    from sdgdepth_cli.datasets.options import LayoutOptions
    from sdgdepth_cli.datasets.prepare import prepare_dataset

    options = LayoutOptions(**layout_options)  # the other options are named as its fields
    with DeferredProgress("frames", enabled=not as_json) as display:
        summary = prepare_dataset(source, out_dir, layout, options, limit, overwrite, ProgressObserver(display),
                                  CheckPolicy(strict=strict))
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
