"""The training loop: Adam, gradient clipping, MultiStepLR, non-finite-loss skipping, checkpoints
with exact resume (:mod:`~sdgdepth_cli.training.checkpoint`), per-epoch validation, and data
parallelism under ``torchrun`` (:mod:`~sdgdepth_cli.training.distributed`); what a run is asked for
is :class:`~sdgdepth_cli.training.options.TrainOptions`, its objective
:func:`~sdgdepth_cli.training.losses.compute_loss`.

Output folder ``out``::

    last.pt          newest state (model, optimizer, scheduler, position), what --resume reads
    epoch_NNN.pt     the same after epoch NNN
    model.pt         weights only, after the last epoch (loadable by load_model / infer --weights)
    history.jsonl    one JSON object per finished epoch (losses, skipped steps, lr, validation)

Exactness: the network is initialised from ``seed``; the order of the frames in epoch ``e`` and
their augmentation are functions of ``(seed, e)``, and a checkpoint records the epoch and the step
inside it, so a resumed run performs the same updates as one that was never interrupted (on the
same device and number of processes).
"""

from __future__ import annotations

import json
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
import torch.distributed as dist
from torch import nn
from torch.nn.parallel import DistributedDataParallel
from torch.utils.data import DataLoader, Subset

from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.core.observer import SILENT, Observer
from sdgdepth_cli.io.atomic import write_text_atomic
from sdgdepth_cli.model.checkpoints import load_state, read_checkpoint, save_checkpoint
from sdgdepth_cli.model.network import SDGDepthNet
from sdgdepth_cli.runtime.launch import LaunchContext
from sdgdepth_cli.runtime.precision import autocast, check_precision, fp32_arithmetic
from sdgdepth_cli.training.augment import AugmentConfig
from sdgdepth_cli.training.checkpoint import (
    check_finite,
    check_resumable,
    read_training_checkpoint,
    restore_scheduler,
    write_training_checkpoint,
)
from sdgdepth_cli.training.data import (
    UNCHANGED_VIEWS,
    SampleDraws,
    TrainingFrames,
    ValidationFrames,
    read_training_manifest,
)
from sdgdepth_cli.training.distributed import all_true, epoch_batches, join_process_group, share_buffers
from sdgdepth_cli.training.losses import compute_loss, loss_terms
from sdgdepth_cli.training.options import DEFAULT_BATCH_SIZE, Position, TrainOptions, epoch_line
from sdgdepth_cli.training.sensor import SensorConfig
from sdgdepth_cli.training.validation import validate

LAST_CHECKPOINT = "last.pt"
FINAL_WEIGHTS = "model.pt"
HISTORY = "history.jsonl"
# -- the loop ---------------------------------------------------------------------------------

def _append_history(path: Path, record: dict[str, Any]) -> None:
    old = path.read_text(encoding="utf-8") if path.is_file() else ""
    write_text_atomic(path, old + json.dumps(record) + "\n")


