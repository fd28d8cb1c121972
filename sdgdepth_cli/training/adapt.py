"""``sdgdepth adapt``: fit the network to a user's rig from its own recordings, without ground truth.

The run is :func:`~sdgdepth_cli.training.loop.train` with the self-supervised objective of
:mod:`~sdgdepth_cli.training.self_supervised` (hold-out hints, photometric reconstruction,
edge-aware smoothness), started from the given (default: the bundled) weights, for a number of
steps or minutes. It resumes like ``train`` (same steps, same result) when rerun into the same
folder. Before and after, it measures the **hold-out hint error**: on up to ``check_frames``
whole frames a fixed share of the hints is hidden from the network and the prediction is
compared with them there: the only ground-truth-free measure of depth a recording offers.

Output folder ``out``: ``model.pt`` (weights and config, what ``infer --weights`` reads), the
training checkpoints and ``history.jsonl`` of ``train``, ``before.json`` (the starting weights'
hold-out error, kept across resumes), ``report.json`` and ``report.md``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.core.observer import SILENT, Observer
from sdgdepth_cli.io.atomic import write_text_atomic
from sdgdepth_cli.io.images import read_rgb
from sdgdepth_cli.io.manifest import ManifestEntry
from sdgdepth_cli.io.maps import read_map
from sdgdepth_cli.model import DEFAULT_PRESET, bundled_weights, load_model
from sdgdepth_cli.model.checkpoints import network_config, read_checkpoint
from sdgdepth_cli.model.predictor import DepthModel
from sdgdepth_cli.runtime.launch import LaunchContext
from sdgdepth_cli.training.data import read_training_manifest
from sdgdepth_cli.training.loop import FINAL_WEIGHTS, HISTORY, LAST_CHECKPOINT, train
from sdgdepth_cli.training.options import SelfSupervisedWeights, TrainOptions
from sdgdepth_cli.training.self_supervised import hide_hints

MIN_HINTS = 50
"""A frame with fewer hints than this gives the hold-out term nothing to learn from: refused."""
CHECK_SHARE = 0.1
"""The share of each frame's hints the hold-out check hides."""
BEFORE = "before.json"
REPORT = "report.json"
REPORT_TEXT = "report.md"
_NO_MILESTONE = 10**9  # adaptation keeps one learning rate


@dataclass(frozen=True)
class AdaptOptions:
    """One adaptation run. ``steps`` or ``minutes`` (or both: whichever comes first) ends it."""

    manifest: Path
    out: Path
    weights: Path | None = None
    """The starting weights; None: the bundled ones of ``preset`` (default ``guided``)."""
    preset: str | None = None
    steps: int | None = 200
    minutes: float | None = None
    batch_size: int = 1
    crop: tuple[int, int] | None = None
    """Training crop; None: the largest multiple of the network's size multiple inside every frame,
    at most 256x512."""
    lr: float = 1e-4
    seed: int = 0
    device: str = "auto"
    workers: int = 0
    losses: SelfSupervisedWeights = SelfSupervisedWeights()
    check_frames: int = 8

    def __post_init__(self) -> None:
        if self.steps is None and self.minutes is None:
            raise ValueError("give a number of steps or of minutes")
        if self.steps is not None and self.steps < 1:
            raise ValueError(f"steps must be at least 1, got {self.steps}")
        if self.minutes is not None and not (math.isfinite(self.minutes) and self.minutes > 0):
            raise ValueError(f"minutes must be a positive number, got {self.minutes}")
        if not (math.isfinite(self.lr) and self.lr > 0):
            raise ValueError(f"the learning rate must be a positive number, got {self.lr}")
        if self.batch_size < 1 or self.check_frames < 1:
            raise ValueError("batch size and check frames must be at least 1")


def usable_frames(manifest: Path) -> list[ManifestEntry]:
    """The manifest's frames, each with at least :data:`MIN_HINTS` hints; :class:`InputError`
    naming the first frame without them. Ground-truth files are not opened."""
    entries = read_training_manifest(manifest, with_gt=False)
    for entry in entries:
        count = int((read_map(entry.hint_disparity, "disparity") > 0).sum())
        if count < MIN_HINTS:
            raise InputError(entry.hint_disparity, f"frame {entry.id} has {count} LiDAR hints; adaptation needs at "
                                                   f"least {MIN_HINTS} per frame (remove the frame or fix its LiDAR)")
    return entries


