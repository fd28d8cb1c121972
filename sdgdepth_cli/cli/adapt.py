"""``sdgdepth adapt``: self-supervised adaptation of the network to a rig's own recordings."""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import click

from sdgdepth_cli.cli.exit_codes import exit_status_help
from sdgdepth_cli.cli.groups import option, option_group
from sdgdepth_cli.cli.options import (
    DatasetFolder,
    FiniteFloat,
    device_field,
    json_option,
    out_folder_option,
    parse_crop,
    preset_field,
    seed_field,
    threads_option,
    workers_field,
)

if TYPE_CHECKING:
    from sdgdepth_cli.training.adapt import AdaptOptions

DEFAULT_STEPS = 200
"""The steps of a run given neither --steps nor --minutes (``AdaptOptions.steps``, literal: a test checks)."""


@dataclass(frozen=True, kw_only=True)
class AdaptNetwork:
    """The network adapted: the weights it starts from, and the device it learns on."""

    weights: Path | None = option("weights", type=click.Path(path_type=Path), default=None,
                                  help="Weights to start from; default: the bundled 'guided' weights (left untouched).")
    preset: str | None = preset_field("Network of --weights when the file records none.")
    device: str = device_field()


@dataclass(frozen=True, kw_only=True)
class AdaptSchedule:
    """How long and how fast it learns: steps or minutes (whichever comes first), crops, learning rate."""

    steps: int | None = option("steps", type=click.IntRange(min=1), default=None,
                               help="Optimiser steps in all (default 200 unless --minutes is given).")
    minutes: float | None = option("minutes", type=FiniteFloat(min=0, min_open=True), default=None,
                                   help="Stop after this much training time (with --steps: whichever comes first).")
    batch_size: int = option("batch-size", type=click.IntRange(min=1), default=1, help="Crops per step.")
    crop: tuple[int, int] | None = option(
        "crop", default=None, callback=parse_crop,
        help="Training crop HEIGHTxWIDTH, multiples of 128 (default: up to 256x512 inside every frame).")
    lr: float = option("lr", type=FiniteFloat(min=0, min_open=True), default=1e-4, help="Adam learning rate.")

    @property
    def stop_steps(self) -> int | None:
        """The steps the run stops after: --steps, else :data:`DEFAULT_STEPS` unless --minutes is given."""
        return DEFAULT_STEPS if self.steps is None and self.minutes is None else self.steps


@dataclass(frozen=True, kw_only=True)
class AdaptRun:
    """What the run draws and loads with: its seed and data-loading processes."""

    seed: int = seed_field("Seeds the crops, the hidden hints and the frame order.")
    workers: int = workers_field()


def adapt_options(manifest: Path, out: Path, network: AdaptNetwork, schedule: AdaptSchedule,
                  run: AdaptRun) -> AdaptOptions:
    """The request of ``sdgdepth adapt`` on the frames of ``manifest``, made of its parts."""
    from sdgdepth_cli.training.adapt import AdaptOptions

    return AdaptOptions(
        manifest=manifest, out=out, weights=network.weights, preset=network.preset, device=network.device,
        steps=schedule.stop_steps, minutes=schedule.minutes, batch_size=schedule.batch_size, crop=schedule.crop,
        lr=schedule.lr, seed=run.seed, workers=run.workers)


@click.command("adapt", epilog=exit_status_help())
@click.argument("source", metavar="INPUT", type=click.Path(path_type=Path))
@out_folder_option("Folder for model.pt (what infer --weights reads), the checkpoints, history.jsonl and report.md.", name="out")
@option_group(AdaptNetwork, "network")
@option_group(AdaptSchedule, "schedule")
@option_group(AdaptRun, "run")
@option_group(DatasetFolder, "dataset")
@threads_option()
@json_option("No progress bar; print the report as JSON on stdout.")
def adapt(source: Path, out: Path, network: AdaptNetwork, schedule: AdaptSchedule, run: AdaptRun,
          dataset: DatasetFolder, as_json: bool) -> None:
    """Fit the network to your rig from its own frames, without ground truth.

    INPUT is a manifest.jsonl from `sdgdepth prepare`, a prepared folder, or a dataset folder
    (prepared into OUT/prepared). The stereo pair and the LiDAR supervise the network: hints hidden
    from its input, the right image warped into the left one, smooth disparity. Ground-truth files
    are never opened. Rerun the same command to resume an interrupted run; score the result with
    `sdgdepth infer --weights OUT/model.pt` and `sdgdepth score` where you have ground truth, or
    read the hold-out hint error in OUT/report.md.

    \b
        sdgdepth adapt prepared/my_rig/manifest.jsonl --out adapted/ --minutes 10
        sdgdepth infer prepared/my_rig/manifest.jsonl --out depth/ --weights adapted/model.pt
    """
    from sdgdepth_cli.cli.runs import out_lock, training_observer
    from sdgdepth_cli.inference.inputs import find_manifest, prepare_into
    from sdgdepth_cli.io.atomic import output_folder
    from sdgdepth_cli.training.adapt import adapt as run_adaptation

    with out_lock(out):
        output_folder(out)
        manifest = find_manifest(source)
        if manifest is None:
            prepared = prepare_into(source, out, dataset.layout, dataset.splits)
            manifest = out / "prepared" / "manifest.jsonl"
            if not prepared.entries:
                raise click.ClickException(f"{source}: no frame could be prepared")
        request = adapt_options(manifest, out, network, schedule, run)
        with training_observer(as_json) as observer:
            report = run_adaptation(request, observer)
    if as_json:
        click.echo(json.dumps(report))
        return
    before, after = report["hold_out_before"], report["hold_out_after"]
    click.echo(f"adapted {report['steps']} steps on {report['frames']} frame(s); hold-out hint MAE "
               f"{before['mae_mm']:.0f} -> {after['mae_mm']:.0f} mm, RMSE {before['rmse_mm']:.0f} -> "
               f"{after['rmse_mm']:.0f} mm; weights: {report['weights']}", file=sys.stderr)
