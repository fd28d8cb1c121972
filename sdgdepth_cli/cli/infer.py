"""``sdgdepth infer``: metric depth maps for every frame of a manifest or dataset folder."""

from __future__ import annotations

import json
import signal
import sys
from pathlib import Path

import click

from sdgdepth_cli.errors import InputError

FORMAT_CHOICES = {"png": ("png",), "exr": ("exr",), "both": ("png", "exr")}


def _interrupt(signum: int, frame: object) -> None:
    """Turn SIGTERM (``kill``, schedulers' time limits) into the same clean stop as Ctrl-C."""
    raise KeyboardInterrupt


def _format_summary(summary: "RunSummary") -> str:  # noqa: F821 (imported lazily)
    lines = [f"{summary.frames} frames (shard {summary.shard}): {summary.written} written, "
             f"{summary.skipped} already done, {summary.failed} failed"]
    if summary.written:
        memory = f"peak memory {summary.peak_rss_mib / 1024:.2f} GiB RAM"
        if summary.peak_gpu_mib is not None:
            memory += f", {summary.peak_gpu_mib / 1024:.2f} GiB GPU"
        lines.append(f"{summary.seconds_per_frame:.3f} s/frame ({summary.frames_per_s:.2f} frames/s), "
                     f"network {summary.network_s / summary.written:.3f} s/frame, {memory}")
    lines.append(f"device {summary.device}, {summary.precision}, batch size {summary.batch_size}; "
                 f"outputs in {summary.out_dir}")
    return "\n".join(lines)


@click.command(short_help="Depth maps for every frame of a manifest or dataset folder.")
@click.argument("input_path", metavar="INPUT", type=click.Path(exists=True, path_type=Path))
@click.option("--out", "out_dir", required=True, type=click.Path(file_okay=False, path_type=Path),
              help="Output folder: DIR/<id>.png (depth, metres x 256) and/or DIR/<id>.exr.")
@click.option("--weights", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Checkpoint: ours (sdgdepth convert checkpoint) or the authors' .pth. "
                   "Default: the bundled weights.")
@click.option("--preset", default=None,
              help="Network configuration; default: the one recorded in the checkpoint, else 'official'.")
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
@click.option("--workers", type=click.IntRange(min=1), default=2, show_default=True,
              help="Threads decoding inputs and writing outputs alongside the network.")
@click.option("--json", "as_json", is_flag=True, help="No progress bar; print a JSON summary on stdout.")
def infer(input_path: Path, out_dir: Path, weights: Path | None, preset: str | None, batch_size: int,
          device: str, precision: str, output_format: str, save: str, shard: str | None,
          overwrite: bool, workers: int, as_json: bool) -> None:
    """Predict depth for every frame of INPUT: a manifest.jsonl from `sdgdepth prepare`, a
    prepared folder, or a dataset folder prepare understands (prepared into DIR/prepared).

    Frames whose outputs exist are skipped, so rerunning an interrupted command finishes it.
    A frame that fails is reported and the run goes on; the exit code is 1 if any failed.
    Under torchrun, each process takes its own shard of the frames and its own GPU.
    """
    from sdgdepth_cli.inference import EXTRAS, LaunchContext, OutputSpec, Shard, resolve_device, run_inference
    from sdgdepth_cli.inference.inputs import find_manifest, prepare_dataset
    from sdgdepth_cli.manifest import read_manifest
    from sdgdepth_cli.model import load_model

    extras = {name.strip() for name in save.split(",") if name.strip()}
    if extras - set(EXTRAS):
        raise click.BadParameter(f"unknown output(s) {', '.join(sorted(extras - set(EXTRAS)))}; "
                                 f"choose from {', '.join(EXTRAS)}", param_hint="--save")
    try:
        selected = Shard.parse(shard) if shard else Shard()
        launch = LaunchContext.from_env()
        torch_device = resolve_device(device, launch)
    except ValueError as exc:
        raise click.UsageError(str(exc)) from None
    if launch.world_size > 1:
        selected = selected.within(launch.shard)
    spec = OutputSpec(out_dir, FORMAT_CHOICES[output_format], frozenset(extras))

    try:
        manifest = find_manifest(input_path)
        entries = read_manifest(manifest) if manifest is not None else None
        for entry in entries or ():
            spec.paths(entry.id)  # reject unusable ids before any work
        model = load_model(weights, preset=preset, device=torch_device)
        if entries is None:
            entries = prepare_dataset(input_path, out_dir)
    except InputError as exc:
        raise click.ClickException(str(exc)) from None

    show = not as_json and launch.local_rank == 0
    previous = signal.signal(signal.SIGTERM, _interrupt)
    from sdgdepth_cli.cli.progress import progress_bar

    try:
        with progress_bar("frames", enabled=show) as progress:
            task = progress.add_task("infer" if selected.count == 1 else f"infer shard {selected}", total=None)

            def on_frame(frame_id: str, failure: object) -> None:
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
        sys.exit(130)
    finally:
        signal.signal(signal.SIGTERM, previous)

    if as_json:
        click.echo(json.dumps(summary.to_json()))
    else:
        click.echo(_format_summary(summary))
    if summary.failed:
        sys.exit(1)
