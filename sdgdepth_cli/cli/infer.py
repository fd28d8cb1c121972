"""``sdgdepth infer``: metric depth maps for every frame of a manifest or dataset folder."""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

import click

from sdgdepth_cli.cli.exit_codes import ExitCode, SomeFailed, exit_status_help
from sdgdepth_cli.cli.groups import option, option_group
from sdgdepth_cli.cli.options import (
    METHOD_CHOICES,
    DatasetFolder,
    FiniteFloat,
    device_field,
    json_option,
    names_text,
    out_field,
    precision_field,
    preset_field,
    threads_option,
)
from sdgdepth_cli.runtime.precision import AUTO, PRECISIONS

if TYPE_CHECKING:  # imported lazily at run time, so that `sdgdepth --help` stays fast
    from sdgdepth_cli.inference import RunSummary
    from sdgdepth_cli.inference.job import InferRequest

FORMAT_CHOICES = {"png": ("png",), "exr": ("exr",), "both": ("png", "exr")}
ENGINE_CHOICES = ("pytorch", "onnxruntime", "torchscript")


def _parse_format(_ctx: click.Context, _param: click.Parameter, name: str) -> tuple[str, ...]:
    """``--format``: the depth file formats it names."""
    return FORMAT_CHOICES[name]


def _format_text(formats: tuple[str, ...]) -> str:
    return next(name for name, named in FORMAT_CHOICES.items() if named == formats)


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


def _scale_text(scale: float | None) -> str:
    return "auto" if scale is None else f"{scale:g}"


def _parse_save(_ctx: click.Context, _param: click.Parameter, save: str) -> frozenset[str]:
    """``--save``: the extra outputs named, comma separated."""
    from sdgdepth_cli.inference import EXTRAS

    extras = {name.strip() for name in save.split(",") if name.strip()}
    if extras - set(EXTRAS):
        raise click.BadParameter(f"unknown output(s) {', '.join(sorted(extras - set(EXTRAS)))}; "
                                 f"choose from {', '.join(EXTRAS)}")
    return frozenset(extras)


def _parse_shard(_ctx: click.Context, _param: click.Parameter, text: str) -> tuple[int, int]:
    """``--shard K/N``: ``(K, N)``."""
    from sdgdepth_cli.inference import Shard

    try:
        shard = Shard.parse(text)
    except ValueError as exc:
        raise click.BadParameter(str(exc)) from None
    return shard.index, shard.count


def _gib_to_mib(_ctx: click.Context, _param: click.Parameter, gib: float | None) -> float | None:
    return None if gib is None else gib * 1024


@dataclass(frozen=True, kw_only=True)
class InferNetwork:
    """What predicts the depth: the network (its weights, preset and engine) or a classical
    method, on which device, in which arithmetic."""

    weights: Path | None = option(
        "weights", type=click.Path(dir_okay=False, path_type=Path), default=None,
        help="Checkpoint: the authors' .pth (e.g. model_kitti.pth) or ours (`sdgdepth convert checkpoint`, which "
             "records the preset); default: the bundled 'guided' weights.")
    preset: str | None = preset_field("Network configuration; default: the one recorded in the checkpoint, else "
                                      "'official' ('guided' without --weights).")
    method: str = option(
        "method", type=click.Choice(METHOD_CHOICES), default="network",
        help="network: SDG-Depth. Or a classical method to compare with, on the same frames and outputs: LiDAR "
             "nearest / linear / morphological (Ku et al.) interpolation, image-guided (joint bilateral) "
             "interpolation, stereo-guided (the same with each hint checked against the right image: the default "
             "network's own prior), or SGBM stereo (no LiDAR).")
    engine: str = option(
        "engine", type=click.Choice(ENGINE_CHOICES), default="pytorch",
        help="Run the network in PyTorch, or a file from `sdgdepth export` given as --weights through onnxruntime "
             "or TorchScript (CPU, fp32, frames of the size it was exported for).")
    device: str = device_field()
    precision: str = precision_field(
        "Arithmetic of the forward pass: fp32 is IEEE fp32 (TF32 off on GPUs); tf32 allows TF32 convolutions and "
        "matrix products on Ampere or newer GPUs; bf16/fp16: autocast. auto: on the first batch, time fp32 and bf16 "
        "(each after a warm-up call) and take bf16 only if it is faster and its depth is within 1 % (mean "
        "relative) of fp32's, else fp32; a rerun keeps the precision its finished frames were made with (each "
        "frame's record holds it).", choices=(AUTO, *PRECISIONS))


@dataclass(frozen=True, kw_only=True)
class InferDataset(DatasetFolder):
    """A dataset folder given as INPUT, and where its KITTI raw drives are."""

    raw_root: Path | None = option(
        "raw-root", type=click.Path(exists=True, file_okay=False, path_type=Path), default=None,
        help="Dataset folder INPUT (kitti-completion): where the KITTI raw drives are.")


