"""``sdgdepth infer``: metric depth maps for every frame of a manifest or dataset folder."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

import click

from sdgdepth_cli.cli.exit_codes import EXIT_STATUS_HELP, SomeFailed
from sdgdepth_cli.cli.options import (
    METHOD_CHOICES,
    device_option,
    json_option,
    layout_option,
    precision_option,
    preset_option,
    split_option,
)
from sdgdepth_cli.errors import InputError
from sdgdepth_cli.precision import AUTO, PRECISIONS

if TYPE_CHECKING:  # imported lazily at run time, so that `sdgdepth --help` stays fast
    from sdgdepth_cli.inference import RunSummary

FORMAT_CHOICES = {"png": ("png",), "exr": ("exr",), "both": ("png", "exr")}
MAX_LISTED_REDONE = 5


def _parse_scale(_ctx: click.Context, _param: click.Parameter, value: str) -> float | None:
    """``--scale``: a number in (0, 1], or ``auto`` (None)."""
    if value.strip().lower() == "auto":
        return None
    try:
        scale = float(value)
    except ValueError:
        raise click.BadParameter(f"{value!r} is not a number or 'auto'") from None
    if not 0 < scale <= 1:
        raise click.BadParameter(f"{value} is not in (0, 1]; the network never runs larger than the input")
    return scale


def _format_summary(summary: RunSummary) -> str:
    """The human-readable summary printed at the end of a run."""
    shard = "" if summary.shard == "0/1" else f" (shard {summary.shard})"
    redone = f" ({len(summary.redone)} redone: made from other inputs)" if summary.redone else ""
    lines = [f"{summary.frames} frames{shard}: {summary.written} written{redone}, "
             f"{summary.skipped} already done, {summary.failed} failed"]
    if summary.written:
        memory = f"peak memory {summary.peak_rss_mib / 1024:.2f} GiB RAM"
        if summary.peak_gpu_mib is not None:
            memory += f", {summary.peak_gpu_mib / 1024:.2f} GiB GPU"
        lines.append(f"{summary.seconds_per_frame:.3f} s/frame ({summary.frames_per_s:.2f} frames/s), "
                     f"network {summary.network_s / summary.written:.3f} s/frame, {memory}")
    scales = ", ".join(f"{s:g} ({size})" for size, s in summary.scales.items() if s != 1)
    scaled = f", scale {scales}" if scales else ""
    lines.append(f"device {summary.device}, preset {summary.preset}, {summary.precision_choice or summary.precision}, "
                 f"batch size {summary.batch_size}{scaled}; outputs in {summary.out_dir}")
    if summary.beyond_range:
        lines.append(f"{summary.beyond_range} frame(s) had hinted disparities beyond the network's range")
    return "\n".join(lines)


@click.command(short_help="Depth maps for every frame of a manifest or dataset folder.", epilog=EXIT_STATUS_HELP)
@click.argument("input_path", metavar="INPUT", type=click.Path(exists=True, path_type=Path))
@click.option("--out", "out_dir", required=True, type=click.Path(file_okay=False, path_type=Path),
              help="Output folder: DIR/<id>.png (depth, metres x 256) and/or DIR/<id>.exr.")
@click.option("--weights", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Checkpoint: the authors' .pth (e.g. model_kitti.pth) or ours "
                   "(`sdgdepth convert checkpoint`, which records the preset); default: the bundled "
                   "'guided' weights.")
@preset_option("Network configuration; default: the one recorded in the checkpoint, else 'official' "
               "('guided' without --weights).")
@click.option("--method", type=click.Choice(METHOD_CHOICES), default="network", show_default=True,
              help="network: SDG-Depth. Or a classical method to compare with, on the same frames and "
                   "outputs: LiDAR nearest / linear / morphological (Ku et al.) interpolation, image-guided "
                   "(joint bilateral) interpolation, or SGBM stereo (no LiDAR).")
@click.option("--batch-size", type=click.IntRange(min=1), default=1, show_default=True,
              help="Frames per forward pass (frames of equal size are batched together).")
@device_option()
@precision_option("Arithmetic of the forward pass: fp32 is IEEE fp32 (TF32 off on GPUs); tf32 allows TF32 "
                  "convolutions and matrix products on Ampere or newer GPUs; bf16/fp16: autocast. auto: on the "
                  "first batch, time fp32 and bf16 (each after a warm-up call) and take bf16 only if it is faster "
                  "and its depth is within 1 % (mean relative) of fp32's, else fp32; a rerun keeps the precision "
                  "its finished frames were made with (each frame's record holds it).",
                  choices=(AUTO, *PRECISIONS))
@click.option("--format", "output_format", type=click.Choice(list(FORMAT_CHOICES)), default="png",
              show_default=True, help="Depth file format: 16-bit PNG (x256), float32 EXR, or both.")
@click.option("--save", default="", metavar="LIST",
              help="Extra outputs, comma separated: disparity, confidence, hint, preview "
                   "(in DIR/<name>/<id>.*).")
@click.option("--shard", default=None, metavar="K/N",
              help="Process frames K, K+N, K+2N, ... (0-based), e.g. $SLURM_ARRAY_TASK_ID/8.")
@click.option("--overwrite", is_flag=True, help="Recompute frames whose outputs already exist.")
@layout_option("Dataset folder INPUT: its layout (as `sdgdepth prepare --layout`).")
@split_option("Dataset folder INPUT: part(s) to take, as `sdgdepth prepare --split`.")
@click.option("--raw-root", type=click.Path(exists=True, file_okay=False, path_type=Path),
              help="Dataset folder INPUT (kitti-completion): where the KITTI raw drives are.")
@click.option("--workers", type=click.IntRange(min=1), default=2, show_default=True,
              help="Threads decoding inputs and writing outputs alongside the network.")
@click.option("--scale", default="1", show_default=True, metavar="F|auto", callback=_parse_scale,
              help="Run the network on images resized by F (0 < F <= 1; focal length and hints follow) and "
                   "bring its maps back to the input size. auto: the largest scale that fits the memory "
                   "limit and keeps the hinted disparities inside the network's range.")
@click.option("--max-width", type=click.IntRange(min=1), default=None, metavar="PX",
              help="Also shrink wider images so the network runs at most PX pixels wide.")
@click.option("--memory-limit", "memory_limit_gib", type=click.FloatRange(min=0, min_open=True), default=None,
              metavar="GIB", help="CPU: refuse, before the first frame, a run whose estimated peak memory "
                                  "exceeds GIB GiB (default: the memory available now).")
@json_option("No progress bar; print a JSON summary on stdout.")
def infer(input_path: Path, out_dir: Path, weights: Path | None, preset: str | None, method: str, batch_size: int,
          device: str, precision: str, output_format: str, save: str, shard: str | None,
          overwrite: bool, layout: str, splits: tuple[str, ...], raw_root: Path | None, workers: int,
          scale: float | None, max_width: int | None, memory_limit_gib: float | None, as_json: bool) -> None:
    """Predict depth for every frame of INPUT: a manifest.jsonl from `sdgdepth prepare`, a
    prepared folder, or a dataset folder prepare understands (prepared into DIR/prepared).

    Frames whose outputs exist, made from the same inputs, weights and precision, are skipped,
    so rerunning an interrupted command finishes it; frames made from anything else are redone
    and counted. A frame that fails (unreadable input, non-finite network output, a full disk)
    is reported and the run goes on. Under torchrun each process takes its own shard and GPU;
    for sharded runs over a dataset folder, run `sdgdepth prepare` once first and give its
    manifest.

    \b
        sdgdepth infer prepared/manifest.jsonl --out depth/ --weights model_kitti.pth
        sdgdepth infer data/kitti_raw/2011_09_26 --out depth/ --weights model_kitti.pth --format both
    """
    from sdgdepth_cli.cli.progress import progress_bar
    from sdgdepth_cli.inference import EXTRAS, FrameFailure, LaunchContext, OutputSpec, Shard, run_inference
    from sdgdepth_cli.inference.inputs import check_dataset, find_manifest, prepare_into
    from sdgdepth_cli.inference.outputs import check_outputs
    from sdgdepth_cli.inference.plan import ScaleRequest
    from sdgdepth_cli.io.atomic import output_folder
    from sdgdepth_cli.io.provenance import stamp
    from sdgdepth_cli.manifest import read_manifest
    from sdgdepth_cli.baselines import BaselinePredictor
    from sdgdepth_cli.devices import resolve_device
    from sdgdepth_cli.model import bundled_weights, load_model

    extras = {name.strip() for name in save.split(",") if name.strip()}
    if extras - set(EXTRAS):
        raise click.BadParameter(f"unknown output(s) {', '.join(sorted(extras - set(EXTRAS)))}; "
                                 f"choose from {', '.join(EXTRAS)}", param_hint="--save")
    try:
        selected = Shard.parse(shard) if shard else Shard()
    except ValueError as exc:
        raise click.BadParameter(str(exc), param_hint="--shard") from None
    try:
        launch = LaunchContext.from_env()
    except ValueError as exc:
        raise InputError(None, f"torchrun environment: {exc}") from None
    torch_device = resolve_device(device, launch.local_rank)
    if launch.world_size > 1:
        selected = selected.within(Shard(launch.rank, launch.world_size))
    spec = OutputSpec(out_dir, FORMAT_CHOICES[output_format], frozenset(extras))

    manifest = find_manifest(input_path)
    if manifest is not None:
        entries = read_manifest(manifest)
        check_outputs(spec, entries)
    else:
        check_dataset(input_path, layout, splits, raw_root)
    model = (load_model(weights, preset=preset, device=torch_device) if method == "network"
             else BaselinePredictor(method))
    output_folder(out_dir)  # before any frame is run

    not_prepared: list[FrameFailure] = []
    with progress_bar("frames", enabled=not as_json and launch.local_rank == 0) as progress:
        if manifest is None:
            task = progress.add_task("prepare", total=None)
            prepared = prepare_into(input_path, out_dir, layout, splits, raw_root,
                                    lambda done, total, _: progress.update(task, completed=done, total=total))
            check_outputs(spec, prepared.entries)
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

        made_with = {"method": method}
        if method != "network" and precision == AUTO:
            precision = "fp32"  # a classical method has no arithmetic to choose
        if method == "network":
            made_with["weights"] = stamp(weights if weights is not None else bundled_weights(model.preset))
        summary = run_inference(
            model, entries, spec, batch_size=batch_size, precision=precision, shard=selected,
            overwrite=overwrite, made_with=made_with, workers=workers, scale=ScaleRequest(scale, max_width),
            memory_limit_mib=None if memory_limit_gib is None else memory_limit_gib * 1024,
            on_frame=on_frame, on_start=lambda total: progress.update(task, total=total),
            on_warning=lambda line: progress.print(f"warning: {line}", markup=False))
        for frame_id, reason in list(summary.redone.items())[:MAX_LISTED_REDONE]:
            progress.print(f"frame {frame_id} redone: {reason}", markup=False)

    summary.failures[:0] = not_prepared
    summary.failed += len(not_prepared)
    summary.frames += len(not_prepared)
    click.echo(json.dumps(summary.to_json()) if as_json else _format_summary(summary))
    if summary.failed:
        raise SomeFailed(summary.failed)
