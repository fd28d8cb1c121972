"""``sdgdepth infer``: metric depth maps for every frame of a manifest or dataset folder."""

from __future__ import annotations

import json
import signal
import sys
from pathlib import Path
from typing import TYPE_CHECKING

import click

from sdgdepth_cli.baselines import METHODS as BASELINE_METHODS
from sdgdepth_cli.baselines import BaselinePredictor
from sdgdepth_cli.cli.prepare import LAYOUT_CHOICES
from sdgdepth_cli.errors import InputError

if TYPE_CHECKING:  # imported lazily at run time, so that `sdgdepth --help` stays fast
    from sdgdepth_cli.inference import OutputSpec, RunSummary
    from sdgdepth_cli.manifest import ManifestEntry

FORMAT_CHOICES = {"png": ("png",), "exr": ("exr",), "both": ("png", "exr")}
EXIT_SOME_FAILED = 3  # as `prepare`: some frames failed, the others were written
EXIT_INTERRUPTED = 130


def _interrupt(signum: int, frame: object) -> None:
    """Turn SIGTERM (``kill``, schedulers' time limits) into the same clean stop as Ctrl-C."""
    raise KeyboardInterrupt


def _check_ids(spec: OutputSpec, entries: list[ManifestEntry]) -> None:
    """Reject frame ids that cannot be output names, before any work (raises InputError)."""
    for entry in entries:
        spec.paths(entry.id)


def _format_summary(summary: RunSummary) -> str:
    """The human-readable summary printed at the end of a run."""
    shard = "" if summary.shard == "0/1" else f" (shard {summary.shard})"
    lines = [f"{summary.frames} frames{shard}: {summary.written} written, "
             f"{summary.skipped} already done, {summary.failed} failed"]
    if summary.written:
        memory = f"peak memory {summary.peak_rss_mib / 1024:.2f} GiB RAM"
        if summary.peak_gpu_mib is not None:
            memory += f", {summary.peak_gpu_mib / 1024:.2f} GiB GPU"
        lines.append(f"{summary.seconds_per_frame:.3f} s/frame ({summary.frames_per_s:.2f} frames/s), "
                     f"network {summary.network_s / summary.written:.3f} s/frame, {memory}")
    lines.append(f"device {summary.device}, preset {summary.preset}, {summary.precision}, batch size {summary.batch_size}; "
                 f"outputs in {summary.out_dir}")
    return "\n".join(lines)


@click.command(short_help="Depth maps for every frame of a manifest or dataset folder.")
@click.argument("input_path", metavar="INPUT", type=click.Path(exists=True, path_type=Path))
@click.option("--out", "out_dir", required=True, type=click.Path(file_okay=False, path_type=Path),
              help="Output folder: DIR/<id>.png (depth, metres x 256) and/or DIR/<id>.exr.")
@click.option("--weights", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Checkpoint: the authors' .pth (e.g. model_kitti.pth) or ours "
                   "(`sdgdepth convert checkpoint`, which records the preset); default: the bundled "
                   "'guided' weights.")
@click.option("--preset", default=None,
              help="Network configuration; default: the one recorded in the checkpoint, else 'official' "
                   "('guided' without --weights).")
@click.option("--method", type=click.Choice(["network", *BASELINE_METHODS]), default="network", show_default=True,
              help="network: SDG-Depth. Or a classical method to compare with, on the same frames and "
                   "outputs: LiDAR nearest / linear / morphological (Ku et al.) interpolation, image-guided "
                   "(joint bilateral) interpolation, or SGBM stereo (no LiDAR).")
@click.option("--batch-size", type=click.IntRange(min=1), default=1, show_default=True,
              help="Frames per forward pass (frames of equal size are batched together).")
@click.option("--device", default="auto", show_default=True,
              help="auto, cpu, cuda or cuda:<index>. auto picks this process's GPU if there is one.")
@click.option("--precision", type=click.Choice(["fp32", "bf16", "fp16"]), default="fp32",
              show_default=True, help="Arithmetic of the forward pass (bf16/fp16: autocast).")
@click.option("--format", "output_format", type=click.Choice(list(FORMAT_CHOICES)), default="png",
              show_default=True, help="Depth file format: 16-bit PNG (x256), float32 EXR, or both.")
@click.option("--save", default="", metavar="LIST",
              help="Extra outputs, comma separated: disparity, confidence, hint, preview "
                   "(in DIR/<name>/<id>.*).")
@click.option("--shard", default=None, metavar="K/N",
              help="Process frames K, K+N, K+2N, ... (0-based), e.g. $SLURM_ARRAY_TASK_ID/8.")
@click.option("--overwrite", is_flag=True, help="Recompute frames whose outputs already exist.")
@click.option("--layout", type=click.Choice(LAYOUT_CHOICES), default="auto", show_default=True,
              help="Dataset folder INPUT: its layout (as `sdgdepth prepare --layout`).")
@click.option("--split", "splits", multiple=True, metavar="NAME",
              help="Dataset folder INPUT: part(s) to take, as `sdgdepth prepare --split`.")
