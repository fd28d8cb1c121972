"""The training loop: Adam, gradient clipping, MultiStepLR, non-finite-loss skipping, checkpoints
with exact resume, per-epoch validation, and data parallelism under ``torchrun``.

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
import math
import time
import warnings
from collections import Counter
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import torch
import torch.distributed as dist
from torch import nn
from torch.nn.parallel import DistributedDataParallel
from torch.utils.data import DataLoader, Subset

from sdgdepth_cli.ablation import Ablation
from sdgdepth_cli.errors import InputError
from sdgdepth_cli.io.atomic import write_text_atomic
from sdgdepth_cli.launch import LaunchContext
from sdgdepth_cli.devices import resolve_device
from sdgdepth_cli.model.checkpoints import FORMAT_NAME, load_state, read_checkpoint, recorded_config, save_checkpoint
from sdgdepth_cli.model.config import ModelConfig, config_to_dict
from sdgdepth_cli.model.network import SDGDepthNet
from sdgdepth_cli.model.outputs import NetworkOutput
from sdgdepth_cli.precision import autocast, check_precision, fp32_arithmetic
from sdgdepth_cli.training.augment import AugmentConfig
from sdgdepth_cli.training.data import UNCHANGED_VIEWS, TrainingFrames, ValidationFrames, read_training_manifest
from sdgdepth_cli.training.losses import LossWeights, sdg_depth_loss
from sdgdepth_cli.training.self_supervised import SelfSupervisedWeights, self_supervised_loss
from sdgdepth_cli.training.sensor import SensorConfig
from sdgdepth_cli.training.validation import validate

LAST_CHECKPOINT = "last.pt"
FINAL_WEIGHTS = "model.pt"
HISTORY = "history.jsonl"
DEFAULT_BATCH_SIZE = 4
"""The default frames per step and process; batches may repeat frames up to this size."""


@dataclass(frozen=True)
class TrainOptions:
    """Everything a training run depends on (the defaults are the authors' KITTI schedule).

    ``data``: the training manifests, whose frames are used together (in order).
    """

    data: tuple[Path, ...]
    out: Path
    config: ModelConfig
    """The network to train (a preset's config, possibly with components switched off)."""
    preset: str = "custom"
    """The name checkpoints record beside ``config`` (the preset it was made from); a label only."""
    val: Path | None = None
    init: Path | None = None
    epochs: int = 25
    batch_size: int = DEFAULT_BATCH_SIZE
    lr: float = 1e-3
    milestones: tuple[int, ...] = (14, 17, 19, 24)
    lr_gamma: float = 0.5
    crop: tuple[int, int] = (256, 512)
    clip_norm: float = 1.0
    resume: bool = False
    device: str = "auto"
    precision: str = "fp32"
    seed: int = 0
    workers: int = 0
    save_every: int = 0
    """Also write ``last.pt`` every this many steps (0: only at the end of each epoch)."""
    loss_weights: LossWeights = LossWeights()
    train_only: tuple[str, ...] = ()
    """Top-level modules of the network that learn (e.g. ``("fusion", "conversion")``); the others
    keep their weights and batch-norm statistics. Empty: all of them."""
    sensor_augmentation: bool = False
    """Also simulate real sensors (:mod:`sdgdepth_cli.training.sensor`): uniform hints beside scan
    lines, exposure/white-balance differences, blur, noise, JPEG, vertical mis-rectification."""
    self_supervised: SelfSupervisedWeights | None = None
    """The objective of ``adapt`` (:mod:`~sdgdepth_cli.training.self_supervised`) instead of the
    paper's: no ground truth is read, the views are only cropped, and the batch norms keep their
    trained statistics (a few frames of one rig, one crop a step, would otherwise replace them).
    None: the paper's objective."""
    max_steps: int | None = None
    """Stop after this many steps in all (mid-epoch too); None: after ``epochs``."""
    max_seconds: float | None = None
    """Stop at the first step that ends past this many seconds of training in all (resumed
    runs count the time before the interruption); None: no time limit."""


class TrainingObserver(Protocol):
    """Receives progress; the CLI draws a progress bar with it."""

    def on_start(self, total_steps: int, done_steps: int) -> None: ...
    def on_step(self, loss: float | None, lr: float) -> None: ...
    def on_epoch(self, record: dict[str, Any]) -> None: ...


class SilentObserver:
    def on_start(self, total_steps: int, done_steps: int) -> None: ...
    def on_step(self, loss: float | None, lr: float) -> None: ...
    def on_epoch(self, record: dict[str, Any]) -> None: ...


@dataclass
class Position:
    """Where a run stands: finished epochs, steps done inside the current epoch, counters.

    The ``epoch_*`` fields accumulate the current epoch's statistics, so that an epoch resumed
    part-way reports the same mean losses, skipped steps and time as an uninterrupted one.
    """

    epoch: int = 0
    step_in_epoch: int = 0
    global_step: int = 0
    skipped: int = 0
    epoch_loss_sums: dict[str, float] = field(default_factory=dict)
    epoch_finite_steps: int = 0
    epoch_seconds: float = 0.0
    seconds_before_epoch: float = 0.0
    """Training time of the finished epochs."""

    @property
    def epoch_skipped(self) -> int:
        """Steps of the current epoch skipped for a non-finite loss or gradient."""
        return self.step_in_epoch - self.epoch_finite_steps

    def start_epoch(self) -> None:
        """Close the finished epoch: the next one starts at its first step with empty statistics."""
        self.epoch += 1
        self.step_in_epoch = 0
        self.seconds_before_epoch += self.epoch_seconds
        self.epoch_loss_sums, self.epoch_finite_steps, self.epoch_seconds = {}, 0, 0.0

    def limit_reached(self, options: TrainOptions) -> bool:
        """Whether ``options.max_steps`` or ``options.max_seconds`` ends the run here."""
        steps = options.max_steps is not None and self.global_step >= options.max_steps
        return steps or (options.max_seconds is not None
                         and self.seconds_before_epoch + self.epoch_seconds >= options.max_seconds)


# -- processes and devices --------------------------------------------------------------------

def join_process_group(device: str) -> tuple[LaunchContext, torch.device]:
    """Initialise ``torch.distributed`` when started by ``torchrun`` (gloo on the CPU, nccl on GPUs)."""
    group = LaunchContext.from_env()
    resolved = resolve_device(device, group.local_rank)
    if group.world_size == 1:
        return group, resolved
    if resolved.type == "cuda":
        torch.cuda.set_device(resolved)
    if not dist.is_initialized():
        dist.init_process_group("nccl" if resolved.type == "cuda" else "gloo")
    return group, resolved


def epoch_batches(n: int, batch_size: int, seed: int, epoch: int, group: LaunchContext) -> list[list[int]]:
    """This process's batches of frame indices in ``epoch``: a seeded permutation, repeated to
    fill whole batches for every process so that all processes take the same number of steps."""
    per_step = batch_size * group.world_size
    steps = max(1, math.ceil(n / per_step))
    order = np.random.default_rng([seed, epoch]).permutation(n)
    order = np.resize(order, steps * per_step)
    return [order[(s * group.world_size + group.rank) * batch_size:][:batch_size].tolist() for s in range(steps)]


def _all_true(flag: bool, device: torch.device, group: LaunchContext) -> bool:
    """True when ``flag`` holds on every process (one all-reduce under torchrun)."""
    if group.world_size == 1:
        return flag
    value = torch.tensor([1.0 if flag else 0.0], device=device)
    dist.all_reduce(value, op=dist.ReduceOp.MIN)
    return bool(value.item() > 0)


def _share_buffers(network: nn.Module, group: LaunchContext) -> None:
    """Give every process rank 0's batch-norm statistics (those its checkpoint holds): DDP sends
    them at the start of each forward pass, which then updates them with the process's own batch."""
    if group.world_size > 1:
        for buffer in network.buffers():
            dist.broadcast(buffer, 0)


# -- checkpoints ------------------------------------------------------------------------------

def _scheduler_state(scheduler: torch.optim.lr_scheduler.MultiStepLR) -> dict[str, Any]:
    """The scheduler's state with its ``Counter`` as a plain dict, loadable with ``weights_only``."""
    state = scheduler.state_dict()
    state["milestones"] = dict(state["milestones"])
    return state


def _restore_scheduler(scheduler: torch.optim.lr_scheduler.MultiStepLR, state: dict[str, Any]) -> None:
    state = dict(state)
    state["milestones"] = Counter(state["milestones"])
    scheduler.load_state_dict(state)


def _check_finite(network: nn.Module) -> None:
    bad = [name for name, p in network.state_dict().items() if p.is_floating_point() and not bool(torch.isfinite(p).all())]
    if bad:
        raise RuntimeError(f"non-finite values in {bad[0]} (+{len(bad) - 1} more); refusing to write a checkpoint")


def write_training_checkpoint(path: Path, network: nn.Module, optimizer: torch.optim.Optimizer,
                              scheduler: torch.optim.lr_scheduler.MultiStepLR, position: Position,
                              options: TrainOptions) -> None:
    """Our checkpoint format with everything needed to resume exactly."""
    _check_finite(network)
    save_checkpoint(path, network.state_dict(), options.config, options.preset, extra={
        "optimizer": optimizer.state_dict(),
        "scheduler": _scheduler_state(scheduler),
        "position": asdict(position),
        "seed": options.seed,
        "sensor_augmentation": options.sensor_augmentation,
        "train_only": list(options.train_only),
        **_recorded_settings(options),
    })


def _recorded_settings(options: TrainOptions) -> dict[str, Any]:
    """What else a resumed run must share with the run it continues (checked by ``_check_resumable``;
    checkpoints written before these were recorded are not checked for them)."""
    return {"lr": options.lr, "batch_size": options.batch_size, "crop": list(options.crop),
            "self_supervised": asdict(options.self_supervised) if options.self_supervised is not None else None}


def read_training_checkpoint(path: Path) -> dict[str, Any]:
    """The full payload of a checkpoint written by :func:`write_training_checkpoint`."""
    if not path.is_file():
        raise InputError(path, "no checkpoint to resume from (train without --resume first)")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many types for corrupt files
        raise InputError(path, f"cannot load checkpoint ({str(exc).strip().splitlines()[0][:200] if str(exc).strip() else type(exc).__name__})") from None
    if not isinstance(payload, dict) or payload.get("format") != FORMAT_NAME or "optimizer" not in payload:
        raise InputError(path, "not a training checkpoint of sdgdepth train (no optimizer state)")
    return payload


def _check_resumable(payload: dict[str, Any], options: TrainOptions, path: Path) -> None:
    """:class:`InputError` when the run in ``payload`` was made with other settings than ``options``."""
    saved = recorded_config(payload, str(path))
    if saved is None:
        raise InputError(path, f"checkpoint was trained with preset {payload.get('preset')!r}, whose config "
                               "this version does not know")
    for label, before, wanted in (("preset", payload.get("preset"), options.preset),
                                  ("ablation switches off", list(saved.ablation.off), list(options.config.ablation.off)),
                                  ("network config", *_differing_fields(saved, options.config)),
                                  ("seed", payload.get("seed"), options.seed),
                                  ("sensor augmentation", payload.get("sensor_augmentation", False),
                                   options.sensor_augmentation),
                                  ("modules that learn", payload.get("train_only", []), list(options.train_only)),
                                  *((key.replace("_", " "), payload[key], value)
                                    for key, value in _recorded_settings(options).items() if key in payload)):
        if before != wanted:
            raise InputError(path, f"checkpoint was trained with {label} {before!r}, this run asks for {wanted!r}")


def _differing_fields(saved: ModelConfig, wanted: ModelConfig) -> tuple[dict[str, Any], dict[str, Any]]:
    """The fields (switches aside) whose values differ: ``saved``'s and ``wanted``'s."""
    before = config_to_dict(replace(saved, ablation=Ablation()))
    after = config_to_dict(replace(wanted, ablation=Ablation()))
    keys = [key for key in before if before[key] != after[key]]
    return {key: before[key] for key in keys}, {key: after[key] for key in keys}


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


def train(options: TrainOptions, observer: TrainingObserver | None = None) -> dict[str, Any]:
    """Run (or resume) training; returns a summary (epochs, steps, skipped, last validation).

    TF32 is allowed only for precision ``tf32``, in the forward and backward passes alike."""
    check_options(options)
    with fp32_arithmetic(options.precision):
        return _train(options, observer or SilentObserver())


def _train(options: TrainOptions, observer: TrainingObserver) -> dict[str, Any]:
    run = _build_run(options, observer)
    steps_per_epoch = len(epoch_batches(len(run.frames), options.batch_size, options.seed, 0, run.group))
    position = run.position
    observer.on_start(options.epochs * steps_per_epoch,
                      min(position.epoch, options.epochs) * steps_per_epoch + position.step_in_epoch)
    while position.epoch < options.epochs and not position.limit_reached(options):
        started = _run_epoch(run)
        if position.limit_reached(options) and position.step_in_epoch < steps_per_epoch:
            run.save(run.out / LAST_CHECKPOINT)  # stopped inside an epoch: a larger limit resumes from here
            break
        _end_epoch(run, started)
    if run.group.is_main:
        _check_finite(run.network)
        save_checkpoint(run.out / FINAL_WEIGHTS, run.network.state_dict(), options.config, options.preset)
    return {"out": str(run.out), "epochs": position.epoch, "steps": position.global_step, "skipped": position.skipped,
            "val": run.val_metrics, "processes": run.group.world_size, "device": str(run.device)}


@dataclass
class _Run:
    """What the steps of one training run share: its data, network, optimisation state and position."""

    options: TrainOptions
    observer: TrainingObserver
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


def _build_run(options: TrainOptions, observer: TrainingObserver) -> _Run:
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
                            hold_out=None if supervised else options.self_supervised.hold_out)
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
    _check_resumable(payload, options, last)
    load_state(network, payload["model"], str(last))
    optimizer.load_state_dict(payload["optimizer"])
    _restore_scheduler(scheduler, payload["scheduler"])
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
        run.observer.on_step(loss, run.optimizer.param_groups[0]["lr"])
        if options.save_every and position.global_step % options.save_every == 0:
            run.save(run.out / LAST_CHECKPOINT)
        if _all_true(position.limit_reached(options), run.device, run.group):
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
    ok = _all_true(bool(torch.isfinite(loss)), run.device, run.group)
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
        **{f"loss_{k}": sums[k] / finite_steps if finite_steps else None for k in _loss_terms(run.options)},
        "skipped": position.epoch_skipped, "seconds": round(time.monotonic() - started, 3),
    }
    with warnings.catch_warnings():
        # Resumed at the very end of an epoch, this process has made no optimizer step before
        # the scheduler's; the order across the run is still right.
        warnings.filterwarnings("ignore", message="Detected call of `lr_scheduler.step", category=UserWarning)
        run.scheduler.step()
    position.start_epoch()
    if run.val_frames is not None:  # on every process, each a share of the frames
        _share_buffers(run.network, group)
        run.val_metrics = validate(run.network, run.val_frames, run.device, group)
        training_mode(run.network, run.options.train_only, run.options.self_supervised is not None)
        record["val"] = run.val_metrics
    if group.is_main:
        run.save(run.out / f"epoch_{position.epoch:03d}.pt")
        run.save(run.out / LAST_CHECKPOINT)
        _append_history(run.out / HISTORY, record)
    run.observer.on_epoch(record)
    if group.world_size > 1:
        dist.barrier()


def _loss_terms(options: TrainOptions) -> tuple[str, ...]:
    """The terms besides ``total`` that :func:`compute_loss` returns for ``options``."""
    return ("hint", "photometric", "smoothness") if options.self_supervised is not None else ("stereo", "hint", "depth")


def compute_loss(outputs: NetworkOutput, batch: dict[str, torch.Tensor], options: TrainOptions) -> dict[str, torch.Tensor]:
    """The objective for one batch (the paper's, or adaptation's); a seam so tests can inject non-finite losses."""
    if options.self_supervised is not None:
        return self_supervised_loss(outputs, batch, options.self_supervised)
    config = options.config
    return sdg_depth_loss(outputs, batch["gt_disparity"], batch["focal_baseline"], config.max_disparity,
                          options.loss_weights, with_propagation=config.ablation.use_propagation)