@dataclass(frozen=True, kw_only=True)
class InferOutputs:
    """What is written for each frame, and where: the depth files, the extras, the masked pixels."""

    out_dir: Path = out_field("Output folder: DIR/<id>.png (depth, metres x 256) and/or DIR/<id>.exr.")
    formats: tuple[str, ...] = option(
        "format", type=click.Choice(list(FORMAT_CHOICES)), default=("png",), text=_format_text,
        callback=_parse_format, help="Depth file format: 16-bit PNG (x256), float32 EXR, or both.")
    extras: frozenset[str] = option(
        "save", default=frozenset(), text=names_text, metavar="LIST", callback=_parse_save,
        help="Extra outputs, comma separated: disparity, confidence, uncertainty (the depth's standard deviation, "
             "metres), hint, preview, points (a coloured PLY point cloud of the left camera), lidar-points (the "
             "same in the LiDAR's frame, from the calibration's T_cam_lidar) (in DIR/<name>/<id>.*).")
    overwrite: bool = option("overwrite", default=False,
                             help="Recompute frames whose outputs already exist, and remove the maps of frames of "
                                  "another run from --out.")
    max_uncertainty_m: float | None = option(
        "max-uncertainty", type=FiniteFloat(min=0, min_open=True), default=None, metavar="METRES",
        help="Give no value (0, in every map) to the pixels whose depth's standard deviation (--save uncertainty) "
             "exceeds METRES; the summary says how much was masked.")
    mask_unsupported: bool = option(
        "mask-unsupported", default=False,
        help="Give no value (0, in every map) to the pixels that neither LiDAR hints of their colour in reach nor a "
             "stereo match support (the sky, above the LiDAR's field of view); the summary says how much was masked.")


@dataclass(frozen=True, kw_only=True)
class InferRun:
    """How the run goes over the frames: which of them, in batches of how many, at what scale,
    within what memory, with how many threads beside the network, failing which."""

    batch_size: int = option("batch-size", type=click.IntRange(min=1), default=1,
                             help="Frames per forward pass (frames of equal size are batched together).")
    shard: tuple[int, int] = option(
        "shard", default=(0, 1), text=lambda shard: f"{shard[0]}/{shard[1]}", show_default=False, metavar="K/N",
        callback=_parse_shard, help="Process frames K, K+N, K+2N, ... (0-based), e.g. $SLURM_ARRAY_TASK_ID/8.")
    """Frames ``K, K+N, ...`` as ``(K, N)``; (0, 1): all of them."""
    io_threads: int = option("io-threads", type=click.IntRange(min=1), default=2,
                             help="Threads decoding inputs and writing outputs alongside the network.")
    scale: float | None = option(
        "scale", default=1.0, text=_scale_text, metavar="F|auto", callback=_parse_scale,
        help="Run the network on images resized by F (0 < F <= 1; focal length and hints follow) and bring its "
             "maps back to the input size. auto: the largest scale that fits the memory limit and keeps the hinted "
             "disparities inside the network's range.")
    max_width: int | None = option("max-width", type=click.IntRange(min=1), default=None, metavar="PX",
                                   help="Also shrink wider images so the network runs at most PX pixels wide.")
    memory_limit_mib: float | None = option(
        "memory-limit", type=FiniteFloat(min=0, min_open=True), default=None, metavar="GIB", callback=_gib_to_mib,
        help="CPU: refuse, before the first frame, a run whose estimated peak memory exceeds GIB GiB (default: the "
             "memory available now).")
    limit: int | None = option("limit", type=click.IntRange(min=1), default=None,
                               help="Take only the first N frames (manifest order; a dataset folder: id order, as "
                                    "prepare --limit).")
    strict: bool = option("strict", default=False,
                          help="Fail the frames whose inputs disagree (hints against stereo, swapped or unrectified "
                               "views) instead of warning about them.")


def infer_request(input_path: Path, network: InferNetwork, dataset: InferDataset, outputs: InferOutputs,
                  run: InferRun) -> InferRequest:
    """The request of ``sdgdepth infer``, made of its parts."""
    from sdgdepth_cli.inference import Shard
    from sdgdepth_cli.inference.job import InferRequest

    return InferRequest(
        input_path=input_path, out_dir=outputs.out_dir, formats=outputs.formats, extras=outputs.extras,
        overwrite=outputs.overwrite, max_uncertainty_m=outputs.max_uncertainty_m,
        mask_unsupported=outputs.mask_unsupported, weights=network.weights, preset=network.preset,
        method=network.method, engine=network.engine, device=network.device, precision=network.precision,
        layout=dataset.layout, splits=dataset.splits, raw_root=dataset.raw_root, batch_size=run.batch_size,
        shard=Shard(*run.shard), io_threads=run.io_threads, scale=run.scale, max_width=run.max_width,
        memory_limit_mib=run.memory_limit_mib, limit=run.limit, strict=run.strict)