@click.option("--raw-root", type=click.Path(exists=True, file_okay=False, path_type=Path),
              help="Dataset folder INPUT (kitti-completion): where the KITTI raw drives are.")
@click.option("--workers", type=click.IntRange(min=1), default=2, show_default=True,
              help="Threads decoding inputs and writing outputs alongside the network.")
@click.option("--json", "as_json", is_flag=True, help="No progress bar; print a JSON summary on stdout.")
def infer(input_path: Path, out_dir: Path, weights: Path | None, preset: str | None, method: str, batch_size: int,
          device: str, precision: str, output_format: str, save: str, shard: str | None,
          overwrite: bool, layout: str, splits: tuple[str, ...], raw_root: Path | None, workers: int,
          as_json: bool) -> None:
    """Predict depth for every frame of INPUT: a manifest.jsonl from `sdgdepth prepare`, a
    prepared folder, or a dataset folder prepare understands (prepared into DIR/prepared).

    Frames whose outputs exist are skipped, so rerunning an interrupted command finishes it.
    A frame that fails is reported and the run goes on. Exit status: 0 all frames done, 3 some
    failed (listed), 1 nothing could be done (bad weights, manifest or folder), 2 bad command
    line, 130 interrupted. Under torchrun each process takes its own shard and GPU; for sharded
    runs over a dataset folder, run `sdgdepth prepare` once first and give its manifest.

    \b
        sdgdepth infer prepared/manifest.jsonl --out depth/ --weights model_kitti.pth
        sdgdepth infer data/kitti_raw/2011_09_26 --out depth/ --weights model_kitti.pth --format both
    """
    from sdgdepth_cli.inference import (
        EXTRAS,
        FrameFailure,
        LaunchContext,
        OutputSpec,
        Shard,
        run_inference,
    )
    from sdgdepth_cli.inference.inputs import check_dataset, find_manifest, prepare_into
    from sdgdepth_cli.manifest import read_manifest
    from sdgdepth_cli.model import load_model, resolve_device

    extras = {name.strip() for name in save.split(",") if name.strip()}
    if extras - set(EXTRAS):
        raise click.BadParameter(f"unknown output(s) {', '.join(sorted(extras - set(EXTRAS)))}; "
                                 f"choose from {', '.join(EXTRAS)}", param_hint="--save")
    try:
        selected = Shard.parse(shard) if shard else Shard()
        launch = LaunchContext.from_env()
        torch_device = resolve_device(device, launch.local_rank)
    except (ValueError, InputError) as exc:
        raise click.UsageError(str(exc)) from None
    if launch.world_size > 1:
        selected = selected.within(Shard(launch.rank, launch.world_size))
    spec = OutputSpec(out_dir, FORMAT_CHOICES[output_format], frozenset(extras))

    split_names = tuple(part.strip() for value in splits for part in value.split(",") if part.strip())
    try:
        manifest = find_manifest(input_path)
        if manifest is not None:
            entries = read_manifest(manifest)
            _check_ids(spec, entries)
        else:
            check_dataset(input_path, layout, split_names, raw_root)
        model = (load_model(weights, preset=preset, device=torch_device) if method == "network"
                 else BaselinePredictor(method))
    except InputError as exc:
        raise click.ClickException(str(exc)) from None

    from sdgdepth_cli.cli.progress import progress_bar

    not_prepared = []
    previous = signal.signal(signal.SIGTERM, _interrupt)
    try:
        with progress_bar("frames", enabled=not as_json and launch.local_rank == 0) as progress:
            if manifest is None:
                task = progress.add_task("prepare", total=None)
                try:
                    prepared = prepare_into(input_path, out_dir, layout, split_names, raw_root,
                                            lambda done, total, _: progress.update(task, completed=done, total=total))
                    _check_ids(spec, prepared.entries)
                except InputError as exc:
                    raise click.ClickException(str(exc)) from None
                entries = prepared.entries
                if selected.index == 0:  # one process reports the frames prepare skipped
                    not_prepared = prepared.skipped
                for failure in not_prepared:
                    progress.print(f"frame {failure.id} failed: {failure.reason}", markup=False)

            task = progress.add_task("infer" if selected.count == 1 else f"infer shard {selected}", total=None)

            def on_frame(frame_id: str, failure: FrameFailure | None) -> None:
                if failure is not None:
                    progress.print(f"frame {frame_id} failed: {failure.reason}", markup=False)
                progress.advance(task)

            summary = run_inference(
                model, entries, spec, batch_size=batch_size, precision=precision, shard=selected,
                overwrite=overwrite, workers=workers, on_frame=on_frame,
                on_start=lambda total: progress.update(task, total=total))
    except KeyboardInterrupt:
        click.echo("interrupted: finished files are kept; rerun the same command to complete the run",
                   err=True)
        sys.exit(EXIT_INTERRUPTED)
    finally:
        signal.signal(signal.SIGTERM, previous)

    summary.failures[:0] = not_prepared
    summary.failed += len(not_prepared)
    summary.frames += len(not_prepared)
    click.echo(json.dumps(summary.to_json()) if as_json else _format_summary(summary))
    if summary.failed:
        sys.exit(EXIT_SOME_FAILED)