def check_options(options: TrainOptions) -> None:
    """Reject settings the network or the run cannot use, before any work is done."""
    m = options.config.size_multiple
    if options.crop[0] % m or options.crop[1] % m:
        raise InputError(None, f"crop {options.crop[0]}x{options.crop[1]} (height x width) must be a multiple of {m} "
                               "in both sides")
    if options.epochs < 1 or options.batch_size < 1:
        raise InputError(None, "epochs and batch size must be at least 1")
    # The deepest maps (the context nets' bottlenecks) are 1/m of the crop, m bounding every
    # reduction; a learning batch norm needs two values per channel there. Adapt's are frozen.
    if options.self_supervised is None and options.batch_size * (options.crop[0] // m) * (options.crop[1] // m) < 2:
        raise InputError(None, f"crop {options.crop[0]}x{options.crop[1]} (height x width) at batch size "
                               f"{options.batch_size} leaves the network's deepest maps (1/{m} of the crop) one value "
                               f"per channel, too few for batch norm to train on: use --crop {m}x{2 * m} (or "
                               f"{2 * m}x{m}) or larger, or --batch-size 2")
    try:
        check_precision(options.precision)
    except ValueError as exc:
        raise InputError(None, str(exc)) from None
    if list(options.milestones) != sorted(options.milestones) or any(m < 1 for m in options.milestones):
        raise InputError(None, f"milestones must be increasing epoch numbers, got {list(options.milestones)}")


def _check_batch_fits(batch_size: int, processes: int, frames: int) -> None:
    """Refuse a step far larger than the data. Batches are filled by repeating frames (each copy
    cropped and augmented anew), which is fine up to :data:`DEFAULT_BATCH_SIZE`, so the defaults
    train on any number of frames; beyond both that and the frame count a larger batch only grows
    memory (one copy of a frame per batch slot) and is refused."""
    allowed = max(DEFAULT_BATCH_SIZE, frames // processes)
    if batch_size > allowed:
        across = f" per process ({processes} processes)" if processes > 1 else ""
        raise InputError(None, f"batch size {batch_size}{across} is larger than the {frames} training "
                               f"frame{'s' if frames != 1 else ''}: use at most --batch-size {allowed}")


def optimizer_step(loss: torch.Tensor, network: nn.Module, optimizer: torch.optim.Optimizer,
                   scaler: torch.amp.GradScaler, clip_norm: float) -> bool:
    """Backpropagate ``loss``, clip the gradient and update the weights; False (no update) when the
    gradient is not finite. The scaler is updated after every step, skipped ones too: that is what
    lowers the fp16 loss scale after an overflow, and a scaler left un-updated refuses the next
    ``unscale_``."""
    scaler.scale(loss).backward()
    scaler.unscale_(optimizer)
    norm = torch.nn.utils.clip_grad_norm_(network.parameters(), clip_norm)
    ok = bool(torch.isfinite(norm))  # gradients are all-reduced: the same on every process
    if ok:
        scaler.step(optimizer)
    scaler.update()
    return ok


def train(options: TrainOptions, observer: Observer = SILENT) -> dict[str, Any]:
    """Run (or resume) training; returns a summary (epochs, steps, skipped, last validation).
    ``observer`` hears of the ``train`` stage, each step (its loss, learning rate and the steps
    skipped so far) and each epoch (:func:`~sdgdepth_cli.training.options.epoch_line`).

    TF32 is allowed only for precision ``tf32``, in the forward and backward passes alike."""
    check_options(options)
    with fp32_arithmetic(options.precision):
        return _train(options, observer)


def _train(options: TrainOptions, observer: Observer) -> dict[str, Any]:
    run = _build_run(options, observer)
    steps_per_epoch = len(epoch_batches(len(run.frames), options.batch_size, options.seed, 0, run.group))
    position = run.position
    observer.stage("train", options.epochs * steps_per_epoch,
                   min(position.epoch, options.epochs) * steps_per_epoch + position.step_in_epoch)
    while position.epoch < options.epochs and not position.limit_reached(options):
        started = _run_epoch(run)
        if position.limit_reached(options) and position.step_in_epoch < steps_per_epoch:
            run.save(run.out / LAST_CHECKPOINT)  # stopped inside an epoch: a larger limit resumes from here
            break
        _end_epoch(run, started)
    if run.group.is_main:
        check_finite(run.network)
        save_checkpoint(run.out / FINAL_WEIGHTS, run.network.state_dict(), options.config, options.preset)
    return {"out": str(run.out), "epochs": position.epoch, "steps": position.global_step, "skipped": position.skipped,
            "val": run.val_metrics, "processes": run.group.world_size, "device": str(run.device)}


@dataclass
class _Run:
    """What the steps of one training run share: its data, network, optimisation state and position."""

    options: TrainOptions
    observer: Observer
    group: LaunchContext
    device: torch.device
    out: Path
    frames: TrainingFrames
    val_frames: ValidationFrames | None
    network: SDGDepthNet
    model: nn.Module
    """``network``, wrapped for data parallelism under torchrun."""
    optimizer: torch.optim.Optimizer
    scheduler: torch.optim.lr_scheduler.MultiStepLR
    scaler: torch.amp.GradScaler
    position: Position
    val_metrics: dict[str, float] | None = None

    def save(self, path: Path) -> None:
        """A training checkpoint of the current state (by the main process only)."""
        if self.group.is_main:
            write_training_checkpoint(path, self.network, self.optimizer, self.scheduler, self.position, self.options)


def _build_run(options: TrainOptions, observer: Observer) -> _Run:
    """Processes, data, the network (initial, ``init`` or resumed weights) and its optimiser."""
    group, device = join_process_group(options.device)
    if options.precision == "fp16" and device.type != "cuda":
        raise InputError(None, "fp16 training needs a CUDA device (use bf16 or fp32 on the CPU)")
    out = Path(options.out)
    last = out / LAST_CHECKPOINT
    if not options.resume and last.exists():
        raise InputError(last, "output folder already holds a run (pass --resume to continue it, or another --out)")
    supervised = options.self_supervised is None
    entries = [e for path in options.data for e in read_training_manifest(path, with_gt=supervised)]
    frames = TrainingFrames(entries, options.crop, options.seed,
                            augment_config=AugmentConfig() if supervised else UNCHANGED_VIEWS,
                            sensor=SensorConfig() if options.sensor_augmentation else None,
                            hold_out=None if supervised else options.self_supervised.hold_out,
                            draws=SampleDraws(options.repeat, options.hint_patterns, options.vertical_flip))
    _check_batch_fits(options.batch_size, group.world_size, len(frames))
    val_frames = ValidationFrames(read_training_manifest(options.val)) if options.val else None
    network = _initial_network(options)
    network.to(device)
    learning = _learning_parameters(network, options.train_only)
    training_mode(network, options.train_only, options.self_supervised is not None)
    optimizer = torch.optim.Adam(learning, lr=options.lr, betas=(0.9, 0.999))
    scheduler = torch.optim.lr_scheduler.MultiStepLR(optimizer, milestones=list(options.milestones), gamma=options.lr_gamma)
    position = _resume(last, options, network, optimizer, scheduler) if options.resume else Position()
    model: nn.Module = network
    if group.world_size > 1:
        # Some modules (e.g. DDC's unused depth-residual head) take no part in the loss.
        model = DistributedDataParallel(network, device_ids=[device.index] if device.type == "cuda" else None,
                                        find_unused_parameters=True)
    scaler = torch.amp.GradScaler(device.type, enabled=options.precision == "fp16")
    if group.is_main:
        out.mkdir(parents=True, exist_ok=True)
    return _Run(options, observer, group, device, out, frames, val_frames, network, model, optimizer, scheduler,
                scaler, position)


def _initial_network(options: TrainOptions) -> SDGDepthNet:
    """The network seeded by ``options.seed``, with the weights of ``options.init`` where it has them."""
    torch.manual_seed(options.seed)
    network = SDGDepthNet(options.config)
    if options.init is not None and not options.resume:
        fresh = load_state(network, read_checkpoint(options.init).state, str(options.init), allow_missing=True)
        if fresh:
            modules = sorted({k.split(".")[0] for k in fresh})
            warnings.warn(f"{options.init}: no weights for {', '.join(modules)} ({len(fresh)} tensors); "
                          "they start from their initialisation")
    return network


def _learning_parameters(network: SDGDepthNet, train_only: tuple[str, ...]) -> list[nn.Parameter]:
    """The parameters the optimiser updates: all, or those of the ``train_only`` modules (the
    others stop requiring gradients, so their part of the backward pass is not computed)."""
    modules = dict(network.named_children())
    unknown = sorted(set(train_only) - set(modules))
    if unknown:
        raise InputError(None, f"no module {', '.join(unknown)} in this network (its modules: {', '.join(modules)})")
    for name, module in modules.items():
        module.requires_grad_(not train_only or name in train_only)
    return [p for p in network.parameters() if p.requires_grad]


def training_mode(network: SDGDepthNet, train_only: tuple[str, ...] = (), frozen_statistics: bool = False) -> None:
    """``network.train()``, with the batch norms of the modules outside ``train_only`` (when given),
    or of every module (``frozen_statistics``), in eval mode: a frozen module keeps its trained
    statistics, and its training-only outputs."""
    network.train()
    for name, module in network.named_children():
        if frozen_statistics or (train_only and name not in train_only):
            for layer in module.modules():
                if isinstance(layer, nn.modules.batchnorm._BatchNorm):
                    layer.eval()


def _resume(last: Path, options: TrainOptions, network: nn.Module, optimizer: torch.optim.Optimizer,
            scheduler: torch.optim.lr_scheduler.MultiStepLR) -> Position:
    """Load the state of ``last`` into the network and optimiser; where that run stands."""
    payload = read_training_checkpoint(last)
    check_resumable(payload, options, last)
    load_state(network, payload["model"], str(last))
    optimizer.load_state_dict(payload["optimizer"])
    restore_scheduler(scheduler, payload["scheduler"])
    return Position(**payload["position"])


def _run_epoch(run: _Run) -> float:
    """The remaining steps of the current epoch; returns its (resume-adjusted) start time."""
    options, position = run.options, run.position
    run.frames.set_epoch(position.epoch)
    batches = epoch_batches(len(run.frames), options.batch_size, options.seed, position.epoch, run.group)
    indices = [i for batch in batches[position.step_in_epoch:] for i in batch]
    loader = DataLoader(Subset(run.frames, indices), batch_size=options.batch_size, shuffle=False,
                        num_workers=options.workers)
    started = time.monotonic() - position.epoch_seconds
    for batch in loader:
        loss = _train_step(run, {k: v.to(run.device) for k, v in batch.items()})
        position.epoch_seconds = time.monotonic() - started
        run.observer.advance(loss="nan" if loss is None else f"{loss:.3f}",
                             lr=f"{run.optimizer.param_groups[0]['lr']:.2e}", skipped=str(position.skipped))
        if options.save_every and position.global_step % options.save_every == 0:
            run.save(run.out / LAST_CHECKPOINT)
        if all_true(position.limit_reached(options), run.device, run.group):
            break
    return started


def _train_step(run: _Run, batch: dict[str, torch.Tensor]) -> float | None:
    """One optimiser step on ``batch``; its loss, or None when the step was skipped (and counted)
    for a loss or gradient that is not finite."""
    options, position, optimizer = run.options, run.position, run.optimizer
    optimizer.zero_grad(set_to_none=True)
    with autocast(run.device.type, options.precision):
        outputs = run.model(batch["left"], batch["right"], batch["hint"], batch["focal_baseline"])
    outputs = outputs.float()
    losses = compute_loss(outputs, batch, options)
    loss = losses["total"]
    ok = all_true(bool(torch.isfinite(loss)), run.device, run.group)
    ok = ok and optimizer_step(loss, run.network, optimizer, run.scaler, options.clip_norm)
    if ok:
        position.epoch_finite_steps += 1
        for k, v in losses.items():
            position.epoch_loss_sums[k] = position.epoch_loss_sums.get(k, 0.0) + float(v.detach())
    else:
        optimizer.zero_grad(set_to_none=True)
        position.skipped += 1
    position.step_in_epoch += 1
    position.global_step += 1
    return float(loss.detach()) if ok else None


def _end_epoch(run: _Run, started: float) -> None:
    """Close the epoch: its record, the learning-rate schedule, validation, checkpoints, history."""
    position, group = run.position, run.group
    sums, finite_steps = position.epoch_loss_sums, position.epoch_finite_steps
    record: dict[str, Any] = {
        "epoch": position.epoch + 1, "steps": position.global_step, "lr": run.optimizer.param_groups[0]["lr"],
        "loss": sums["total"] / finite_steps if finite_steps else None,
        **{f"loss_{k}": sums[k] / finite_steps if finite_steps else None for k in loss_terms(run.options)},
        "skipped": position.epoch_skipped, "seconds": round(time.monotonic() - started, 3),
    }
    with warnings.catch_warnings():
        # Resumed at the very end of an epoch, this process has made no optimizer step before
        # the scheduler's; the order across the run is still right.
        warnings.filterwarnings("ignore", message="Detected call of `lr_scheduler.step", category=UserWarning)
        run.scheduler.step()
    position.start_epoch()
    if run.val_frames is not None:  # on every process, each a share of the frames
        share_buffers(run.network, group)
        run.val_metrics = validate(run.network, run.val_frames, run.device, group)
        training_mode(run.network, run.options.train_only, run.options.self_supervised is not None)
        record["val"] = run.val_metrics
    if group.is_main:
        run.save(run.out / f"epoch_{position.epoch:03d}.pt")
        run.save(run.out / LAST_CHECKPOINT)
        _append_history(run.out / HISTORY, record)
    run.observer.say(epoch_line(record))
    if group.world_size > 1:
        dist.barrier()
