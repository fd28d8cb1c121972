"""``sdgdepth adapt``: self-supervised adaptation of the network to a rig's own recordings."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import click

from sdgdepth_cli.cli.exit_codes import exit_status_help
from sdgdepth_cli.cli.options import (
    FiniteFloat,
    device_option,
    json_option,
    layout_option,
    out_folder_option,
    preset_option,
    seed_option,
    split_option,
    threads_option,
)
from sdgdepth_cli.cli.train import out_lock, parse_crop, training_observer


@click.command("adapt", epilog=exit_status_help())
@click.argument("source", metavar="INPUT", type=click.Path(path_type=Path))
@out_folder_option("Folder for model.pt (what infer --weights reads), the checkpoints, history.jsonl and report.md.", name="out")
@click.option("--weights", type=click.Path(path_type=Path), default=None,
              help="Weights to start from; default: the bundled 'guided' weights (left untouched).")
@preset_option("Network of --weights when the file records none.")
@click.option("--steps", type=click.IntRange(min=1), default=None,
              help="Optimiser steps in all (default 200 unless --minutes is given).")
@click.option("--minutes", type=FiniteFloat(min=0, min_open=True), default=None,
              help="Stop after this much training time (with --steps: whichever comes first).")
@click.option("--batch-size", type=click.IntRange(min=1), default=1, show_default=True, help="Crops per step.")
@click.option("--crop", default=None, callback=lambda c, p, v: None if v is None else parse_crop(c, p, v),
              help="Training crop HEIGHTxWIDTH, multiples of 128 (default: up to 256x512 inside every frame).")
@click.option("--lr", type=FiniteFloat(min=0, min_open=True), default=1e-4, show_default=True, help="Adam learning rate.")
@seed_option("Seeds the crops, the hidden hints and the frame order.")
@device_option()
@click.option("--workers", type=click.IntRange(min=0), default=0, show_default=True, help="Data-loading worker processes.")
@layout_option("Dataset folder INPUT: its layout (as `sdgdepth prepare --layout`).")
@split_option("Dataset folder INPUT: part(s) to take, as `sdgdepth prepare --split`.")
@threads_option()
@json_option("No progress bar; print the report as JSON on stdout.")
def adapt(source: Path, layout: str, splits: tuple[str, ...], as_json: bool, **options: Any) -> None:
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
    from sdgdepth_cli.inference.inputs import find_manifest, prepare_into
    from sdgdepth_cli.io.atomic import output_folder
    from sdgdepth_cli.training.adapt import AdaptOptions
    from sdgdepth_cli.training.adapt import adapt as run_adaptation

    if options["steps"] is None and options["minutes"] is None:
        options["steps"] = 200
    out = options["out"]
    with out_lock(out):
        output_folder(out)
        manifest = find_manifest(source)
        if manifest is None:
            prepared = prepare_into(source, out, layout, splits)
            manifest = out / "prepared" / "manifest.jsonl"
            if not prepared.entries:
                raise click.ClickException(f"{source}: no frame could be prepared")
        request = AdaptOptions(manifest=manifest, **options)  # the other options are named as its fields
        with training_observer(as_json) as observer:
            report = run_adaptation(request, observer)
    if as_json:
        click.echo(json.dumps(report))
        return
    before, after = report["hold_out_before"], report["hold_out_after"]
    click.echo(f"adapted {report['steps']} steps on {report['frames']} frame(s); hold-out hint MAE "
               f"{before['mae_mm']:.0f} -> {after['mae_mm']:.0f} mm, RMSE {before['rmse_mm']:.0f} -> "
               f"{after['rmse_mm']:.0f} mm; weights: {report['weights']}", file=sys.stderr)