UNSUPPORTED_NOTICE = 0.1
"""From this share of a frame's pixels without support, the summary points to ``--mask-unsupported``."""


def unsupported_line(frame_id: str, share: float) -> str:
    """The summary's line on how much of a frame's depth neither LiDAR nor stereo supports."""
    line = (f"{100 * share:.1f} % of the pixels of frame {frame_id} have neither LiDAR points in reach nor a stereo "
            f"match: their depth is the network's guess")
    if share >= UNSUPPORTED_NOTICE:
        line += "; --mask-unsupported leaves them without a value (and score --protocol held scores the rest)"
    return line


def _format_summary(summary: RunSummary) -> str:
    """The human-readable summary printed at the end of a run."""
    shard = "" if summary.shard == "0/1" else f" (shard {summary.shard})"
    redone = f" ({len(summary.redone)} redone)" if summary.redone else ""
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
    threads = f"{summary.threads} CPU thread{'s' if summary.threads != 1 else ''}"
    threads = threads if summary.engine == "pytorch" else f"{summary.engine}, {threads}"
    lines.append(f"device {summary.device} ({threads}), preset {summary.preset}, {summary.precision_choice or summary.precision}, "
                 f"batch size {summary.batch_size}{scaled}; outputs in {summary.out_dir}")
    if summary.masked:
        shares = list(summary.masked.values())
        lines.append(f"masked {100 * sum(shares) / len(shares):.1f} % of the pixels, no value in every map "
                     f"(mean over the frames written; at most {100 * max(shares):.1f} %)")
    if summary.unsupported_sample is not None:
        lines.append(unsupported_line(*summary.unsupported_sample))
    if summary.frame_warnings:
        frames = len({frame_id for frame_id, _ in summary.frame_warnings})
        lines.append(f"{frames} frame(s) with inputs that disagree (said above; --strict fails them)")
    if summary.beyond_range:
        lines.append(f"{summary.beyond_range} frame(s) had hinted disparities beyond the network's range")
    return "\n".join(lines)


@click.command(short_help="Depth maps for every frame of a manifest or dataset folder.", epilog=exit_status_help(ExitCode.SOME_FAILED))
@click.argument("input_path", metavar="INPUT", type=click.Path(exists=True, path_type=Path))
@option_group(InferOutputs, "outputs")
@option_group(InferNetwork, "network")
@option_group(InferRun, "run")
@option_group(InferDataset, "dataset")
@click.option("--workers", type=click.IntRange(min=1), default=None, hidden=True,
              deprecated="--io-threads replaces it (--workers means processes in train and adapt)")
@threads_option()
@json_option("No progress bar; print a JSON summary on stdout.")
def infer(input_path: Path, outputs: InferOutputs, network: InferNetwork, run: InferRun, dataset: InferDataset,
          workers: int | None, as_json: bool) -> None:
    """Predict depth for every frame of INPUT: a manifest.jsonl from `sdgdepth prepare`, a
    prepared folder, or a dataset folder prepare understands (prepared into DIR/prepared).

    Frames whose outputs exist, made from the same inputs, weights and precision, are skipped,
    so rerunning an interrupted command finishes it; frames made from anything else are redone
    and counted. A frame that fails (unreadable input, non-finite network output, a full disk)
    is reported and the run goes on. Under torchrun each process takes its own shard and GPU;
    for sharded runs over a dataset folder, run `sdgdepth prepare` once first and give its
    manifest. The folder keeps one run's maps: those of an earlier run with other settings
    (method, weights, formats, ...) are replaced, and frames of another run this one does not
    cover are refused (--overwrite removes them). A second run into a folder being written (other
    than another shard) fails at once.

    \b
        sdgdepth infer prepared/manifest.jsonl --out depth/ --weights model_kitti.pth
        sdgdepth infer data/kitti_raw/2011_09_26 --out depth/ --weights model_kitti.pth --format both
    """
    from sdgdepth_cli.cli.progress import DeferredProgress, ProgressObserver
    from sdgdepth_cli.cli.runs import launch_context
    from sdgdepth_cli.inference.job import infer_job
    from sdgdepth_cli.io.folder_lock import folder_lock

    if workers is not None:  # the deprecated spelling of --io-threads
        run = replace(run, io_threads=workers)
    request = infer_request(input_path, network, dataset, outputs, run)
    launch = launch_context()
    mine = request.shard.of_process(launch)
    with (folder_lock(request.out_dir, None if mine.count == 1 else f"shard {mine}"),
          DeferredProgress("frames", enabled=not as_json and launch.local_rank == 0) as display):
        summary = infer_job(request, launch, ProgressObserver(display))
    click.echo(json.dumps(summary.to_json()) if as_json else _format_summary(summary))
    if summary.failed:
        raise SomeFailed(summary.failed)
