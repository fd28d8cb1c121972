"""``sdgdepth train``: train SDG-Depth on a manifest of frames with ground truth."""

from __future__ import annotations

import functools
import json
import sys
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager, contextmanager
from dataclasses import fields, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import click

from sdgdepth_cli.cli.exit_codes import exit_status_help
from sdgdepth_cli.cli.options import (
    FiniteFloat,
    device_option,
    json_option,
    out_folder_option,
    precision_option,
    preset_option,
    seed_option,
    threads_option,
)
from sdgdepth_cli.model.ablation import Ablation

if TYPE_CHECKING:
    from sdgdepth_cli.core.observer import Observer

F = TypeVar("F", bound=Callable[..., Any])


def _parse_ints(_ctx: click.Context, _param: click.Parameter, text: str) -> tuple[int, ...]:
    try:
        values = tuple(int(part) for part in text.split(",") if part.strip())
    except ValueError:
        raise click.BadParameter(f"expected comma-separated epoch numbers, e.g. 14,17,19,24, got {text!r}") from None
    if any(v < 1 for v in values) or list(values) != sorted(set(values)):
        raise click.BadParameter(f"milestones must be increasing epoch numbers >= 1, got {text!r}")
    return values


def _parse_names(_ctx: click.Context, _param: click.Parameter, text: str) -> tuple[str, ...]:
    return tuple(dict.fromkeys(part.strip() for part in text.split(",") if part.strip()))


HINT_PATTERNS = ("uniform", "lines")  # datasets.simulated_lidar.HINT_PATTERNS, literal: --help imports no dataset code


def _parse_patterns(ctx: click.Context, param: click.Parameter, text: str) -> tuple[str, ...]:
    names = _parse_names(ctx, param, text)
    unknown = [name for name in names if name not in HINT_PATTERNS]
    if unknown:
        raise click.BadParameter(f"unknown hint pattern {unknown[0]!r} (use {', '.join(HINT_PATTERNS)})")
    return names


GATE_OFF = "off"


def _parse_gate(_ctx: click.Context, _param: click.Parameter, text: str | None) -> int | str | None:
    if text is None or text.strip().lower() == GATE_OFF:
        return None if text is None else GATE_OFF
    try:
        radius = int(text)
    except ValueError:
        radius = 0
    if radius < 1:
        raise click.BadParameter(f"expected a radius in pixels (1 or more) or {GATE_OFF}, got {text!r}")
    return radius


CROP_MULTIPLE = 128
"""What a training crop's sides must be multiples of: the padding multiple of the network
(``ModelConfig.size_multiple``, itself a multiple of 128), known here without importing torch."""


def parse_crop(_ctx: click.Context, _param: click.Parameter, text: str) -> tuple[int, int]:
    """``HEIGHTxWIDTH`` as ``(height, width)``, both positive multiples of :data:`CROP_MULTIPLE`."""
    h, sep, w = text.lower().partition("x")
    try:
        crop = (int(h), int(w))
    except ValueError:
        crop = (0, 0)
    if not sep or min(crop) <= 0:
        raise click.BadParameter(f"expected HEIGHTxWIDTH in pixels, e.g. 256x512, got {text!r}")
    if crop[0] % CROP_MULTIPLE or crop[1] % CROP_MULTIPLE:
        raise click.BadParameter(f"height {crop[0]} and width {crop[1]} must both be multiples of "
                                 f"{CROP_MULTIPLE}, e.g. 256x512")
    return crop


def out_lock(out: Path) -> AbstractContextManager[Path]:
    """The lock of a training run's ``--out`` (:mod:`~sdgdepth_cli.io.folder_lock`), so that a second
    run into it fails at once; under torchrun each process of the run holds its own part of it."""
    from sdgdepth_cli.cli.infer import launch_context
    from sdgdepth_cli.io.folder_lock import folder_lock

    launch = launch_context()
    return folder_lock(out, None if launch.world_size == 1 else f"process {launch.rank} of {launch.world_size}")


