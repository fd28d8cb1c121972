"""The per-epoch validation pass: the KITTI depth metrics of ``sdgdepth score`` on whole frames.

Per frame, over pixels with ground truth: MAE and RMSE [mm], iMAE and iRMSE [1/km]; the figure of
a set is the mean over its frames (the devkit's convention). Predictions of this network are
dense, so no hole filling is needed.
"""

from __future__ import annotations

import math

import torch
from torch.utils.data import DataLoader

from sdgdepth_cli.model.network import SDGDepthNet
from sdgdepth_cli.model.predictor import DepthModel
from sdgdepth_cli.training.data import ValidationFrames

MM_PER_M = 1000.0
VALIDATION_KEYS = ("mae", "rmse", "imae", "irmse")


def frame_metrics(prediction: torch.Tensor, gt_depth: torch.Tensor) -> dict[str, float] | None:
    """MAE/RMSE [mm] and iMAE/iRMSE [1/km] of one ``(H, W)`` depth map [m]; None without ground truth."""
    valid = gt_depth > 0
    if not bool(valid.any()):
        return None
    p, g = prediction[valid].double(), gt_depth[valid].double()
    error = g - p
    inverse_error = 1.0 / g - 1.0 / p.clamp(min=1e-3)
    return {
        "mae": float(error.abs().mean()) * MM_PER_M,
        "rmse": math.sqrt(float((error ** 2).mean())) * MM_PER_M,
        "imae": float(inverse_error.abs().mean()) * MM_PER_M,
        "irmse": math.sqrt(float((inverse_error ** 2).mean())) * MM_PER_M,
    }


def validate(network: SDGDepthNet, frames: ValidationFrames, device: torch.device) -> dict[str, float]:
    """Mean metrics of ``network`` over ``frames`` (the network is left in eval mode)."""
    model = DepthModel(network, "validation", device)
    totals = dict.fromkeys(VALIDATION_KEYS, 0.0)
    count = 0
    for sample in DataLoader(frames, batch_size=1):
        depth = model.predict(sample["left"], sample["right"], sample["hint"], sample["focal_baseline"])["depth"]
        metrics = frame_metrics(depth[0].cpu(), sample["gt_depth"][0, 0])
        if metrics is not None:
            count += 1
            for key in VALIDATION_KEYS:
                totals[key] += metrics[key]
    return {key: totals[key] / count if count else float("nan") for key in VALIDATION_KEYS} | {"frames": count}
