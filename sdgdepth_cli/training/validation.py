"""The per-epoch validation pass: ``sdgdepth score``'s KITTI depth metrics on whole frames.

Each frame is scored with :func:`sdgdepth_cli.metrics.depth_metrics` (devkit protocol); the
figure of the set is the mean over frames. Units: MAE/RMSE mm, iMAE/iRMSE 1/km.
"""

from __future__ import annotations

import torch
from torch.utils.data import DataLoader

from sdgdepth_cli.metrics import depth_metrics, mean_over_frames
from sdgdepth_cli.model.network import SDGDepthNet
from sdgdepth_cli.model.predictor import DepthModel
from sdgdepth_cli.training.data import ValidationFrames

VALIDATION_KEYS = ("mae", "rmse", "imae", "irmse", "abs_rel", "delta1")
"""The metrics recorded in ``history.jsonl`` (a subset of ``score``'s)."""


def validate(network: SDGDepthNet, frames: ValidationFrames, device: torch.device) -> dict[str, float]:
    """Mean metrics of ``network`` over ``frames`` plus the number of frames scored (eval mode afterwards)."""
    model = DepthModel(network, "validation", device)
    rows = []
    for sample in DataLoader(frames, batch_size=1):
        depth = model.predict(sample["left"], sample["right"], sample["hint"], sample["focal_baseline"])["depth"]
        gt = sample["gt_depth"][0, 0].numpy()
        if (gt > 0).any():
            rows.append(depth_metrics(depth[0].cpu().numpy(), gt))
    mean = mean_over_frames(rows)
    return {key: mean[key] for key in VALIDATION_KEYS} | {"frames": len(rows)}
