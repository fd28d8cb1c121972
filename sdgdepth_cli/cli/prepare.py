"""``sdgdepth prepare``: a dataset folder -> sparse hint maps + ``manifest.jsonl`` (see :mod:`sdgdepth_cli.prepare`)."""

from __future__ import annotations

import json
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import click

# Kept literal so that ``sdgdepth --help`` does not import the dataset code (checked by a test).
LAYOUT_CHOICES = ("auto", "kitti-completion", "ms2", "kitti-raw", "vkitti2", "generic")
HINT_SAMPLING_CHOICES = ("per-frame", "authors")  # datasets.record.HINT_SAMPLERS, literal for the same reason
EXIT_SOME_SKIPPED = 3
MAX_LISTED_SKIPS = 20


@click.command("prepare")
@click.argument("source", type=click.Path(exists=True, file_okay=False, path_type=Path))
@click.option("--out", "out_dir", required=True, type=click.Path(file_okay=False, path_type=Path),
              help="Output folder: hints/, manifest.jsonl (created; a rerun resumes here).")
@click.option("--layout", type=click.Choice(LAYOUT_CHOICES), default="auto", show_default=True,
              help="Dataset layout; 'auto' detects it from the folder structure and says which.")
@click.option("--split", "splits", multiple=True, metavar="NAME",
              help="Part(s) to take; repeat or comma-separate. kitti-completion: train, val, "
                   "val_selection_cropped. ms2: train, test, val (300 of the test frames) or a "
                   "sequence. kitti-raw: a date or drive name. vkitti2: train, test, SceneNN, a "
                   "variation or SceneNN/variation. Default: all.")
@click.option("--raw-root", type=click.Path(exists=True, file_okay=False, path_type=Path),
              help="kitti-completion: folder of the KITTI raw date folders (images, calibration) "
                   "when they are not under SOURCE.")
@click.option("--hint-density", type=click.FloatRange(0, 1, min_open=True), default=0.05, show_default=True,
              help="vkitti2: fraction of the pixels sampled from ground truth as hints.")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True, help="vkitti2: seed of the hint sampling.")
@click.option("--hint-sampling", type=click.Choice(HINT_SAMPLING_CHOICES), default="per-frame", show_default=True,
              help="vkitti2: per-frame = seeded by --seed and the frame id; authors = the SDG-Depth "
                   "authors' draw (seed 1000 for every frame), for exactly their inputs.")
@click.option("--limit", type=click.IntRange(min=1), help="Take only the first N frames (in id order).")
@click.option("--overwrite", is_flag=True, help="Redo frames that an earlier run already prepared.")
@click.option("--remove-see-through/--keep-see-through", default=True, show_default=True,
              help="Raw LiDAR scans: drop points hidden from the camera by nearer objects "
                   "(the LiDAR-camera offset lets the LiDAR see behind them).")
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON on stdout; no progress bar.")
def prepare(
    source: Path,
    out_dir: Path,
    layout: str,
    splits: tuple[str, ...],
    raw_root: Path | None,
    hint_density: float,
    seed: int,
    hint_sampling: str,
    limit: int | None,
    overwrite: bool,
    remove_see_through: bool,
    as_json: bool,
) -> None:
    """Read a stereo-LiDAR dataset in SOURCE and write sparse hints and a manifest to --out.

    Writes, per frame, hints/<id>_depth.png (metres x 256) and hints/<id>_disparity.png
    (pixels x 256), and one line per frame in manifest.jsonl, which `infer` and `score` read.
    Images and ground truth are referenced in place. Frames that cannot be prepared are skipped
    and listed; the exit status is then 3 (0 = all frames prepared).

    Layouts: kitti-completion (train/, val/, val_selection_cropped/ + raw drives), ms2
    (sync_data/<seq>/rgb/img_left + proj_depth/), kitti-raw (<date>/<drive>_sync with
    velodyne_points), vkitti2 (Scene*/<variation>/frames), generic (left/, right/, lidar/,
    calib.json). Example:

    \b
        sdgdepth prepare data/kitti_depth --out prepared/kitti --split val
    """
    from rich.console import Console

    from sdgdepth_cli.datasets.options import LayoutOptions
    from sdgdepth_cli.errors import InputError
    from sdgdepth_cli.prepare import prepare_dataset

    split_names = tuple(part.strip() for value in splits for part in value.split(",") if part.strip())
    options = LayoutOptions(split_names, raw_root, hint_density, seed, remove_see_through, hint_sampling)
    err = Console(stderr=True)
    show_progress = not as_json and err.is_terminal
    try:
        with _progress_bar(err, show_progress) as on_progress:
            summary = prepare_dataset(source, out_dir, layout, options, limit, overwrite, on_progress)
    except InputError as exc:
        raise click.ClickException(str(exc)) from None
    if as_json:
        click.echo(json.dumps(summary.to_json()))
    else:
        _print_summary(Console(), summary)
    if summary.skipped:
        sys.exit(EXIT_SOME_SKIPPED)


@contextmanager
def _progress_bar(console, enabled: bool) -> Iterator[Callable[[int, int, str], None] | None]:
    """A rich progress bar on stderr, fed by ``prepare_dataset``'s callback; None when hidden."""
    if not enabled:
        yield None
        return
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    columns = (TextColumn("preparing"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
               TextColumn("{task.description}"))
    with Progress(*columns, console=console, transient=True) as bar:
        task = bar.add_task("", total=None)

        def update(done: int, total: int, frame_id: str) -> None:
            bar.update(task, completed=done, total=total, description=frame_id)

        yield update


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
        ("skipped", str(len(summary.skipped))),
        ("hint density (written)", density),
        ("manifest", str(summary.manifest)),
    ):
        table.add_row(name, value)
    console.print(table)
    if summary.skipped:
        console.print("skipped frames (one line each: file: why):")
        for frame in summary.skipped[:MAX_LISTED_SKIPS]:
            console.print(f"  {frame.id}  {frame.reason}", soft_wrap=True, markup=False, highlight=False)
        more = len(summary.skipped) - MAX_LISTED_SKIPS
        if more > 0:
            console.print(f"  ... and {more} more (--json lists them all)")