def default_crop(entries: list[ManifestEntry], multiple: int) -> tuple[int, int]:
    """The largest crop of multiples of ``multiple`` inside every frame, at most 256x512."""
    height = min(256, min(e.height for e in entries) // multiple * multiple)
    width = min(512, min(e.width for e in entries) // multiple * multiple)
    if height == 0 or width == 0:
        small = min(entries, key=lambda e: min(e.height, e.width))
        raise InputError(small.left, f"frame {small.id} is {small.height}x{small.width} (height x width), smaller "
                                     f"than the network's smallest training crop {multiple}x{multiple}")
    return height, width


def hold_out_error(model: DepthModel, entries: list[ManifestEntry], seed: int = 0) -> dict[str, float]:
    """The hold-out hint error of ``model`` over ``entries``: MAE and RMSE [mm] and the mean
    relative error of the depth at the :data:`CHECK_SHARE` of each frame's hints hidden from it
    (the same hints for every model: seeded by ``seed`` and the frame's position)."""
    errors = []
    for index, entry in enumerate(entries):
        hint = read_map(entry.hint_disparity, "disparity")
        visible, hidden = hide_hints(hint, CHECK_SHARE, np.random.default_rng([seed, 3000, index]))
        image = lambda path: torch.from_numpy(read_rgb(path)).permute(2, 0, 1)[None].float()  # noqa: E731
        depth = model.predict(image(entry.left), image(entry.right), torch.from_numpy(visible)[None, None],
                              entry.focal_baseline)["depth"][0].cpu().numpy()
        mask = hidden > 0
        truth = entry.focal_baseline / hidden[mask]
        errors.append((depth[mask] - truth, truth))
    difference = np.concatenate([d for d, _ in errors])
    truth = np.concatenate([t for _, t in errors])
    return {"mae_mm": float(np.abs(difference).mean() * 1000), "rmse_mm": float(np.sqrt((difference**2).mean()) * 1000),
            "relative": float((np.abs(difference) / truth).mean()), "hints": int(difference.size),
            "frames": len(entries)}


def _check_subset(entries: list[ManifestEntry], count: int) -> list[ManifestEntry]:
    """``count`` frames spread evenly over ``entries`` (all of them when there are fewer)."""
    if len(entries) <= count:
        return entries
    return [entries[int(i)] for i in np.linspace(0, len(entries) - 1, count).round()]


def adapt(options: AdaptOptions, observer: Observer = SILENT) -> dict[str, Any]:
    """Adapt (or resume adapting) and report; returns the summary ``report.json`` holds."""
    entries = usable_frames(options.manifest)
    source = options.weights or bundled_weights(options.preset or DEFAULT_PRESET)
    label, config = network_config(read_checkpoint(source), options.preset, str(source))
    crop = options.crop or default_crop(entries, config.size_multiple)
    steps_per_epoch = max(1, len(entries) // options.batch_size)
    epochs = math.ceil(options.steps / steps_per_epoch) if options.steps is not None and options.minutes is None else _NO_MILESTONE
    train_options = TrainOptions(
        data=(options.manifest,), out=options.out, config=config, preset=label, init=source, epochs=epochs,
        batch_size=options.batch_size, lr=options.lr, milestones=(_NO_MILESTONE,), crop=crop,
        resume=(options.out / LAST_CHECKPOINT).is_file(), device=options.device, seed=options.seed,
        workers=options.workers, save_every=10, self_supervised=options.losses, max_steps=options.steps,
        max_seconds=options.minutes * 60 if options.minutes is not None else None)
    main = LaunchContext.from_env().is_main
    checked = _check_subset(entries, options.check_frames)
    before_path = options.out / BEFORE
    if main and not before_path.is_file():
        options.out.mkdir(parents=True, exist_ok=True)
        before = hold_out_error(load_model(source, options.preset, options.device, inference_only=True), checked, options.seed)
        write_text_atomic(before_path, json.dumps(before) + "\n")
    summary = train(train_options, observer)
    if not main:
        return summary
    before = json.loads(before_path.read_text(encoding="utf-8"))
    after = hold_out_error(load_model(options.out / FINAL_WEIGHTS, device=options.device, inference_only=True),
                           checked, options.seed)
    report = {"weights": str(options.out / FINAL_WEIGHTS), "started_from": str(source), "preset": label,
              "frames": len(entries), "steps": summary["steps"], "skipped": summary["skipped"], "crop": list(crop),
              "hold_out_before": before, "hold_out_after": after, "device": summary["device"],
              "loss_curve": _loss_curve(options.out / HISTORY)}
    write_text_atomic(options.out / REPORT, json.dumps(report, indent=2) + "\n")
    write_text_atomic(options.out / REPORT_TEXT, report_text(report))
    return report


def _loss_curve(history: Path) -> list[dict[str, Any]]:
    """Steps and mean losses of each finished epoch of the run (``history.jsonl``)."""
    if not history.is_file():
        return []
    records = [json.loads(line) for line in history.read_text(encoding="utf-8").splitlines() if line.strip()]
    return [{key: record.get(key) for key in ("steps", "loss", "loss_hint", "loss_photometric", "loss_smoothness")}
            for record in records]


def report_text(report: dict[str, Any]) -> str:
    """``report.md``: what changed, in a few lines a person reads."""
    before, after = report["hold_out_before"], report["hold_out_after"]
    change = lambda key: 100 * (after[key] / before[key] - 1) if before[key] else 0.0  # noqa: E731
    losses = [f"- {row['steps']}: {row['loss']:.4f}" for row in report["loss_curve"] if row["loss"] is not None]
    lines = [
        "# sdgdepth adapt", "",
        f"Weights: `{Path(report['weights']).name}` beside this report (from `{report['started_from']}`, preset "
        f"{report['preset']}), "
        f"{report['steps']} steps on {report['frames']} frame(s), crop {report['crop'][0]}x{report['crop'][1]}, "
        f"{report['skipped']} skipped.", "",
        f"Hold-out hint error ({after['hints']} hidden hints on {after['frames']} frame(s); no ground truth read):", "",
        "| | MAE mm | RMSE mm | relative |", "|---|---|---|---|",
        f"| before | {before['mae_mm']:.0f} | {before['rmse_mm']:.0f} | {before['relative']:.4f} |",
        f"| after | {after['mae_mm']:.0f} | {after['rmse_mm']:.0f} | {after['relative']:.4f} |",
        f"| change | {change('mae_mm'):+.1f} % | {change('rmse_mm'):+.1f} % | {change('relative'):+.1f} % |", "",
        *(["Loss by epoch (steps: total loss):", "", *losses] if losses else
          [f"Loss by epoch: no epoch finished (the run stopped after {report['steps']} steps, inside its first)."]),
        "",
    ]
    return "\n".join(lines)
