"""``sdgdepth train``: train SDG-Depth on a manifest of frames with ground truth."""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

import click

from sdgdepth_cli.cli.exit_codes import exit_status_help
from sdgdepth_cli.cli.groups import option, option_group
from sdgdepth_cli.cli.options import (
    HINT_PATTERNS,
    FiniteFloat,
    device_field,
    json_option,
    names_text,
    out_field,
    parse_crop,
    precision_field,
    preset_field,
    seed_field,
    size_text,
    threads_option,
    workers_field,
)
from sdgdepth_cli.model.ablation import Ablation
from sdgdepth_cli.model.config import PAPER_PRESET
from sdgdepth_cli.training.options import LossWeights, TrainOptions

if TYPE_CHECKING:
    from sdgdepth_cli.model.config import ModelConfig

GATE_OFF = "off"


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


def _parse_patterns(ctx: click.Context, param: click.Parameter, text: str) -> tuple[str, ...]:
    names = _parse_names(ctx, param, text)
    unknown = [name for name in names if name not in HINT_PATTERNS]
    if unknown:
        raise click.BadParameter(f"unknown hint pattern {unknown[0]!r} (use {', '.join(HINT_PATTERNS)})")
    return names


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


@dataclass(frozen=True, kw_only=True)
class TrainData:
    """The frames trained on, those scored after every epoch, and the samples made of them."""

    data: tuple[Path, ...] = option(
        "data", multiple=True, type=click.Path(path_type=Path),
        help="Training manifest (manifest.jsonl from prepare or synth); every frame needs gt_depth. Repeat to train "
             "on the frames of several manifests together.")
    val: Path | None = option("val", type=click.Path(path_type=Path), default=TrainOptions.val,
                              help="Validation manifest, scored (MAE, RMSE, iMAE, iRMSE) after every epoch.")
    crop: tuple[int, int] = option("crop", default=TrainOptions.crop, text=size_text, callback=parse_crop,
                                   help="Random training crop HEIGHTxWIDTH; multiples of 128.")
    sensor_augmentation: bool = option(
        "sensor-augmentation", default=TrainOptions.sensor_augmentation,
        help="Also simulate real sensors: uniformly sampled hints (1-10 %) beside scan lines, exposure, gamma and "
             "white-balance differences, vignetting, blur, noise, JPEG, vertical mis-rectification.")
    repeat: int = option(
        "repeat", type=click.IntRange(min=1), default=TrainOptions.repeat,
        help="Samples per frame and epoch, each with its own crop, jitter and hints (few scenes, dense ground truth: "
             "e.g. 50 for a handful of Middlebury scenes).")
    hint_patterns: tuple[str, ...] = option(
        "hints-from-gt", default=TrainOptions.hint_patterns, text=names_text, metavar="PATTERN[,PATTERN...]",
        callback=_parse_patterns,
        help="Draw every sample's hints anew from its dense ground truth (2-8 % of the pixels) in one of these "
             "patterns, chosen at random: uniform, lines. Default: the manifest's hints.")
    vertical_flip: bool = option("vertical-flip", default=TrainOptions.vertical_flip,
                                 help="Turn half of the samples upside down (views and maps together).")


@dataclass(frozen=True, kw_only=True)
class TrainFolder:
    """The run's folder: where its checkpoints go, whether the run in it continues, how often."""

    out: Path = out_field("Folder for last.pt, epoch_NNN.pt, model.pt and history.jsonl.")
    resume: bool = option("resume", default=TrainOptions.resume,
                          help="Continue the run in --out from its last.pt, exactly.")
    save_every: int = option("save-every", type=click.IntRange(min=0), default=TrainOptions.save_every,
                             help="Also update last.pt every N steps (0: at the end of each epoch only).")


@dataclass(frozen=True, kw_only=True)
class TrainNetwork:
    """The network trained: its preset, the weights it starts from, what of it learns and how its
    fusion is taught; on which device, in which arithmetic."""

    preset: str = preset_field("Network: the paper's (official), the CPU-sized one (lite), or lite with a dense "
                               "prior from the hints fused with stereo (guided).", default=PAPER_PRESET)
    init: Path | None = option("init", type=click.Path(path_type=Path), default=TrainOptions.init,
                               help="Start from these weights (any checkpoint load_model reads) instead of random ones.")
    device: str = device_field()
    precision: str = precision_field("fp32: IEEE fp32 (TF32 off on GPUs); tf32: TF32 convolutions and matrix "
                                     "products on Ampere or newer GPUs; bf16/fp16: autocast of the forward pass "
                                     "(fp16 needs CUDA).")
    train_only: tuple[str, ...] = option(
        "train-only", default=TrainOptions.train_only, text=names_text, metavar="MODULE[,MODULE...]",
        callback=_parse_names,
        help="Only these top-level modules of the network learn (e.g. fusion,conversion); the others keep their "
             "weights and batch-norm statistics. Default: all.")
    stereo_gate: int | str | None = option(
        "stereo-gate", default=None, metavar="RADIUS|off", callback=_parse_gate,
        help="Presets with a fusion (guided): stereo counts only where it agrees with the hints within RADIUS px; "
             "off lets the fusion alone weigh it (for a stereo branch trained on the target domain). Default: the "
             "preset's. Stored in the checkpoints.")
    """A radius in pixels, :data:`GATE_OFF`, or None: the preset's."""
    selection_loss: float = option(
        "selection-loss", type=FiniteFloat(min=0), default=LossWeights.selection,
        help="Presets with a fusion (guided): weight of a loss that tells the fusion, per pixel, whether stereo or "
             "the prior is nearer the ground truth (0: the paper's objective only).")

    def __post_init__(self) -> None:
        from sdgdepth_cli.model.config import get_preset

        if self.selection_loss > 0 and get_preset(self.preset).prior is None:
            raise click.BadParameter(f"needs a preset with a prior fusion (guided), not {self.preset}",
                                     param_hint="'--selection-loss'")

    def config(self, ablation: Ablation) -> ModelConfig:
        """The preset's network with the components ``ablation`` switches off, gated as asked."""
        from sdgdepth_cli.model.config import get_preset

        config = replace(get_preset(self.preset), ablation=ablation)
        if self.stereo_gate is None:
            return config
        return replace(config, fusion_evidence_radius=None if self.stereo_gate == GATE_OFF else self.stereo_gate)