def ablation_options(command: F) -> F:
    """One flag per switch of :class:`Ablation` (``--no-propagation``, ...), which turns it off;
    the command receives them together as ``ablation``."""
    @functools.wraps(command)
    def with_ablation(**kwargs: Any) -> Any:
        given = {f.name: kwargs.pop(f"without_{f.name}") for f in fields(Ablation)}
        return command(ablation=Ablation(**{name: not flag for name, flag in given.items()}), **kwargs)

    for switch in reversed(fields(Ablation)):  # click lists the options of a command bottom-up
        with_ablation = click.option(f"--{switch.metadata['flag']}", f"without_{switch.name}", is_flag=True,
                                     help=switch.metadata["help"])(with_ablation)
    return with_ablation  # type: ignore[return-value]


TRAINING_COLUMNS = ("loss {task.fields[loss]}  lr {task.fields[lr]}  skipped {task.fields[skipped]}",)
"""The progress bar's columns of a training step's status (the loop's ``advance`` fields)."""
TRAINING_FIELDS = {"loss": "-", "lr": "-", "skipped": "0"}


@contextmanager
def training_observer(as_json: bool) -> Iterator[Observer]:
    """The observer of ``train`` and ``adapt``: the progress bar with the step's loss, learning rate
    and skipped steps, and a line per epoch; with ``--json``, silent."""
    from sdgdepth_cli.cli.progress import DeferredProgress, ProgressObserver
    from sdgdepth_cli.core.observer import SILENT

    if as_json:
        yield SILENT
        return
    with DeferredProgress("steps", columns=TRAINING_COLUMNS) as display:
        yield ProgressObserver(display, TRAINING_FIELDS)


@click.command("train", epilog=exit_status_help())
@click.option("--data", "data", required=True, multiple=True, type=click.Path(path_type=Path),
              help="Training manifest (manifest.jsonl from prepare or synth); every frame needs gt_depth. "
                   "Repeat to train on the frames of several manifests together.")
@click.option("--val", "val", type=click.Path(path_type=Path), default=None,
              help="Validation manifest, scored (MAE, RMSE, iMAE, iRMSE) after every epoch.")
@out_folder_option("Folder for last.pt, epoch_NNN.pt, model.pt and history.jsonl.", name="out")
@preset_option("Network: the paper's (official), the CPU-sized one (lite), or lite with a dense prior from "
               "the hints fused with stereo (guided).", default="official")  # model.config.PAPER_PRESET (a test checks)
@click.option("--init", "init", type=click.Path(path_type=Path), default=None,
              help="Start from these weights (any checkpoint load_model reads) instead of random ones.")
@click.option("--epochs", type=click.IntRange(min=1), default=25, show_default=True)
@click.option("--batch-size", type=click.IntRange(min=1), default=4, show_default=True,
              help="Frames per step and process.")
@click.option("--lr", type=FiniteFloat(min=0, min_open=True), default=1e-3, show_default=True,
              help="Adam learning rate.")
@click.option("--milestones", default="14,17,19,24", show_default=True, callback=_parse_ints,
              help="Epochs after which the learning rate halves.")
@click.option("--crop", default="256x512", show_default=True, callback=parse_crop,
              help="Random training crop HEIGHTxWIDTH; multiples of 128.")
@click.option("--resume", is_flag=True, help="Continue the run in --out from its last.pt, exactly.")
@device_option()
@precision_option("fp32: IEEE fp32 (TF32 off on GPUs); tf32: TF32 convolutions and matrix products on Ampere "
                  "or newer GPUs; bf16/fp16: autocast of the forward pass (fp16 needs CUDA).")
@seed_option("Seeds the initial weights, the frame order and the augmentation.")
@click.option("--workers", type=click.IntRange(min=0), default=0, show_default=True,
              help="Data-loading worker processes.")
@click.option("--save-every", type=click.IntRange(min=0), default=0, show_default=True,
              help="Also update last.pt every N steps (0: at the end of each epoch only).")
