"""The per-epoch validation pass: ``sdgdepth score``'s KITTI depth metrics on whole frames.

Each frame is scored with :func:`sdgdepth_cli.evaluation.metrics.depth_metrics` (devkit protocol); the
figure of the set is the mean over frames. Units: MAE/RMSE mm, iMAE/iRMSE 1/km.
"""

from __future__ import annotations

import torch
import torch.distributed as dist
from torch.utils.data import DataLoader, Subset

from sdgdepth_cli.evaluation.metrics import depth_metrics, mean_over_frames
from sdgdepth_cli.model.network import SDGDepthNet
from sdgdepth_cli.model.predictor import DepthModel
from sdgdepth_cli.runtime.launch import LaunchContext
from sdgdepth_cli.training.data import ValidationFrames

VALIDATION_KEYS = ("mae", "rmse", "imae", "irmse", "abs_rel", "delta1")
"""The metrics recorded in ``history.jsonl`` (a subset of ``score``'s)."""


def validate(network: SDGDepthNet, frames: ValidationFrames, device: torch.device,
             group: LaunchContext = LaunchContext()) -> dict[str, float]:
    """Mean metrics of ``network`` over ``frames`` plus the number of frames scored (eval mode afterwards).

    Under torchrun every process calls it and scores frames ``rank, rank + world_size, ...``; the
    per-frame scores are gathered, in frame order, so every process returns the figures of the
    whole set, and none waits in a collective while another validates (NCCL gives up after 10 minutes).
    """
    model = DepthModel(network, "validation", device)
    mine = range(group.rank, len(frames), group.world_size)
    rows = []
    for index, sample in zip(mine, DataLoader(Subset(frames, mine), batch_size=1)):
        depth = model.predict(sample["left"], sample["right"], sample["hint"], sample["focal_baseline"])["depth"]
        gt = sample["gt_depth"][0, 0].numpy()
        if (gt > 0).any():
            rows.append((index, depth_metrics(depth[0].cpu().numpy(), gt)))
    if group.world_size > 1:
        shares: list[list[tuple[int, dict[str, float]]]] = [[] for _ in range(group.world_size)]
        dist.all_gather_object(shares, rows)
        rows = sorted((row for share in shares for row in share), key=lambda row: row[0])
    mean = mean_over_frames(row for _, row in rows)
    return {key: mean[key] for key in VALIDATION_KEYS} | {"frames": len(rows)}
