"""What a training run is asked to do (:class:`TrainOptions`, with the weights of its objective),
where it stands (:class:`Position`) and how an epoch is told (:func:`epoch_line`).

Imports no torch, so that the command line can read the options' types and defaults."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sdgdepth_cli.model.config import ModelConfig

DEFAULT_BATCH_SIZE = 4
"""The default frames per step and process; batches may repeat frames up to this size."""


@dataclass(frozen=True)
class LossWeights:
    """Weights of the three terms of the paper's objective (:mod:`~sdgdepth_cli.training.losses`;
    the authors' training script: 0.5, 0.7, 0.7)."""

    hint: float = 0.5
    depth_l1: float = 0.7
    depth_l2: float = 0.7
    selection: float = 0.0
    """The fusion's selection term (not the paper's; 0: off): stereo's weight against which of
    stereo and the prior is nearer the ground truth, for networks with a prior fusion."""

    def __post_init__(self) -> None:
        values = (self.hint, self.depth_l1, self.depth_l2, self.selection)
        if not all(math.isfinite(v) and v >= 0 for v in values):
            raise ValueError(f"loss weights must be finite and non-negative, got {self}")


@dataclass(frozen=True)
class SelfSupervisedWeights:
    """Weights of the terms of adaptation's objective (:mod:`~sdgdepth_cli.training.self_supervised`);
    ``hold_out`` is the share of hints each sample hides."""

    hint: float = 1.0
    photometric: float = 1.0
    smoothness: float = 1e-3
    stereo_share: float = 0.5
    hold_out: float = 0.2
    hint_huber: float = 0.05
    """Where the log-disparity error turns from quadratic to linear (about 5 % of the depth)."""

    def __post_init__(self) -> None:
        values = (self.hint, self.photometric, self.smoothness, self.stereo_share, self.hint_huber)
        if not all(math.isfinite(v) and v >= 0 for v in values) or self.hint_huber <= 0:
            raise ValueError(f"self-supervised weights must be finite and non-negative, got {self}")
        if not 0 < self.hold_out < 1:
            raise ValueError(f"the hidden share of hints must lie in (0, 1), got {self.hold_out}")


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
    repeat: int = 1
    """Each training frame gives this many samples an epoch, each with its own crop, jitter and
    hints: a few scenes with dense ground truth still fill an epoch."""
    hint_patterns: tuple[str, ...] = ()
    """Draw every sample's hints anew from its dense ground truth, in one of these patterns of
    :mod:`~sdgdepth_cli.datasets.simulated_lidar` (chosen at random), instead of the manifest's
    hints. Empty: the manifest's hints."""
    vertical_flip: bool = False
    """Turn half of the samples upside down (both views and every map: rows still correspond)."""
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


def epoch_line(record: dict[str, Any]) -> str:
    """The line an epoch's record is said as: its loss and skipped steps, and its validation scores."""
    val = record.get("val")
    text = f"epoch {record['epoch']}: loss {record['loss']}, skipped {record['skipped']}"
    if val:
        text += f", val RMSE {val['rmse']:.0f} mm, MAE {val['mae']:.0f} mm"
    return text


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
