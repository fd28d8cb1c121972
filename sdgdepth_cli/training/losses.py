"""The training objective of SDG-Depth, as the authors' training script computes it.

All terms are means over the pixels whose ground-truth disparity is valid and inside the cost
volumes, ``0 < d_gt < max_disparity``; the reference uses smooth-L1 (Huber, beta 1) where the
paper writes L1:

- stereo: sum over every supervised disparity head ``i`` of ``w_i * smoothL1(d_i, d_gt)`` [px];
  ``w_i`` = scale weight (0.5 at 1/8, 1.0 at 1/4, 2.0 at 1/2) x per-head weight (0.5, 0.7, 1.0
  for the two auxiliary heads and the final head of a scale); the DDC-refined disparity has 2.0;
- hint: ``a * smoothL1(propagated hint, d_gt)`` [px], a = 0.5;
- depth: ``lambda1 * smoothL1(depth, z_gt) + lambda2 * MSE(depth, z_gt)`` [m], lambdas 0.7,
  with ``z_gt = focal_baseline / d_gt``.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F

SCALE_WEIGHTS = (0.5, 1.0, 2.0)
"""Stereo heads at 1/8, 1/4 and 1/2 resolution."""
HEAD_WEIGHTS = (0.5, 0.7, 1.0)
"""Within one scale: first auxiliary head, second auxiliary head, the scale's output."""
REFINED_WEIGHT = 2.0
"""The disparity after disparity-depth conversion (DDC)."""


@dataclass(frozen=True)
class LossWeights:
    """Weights of the three terms (the authors' training script: 0.5, 0.7, 0.7)."""

    hint: float = 0.5
    depth_l1: float = 0.7
    depth_l2: float = 0.7


def stereo_head_weights(with_refined: bool) -> tuple[float, ...]:
    """Weights of the 9 stereo heads (coarse to fine), plus the DDC head when ``with_refined``."""
    weights = tuple(s * h for s in SCALE_WEIGHTS for h in HEAD_WEIGHTS)
    return weights + (REFINED_WEIGHT,) if with_refined else weights


def supervision_mask(gt_disparity: torch.Tensor, max_disparity: float) -> torch.Tensor:
    """``(B, 1, H, W)`` bool: pixels with ground truth inside the cost volumes' range."""
    return (gt_disparity > 0) & (gt_disparity < max_disparity)


def masked_smooth_l1(prediction: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Mean smooth-L1 (beta 1) over ``mask``; 0 (still attached to the graph) when it is empty."""
    if not bool(mask.any()):
        return prediction.sum() * 0.0
    return F.smooth_l1_loss(prediction[mask], target[mask], beta=1.0)


def masked_mse(prediction: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Mean squared error over ``mask``; 0 (attached to the graph) when it is empty."""
    if not bool(mask.any()):
        return prediction.sum() * 0.0
    return F.mse_loss(prediction[mask], target[mask])


def stereo_loss(heads: list[torch.Tensor], gt_disparity: torch.Tensor, mask: torch.Tensor,
                weights: tuple[float, ...]) -> torch.Tensor:
    """Weighted sum of the heads' smooth-L1 losses; heads and target ``(B, 1, H, W)`` [px]."""
    if len(heads) != len(weights):
        raise ValueError(f"{len(heads)} disparity heads but {len(weights)} weights")
    return sum(w * masked_smooth_l1(head.view_as(gt_disparity), gt_disparity, mask) for head, w in zip(heads, weights))


def depth_loss(depth: torch.Tensor, gt_depth: torch.Tensor, mask: torch.Tensor, weights: LossWeights) -> torch.Tensor:
    """``l1 * smoothL1 + l2 * MSE`` of the final depth ``(B, 1, H, W)`` [m] over ``mask``."""
    return weights.depth_l1 * masked_smooth_l1(depth, gt_depth, mask) + weights.depth_l2 * masked_mse(depth, gt_depth, mask)


def sdg_depth_loss(outputs: dict, gt_disparity: torch.Tensor, focal_baseline: torch.Tensor, max_disparity: float,
                   weights: LossWeights = LossWeights(), with_propagation: bool = True,
                   with_conversion: bool = True) -> dict[str, torch.Tensor]:
    """The full objective from the network's training-mode ``outputs``.

    ``gt_disparity``: ``(B, 1, H, W)`` [px], 0 = none; ``focal_baseline``: ``(B,)`` [px m].
    Without propagation the "propagated" hint is the raw input, which has no parameters, so its
    term is left out; without DDC the network repeats its finest disparity as the last head, which
    is left out too (the reference's 9-head weights). Returns ``total`` and each term (scalars).
    """
    mask = supervision_mask(gt_disparity, max_disparity)
    heads = list(outputs["stereo_heads"])
    if not with_conversion:
        heads = heads[:-1]
    stereo = stereo_loss(heads, gt_disparity, mask, stereo_head_weights(with_conversion))
    hint = (weights.hint * masked_smooth_l1(outputs["hint"], gt_disparity, mask) if with_propagation
            else torch.zeros((), device=gt_disparity.device))
    fb = focal_baseline.view(-1, 1, 1, 1).to(gt_disparity.dtype)
    gt_depth = torch.where(mask, fb / gt_disparity.clamp(min=1e-6), torch.zeros_like(gt_disparity))
    depth = depth_loss(outputs["depth"], gt_depth, mask, weights)
    return {"total": stereo + hint + depth, "stereo": stereo, "hint": hint, "depth": depth}