@ablation_options
@click.option("--train-only", "train_only", default="", metavar="MODULE[,MODULE...]", callback=_parse_names,
              help="Only these top-level modules of the network learn (e.g. fusion,conversion); the others keep "
                   "their weights and batch-norm statistics. Default: all.")
@click.option("--sensor-augmentation", is_flag=True,
              help="Also simulate real sensors: uniformly sampled hints (1-10 %) beside scan lines, exposure, "
                   "gamma and white-balance differences, vignetting, blur, noise, JPEG, vertical mis-rectification.")
@click.option("--repeat", type=click.IntRange(min=1), default=1, show_default=True,
              help="Samples per frame and epoch, each with its own crop, jitter and hints (few scenes, dense "
                   "ground truth: e.g. 50 for a handful of Middlebury scenes).")
@click.option("--hints-from-gt", "hint_patterns", default="", metavar="PATTERN[,PATTERN...]", callback=_parse_patterns,
              help="Draw every sample's hints anew from its dense ground truth (2-8 % of the pixels) in one of "
                   "these patterns, chosen at random: uniform, lines. Default: the manifest's hints.")
@click.option("--vertical-flip", is_flag=True, help="Turn half of the samples upside down (views and maps together).")
@click.option("--stereo-gate", "stereo_gate", default=None, metavar="RADIUS|off", callback=_parse_gate,
              help="Presets with a fusion (guided): stereo counts only where it agrees with the hints within RADIUS "
                   "px; off lets the fusion alone weigh it (for a stereo branch trained on the target domain). "
                   "Default: the preset's. Stored in the checkpoints.")
@click.option("--selection-loss", "selection_loss", type=FiniteFloat(min=0), default=0.0, show_default=True,
              help="Presets with a fusion (guided): weight of a loss that tells the fusion, per pixel, whether stereo "
                   "or the prior is nearer the ground truth (0: the paper's objective only).")
@threads_option()
@json_option("No progress bar; print a JSON summary on stdout.")
def train(preset: str, ablation: Ablation, stereo_gate: int | str | None, selection_loss: float, as_json: bool,
          **options: Any) -> None:
    """Train SDG-Depth with the paper's objective and schedule (Adam, MultiStepLR, clipping).

    Run data-parallel with e.g. `torchrun --nproc-per-node 2 -m sdgdepth_cli train ...`. Example,
    then `sdgdepth infer ... --weights runs/lite/model.pt`:

    \b
        sdgdepth train --data prepared/scenes/manifest.jsonl --out runs/lite --preset lite --epochs 4
        sdgdepth train --data prepared/scenes/manifest.jsonl --out runs/lite --resume
    """
    from sdgdepth_cli.io.atomic import output_folder
    from sdgdepth_cli.model.config import get_preset
    from sdgdepth_cli.training.loop import train as run_training
    from sdgdepth_cli.training.options import LossWeights, TrainOptions

    config = replace(get_preset(preset), ablation=ablation)
    if selection_loss > 0 and config.prior is None:
        raise click.BadParameter(f"needs a preset with a prior fusion (guided), not {preset}",
                                 param_hint="'--selection-loss'")
    if stereo_gate is not None:
        config = replace(config, fusion_evidence_radius=None if stereo_gate == GATE_OFF else stereo_gate)
    request = TrainOptions(config=config, preset=preset, loss_weights=LossWeights(selection=selection_loss), **options)  # the other options are named as its fields
    with out_lock(request.out):  # an --out it created and left empty goes when training fails: bad input leaves no trace
        output_folder(request.out)  # an unwritable --out fails now, not after the first epoch
        with training_observer(as_json) as observer:
            summary = run_training(request, observer)
    if as_json:
        click.echo(json.dumps(summary))
    else:
        click.echo(f"trained {summary['epochs']} epochs ({summary['steps']} steps, {summary['skipped']} skipped); "
                   f"weights: {Path(summary['out']) / 'model.pt'}", file=sys.stderr)
