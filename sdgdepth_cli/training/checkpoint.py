"""Training checkpoints: everything a run needs to resume exactly, and the check that a resumed run
asks for what the checkpoint was trained with."""

from __future__ import annotations

from collections import Counter
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import torch
from torch import nn

from sdgdepth_cli.core.errors import InputError, library_reason
from sdgdepth_cli.model.ablation import Ablation
from sdgdepth_cli.model.checkpoints import FORMAT_NAME, recorded_config, save_checkpoint
from sdgdepth_cli.model.config import ModelConfig, config_to_dict
from sdgdepth_cli.training.options import Position, TrainOptions


def _scheduler_state(scheduler: torch.optim.lr_scheduler.MultiStepLR) -> dict[str, Any]:
    """The scheduler's state with its ``Counter`` as a plain dict, loadable with ``weights_only``."""
    state = scheduler.state_dict()
    state["milestones"] = dict(state["milestones"])
    return state


def restore_scheduler(scheduler: torch.optim.lr_scheduler.MultiStepLR, state: dict[str, Any]) -> None:
    state = dict(state)
    state["milestones"] = Counter(state["milestones"])
    scheduler.load_state_dict(state)


def check_finite(network: nn.Module) -> None:
    bad = [name for name, p in network.state_dict().items() if p.is_floating_point() and not bool(torch.isfinite(p).all())]
    if bad:
        raise RuntimeError(f"non-finite values in {bad[0]} (+{len(bad) - 1} more); refusing to write a checkpoint")


def write_training_checkpoint(path: Path, network: nn.Module, optimizer: torch.optim.Optimizer,
                              scheduler: torch.optim.lr_scheduler.MultiStepLR, position: Position,
                              options: TrainOptions) -> None:
    """Our checkpoint format with everything needed to resume exactly."""
    check_finite(network)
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
    """What else a resumed run must share with the run it continues (checked by :func:`check_resumable`;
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
        raise InputError(path, f"cannot load checkpoint ({library_reason(exc)})") from None
    if not isinstance(payload, dict) or payload.get("format") != FORMAT_NAME or "optimizer" not in payload:
        raise InputError(path, "not a training checkpoint of sdgdepth train (no optimizer state)")
    return payload


def check_resumable(payload: dict[str, Any], options: TrainOptions, path: Path) -> None:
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