@dataclass(frozen=True, kw_only=True)
class Schedule:
    """How long and how fast the network learns: the paper's Adam and MultiStepLR schedule."""

    epochs: int = option("epochs", type=click.IntRange(min=1), default=TrainOptions.epochs, help=None)
    batch_size: int = option("batch-size", type=click.IntRange(min=1), default=TrainOptions.batch_size,
                             help="Frames per step and process.")
    lr: float = option("lr", type=FiniteFloat(min=0, min_open=True), default=TrainOptions.lr,
                       help="Adam learning rate.")
    milestones: tuple[int, ...] = option("milestones", default=TrainOptions.milestones, text=names_text,
                                         callback=_parse_ints, help="Epochs after which the learning rate halves.")


@dataclass(frozen=True, kw_only=True)
class TrainRun:
    """What the run draws and loads with: its seed and data-loading processes."""

    seed: int = seed_field("Seeds the initial weights, the frame order and the augmentation.")
    workers: int = workers_field()


def train_options(data: TrainData, network: TrainNetwork, ablation: Ablation, schedule: Schedule, run: TrainRun,
                  folder: TrainFolder) -> TrainOptions:
    """The request of ``sdgdepth train``, made of its parts."""
    return TrainOptions(
        data=data.data, val=data.val, crop=data.crop, sensor_augmentation=data.sensor_augmentation,
        repeat=data.repeat, hint_patterns=data.hint_patterns, vertical_flip=data.vertical_flip,
        out=folder.out, resume=folder.resume, save_every=folder.save_every,
        config=network.config(ablation), preset=network.preset, init=network.init, device=network.device,
        precision=network.precision, train_only=network.train_only,
        loss_weights=LossWeights(selection=network.selection_loss),
        epochs=schedule.epochs, batch_size=schedule.batch_size, lr=schedule.lr, milestones=schedule.milestones,
        seed=run.seed, workers=run.workers)


@click.command("train", epilog=exit_status_help())
@option_group(TrainData, "data")
@option_group(TrainFolder, "folder")
@option_group(TrainNetwork, "network")
@option_group(Schedule, "schedule")
@option_group(TrainRun, "run")
@option_group(Ablation, "ablation")
@threads_option()
@json_option("No progress bar; print a JSON summary on stdout.")
def train(data: TrainData, folder: TrainFolder, network: TrainNetwork, schedule: Schedule, run: TrainRun,
          ablation: Ablation, as_json: bool) -> None:
    """Train SDG-Depth with the paper's objective and schedule (Adam, MultiStepLR, clipping).

    Run data-parallel with e.g. `torchrun --nproc-per-node 2 -m sdgdepth_cli train ...`. Example,
    then `sdgdepth infer ... --weights runs/lite/model.pt`:

    \b
        sdgdepth train --data prepared/scenes/manifest.jsonl --out runs/lite --preset lite --epochs 4
        sdgdepth train --data prepared/scenes/manifest.jsonl --out runs/lite --resume
    """
    from sdgdepth_cli.cli.runs import out_lock, training_observer
    from sdgdepth_cli.io.atomic import output_folder
    from sdgdepth_cli.training.loop import train as run_training

    request = train_options(data, network, ablation, schedule, run, folder)
    with out_lock(request.out):  # an --out it created and left empty goes when training fails: bad input leaves no trace
        output_folder(request.out)  # an unwritable --out fails now, not after the first epoch
        with training_observer(as_json) as observer:
            summary = run_training(request, observer)
    if as_json:
        click.echo(json.dumps(summary))
    else:
        click.echo(f"trained {summary['epochs']} epochs ({summary['steps']} steps, {summary['skipped']} skipped); "
                   f"weights: {Path(summary['out']) / 'model.pt'}", file=sys.stderr)
