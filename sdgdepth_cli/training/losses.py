"""The training objective of SDG-Depth, as the authors' training script computes it.

All terms are means over the pixels whose ground-truth disparity is valid and inside the cost
volumes, ``0 < d_gt < max_disparity``; the reference uses smooth-L1 (Huber, beta 1) where the
paper writes L1:

- stereo: sum over every supervised disparity head ``i`` of ``w_i * smoothL1(d_i, d_gt)`` [px];
  ``w_i`` = scale weight (0.5 at 1/8, 1.0 at 1/4, 2.0 at 1/2) x per-head weight (0.5, 0.7, 1.0
  for the two auxiliary heads and the final head of a scale); the DDC-refined disparity has 2.0.
  Each head is weighted by its name (:class:`~sdgdepth_cli.model.outputs.Head`), not its position;
- hint: ``a * smoothL1(propagated hint, d_gt)`` [px], a = 0.5;
- depth: ``lambda1 * smoothL1(depth, z_gt) + lambda2 * MSE(depth, z_gt)`` [m], lambdas 0.7,
  with ``z_gt = focal_baseline / d_gt``.

With a prior fusion a fourth term may be asked for (``LossWeights.selection``, ours): the
binary cross-entropy of stereo's weight against 1 where stereo is nearer the ground truth than
the prior, 0 where the prior is, each pixel weighted by how much the choice matters (the
difference of the two errors, at most :data:`SELECTION_MARGIN_CAP` px). The depth loss reaches
the weight only through the blend, where nearly equal candidates give it almost no gradient;
this term tells the fusion directly, on the pixels where one candidate is clearly the better.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.nn.functional as F

from sdgdepth_cli.model.outputs import STAGE_HEADS, Head, NetworkOutput, SupervisedHead
from sdgdepth_cli.training.options import LossWeights, TrainOptions
from sdgdepth_cli.training.self_supervised import self_supervised_loss

SCALE_WEIGHTS = {8: 0.5, 4: 1.0, 2: 2.0}
"""Stereo heads at 1/8, 1/4 and 1/2 resolution, by factor."""
HEAD_WEIGHTS = (0.5, 0.7, 1.0)
"""Within one scale: first auxiliary head, second auxiliary head, the scale's output."""
REFINED_WEIGHT = 2.0
"""The disparity after disparity-depth conversion (DDC)."""
SELECTION_MARGIN_CAP = 4.0
"""Largest per-pixel weight of the selection term [px of error difference]: a pixel where the
prior is 30 px off matters no more than one where it is 4 px off (both: take stereo)."""
STEREO_HEAD_WEIGHTS: dict[Head, float] = {
    head: scale * weight for factor, scale in SCALE_WEIGHTS.items()
    for head, weight in zip(STAGE_HEADS[factor], HEAD_WEIGHTS, strict=True)
} | {Head.REFINED: REFINED_WEIGHT}
"""The loss weight of every supervised head."""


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


def stereo_loss(heads: Sequence[SupervisedHead], gt_disparity: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Sum of the heads' smooth-L1 losses, each weighted by :data:`STEREO_HEAD_WEIGHTS` of its name;
    heads and target ``(B, 1, H, W)`` [px]."""
    if not heads:
        raise ValueError("no supervised disparity heads (the network returns them in training mode only)")
    return sum(STEREO_HEAD_WEIGHTS[h.head] * masked_smooth_l1(h.disparity.view_as(gt_disparity), gt_disparity, mask)
               for h in heads)


def depth_loss(depth: torch.Tensor, gt_depth: torch.Tensor, mask: torch.Tensor, weights: LossWeights) -> torch.Tensor:
    """``l1 * smoothL1 + l2 * MSE`` of the final depth ``(B, 1, H, W)`` [m] over ``mask``."""
    return weights.depth_l1 * masked_smooth_l1(depth, gt_depth, mask) + weights.depth_l2 * masked_mse(depth, gt_depth, mask)


def selection_loss(stereo_weight: torch.Tensor, stereo: torch.Tensor, prior: torch.Tensor,
                   gt_disparity: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Weighted binary cross-entropy of ``stereo_weight`` (0..1) against "stereo is nearer
    ``gt_disparity`` than ``prior``", over ``mask``; all ``(B, 1, H, W)``, disparities [px]. Each
    pixel counts by ``min(| |stereo - gt| - |prior - gt| |, SELECTION_MARGIN_CAP)``."""
    stereo_error = (stereo.detach() - gt_disparity).abs()
    prior_error = (prior.detach() - gt_disparity).abs()
    target = (stereo_error < prior_error).to(stereo_weight.dtype)
    importance = (stereo_error - prior_error).abs().clamp(max=SELECTION_MARGIN_CAP) * mask
    total = importance.sum()
    if not bool(total > 0):
        return stereo_weight.sum() * 0.0
    eps = 1e-6
    bce = F.binary_cross_entropy(stereo_weight.clamp(eps, 1 - eps), target, reduction="none")
    return (bce * importance).sum() / total


def sdg_depth_loss(outputs: NetworkOutput, gt_disparity: torch.Tensor, focal_baseline: torch.Tensor,
                   max_disparity: float, weights: LossWeights = LossWeights(),
                   with_propagation: bool = True) -> dict[str, torch.Tensor]:
    """The full objective from the network's training-mode ``outputs``.

    ``gt_disparity``: ``(B, 1, H, W)`` [px], 0 = none; ``focal_baseline``: ``(B,)`` [px m].
    Without propagation the "propagated" hint is the raw input, which has no parameters, so its
    term is left out (without DDC the network has no refined head, the reference's 9 heads).
    Returns ``total`` and each term (scalars).
    """
    mask = supervision_mask(gt_disparity, max_disparity)
    stereo = stereo_loss(outputs.heads, gt_disparity, mask)
    hint = (weights.hint * masked_smooth_l1(outputs.hint, gt_disparity, mask) if with_propagation
            else torch.zeros((), device=gt_disparity.device))
    fb = focal_baseline.view(-1, 1, 1, 1).to(gt_disparity.dtype)
    gt_depth = torch.where(mask, fb / gt_disparity.clamp(min=1e-6), torch.zeros_like(gt_disparity))
    depth = depth_loss(outputs.depth, gt_depth, mask, weights)
    terms = {"stereo": stereo, "hint": hint, "depth": depth}
    if weights.selection > 0:
        if outputs.stereo_weight is None or outputs.prior is None:
            raise ValueError("the selection loss needs a network with a prior fusion (the guided preset)")
        terms["selection"] = weights.selection * selection_loss(outputs.stereo_weight, outputs.disparity_half,
                                                                outputs.prior, gt_disparity, mask)
    return {"total": sum(terms.values()), **terms}


def loss_terms(options: TrainOptions) -> tuple[str, ...]:
    """The terms besides ``total`` that :func:`compute_loss` returns for ``options``."""
    if options.self_supervised is not None:
        return ("hint", "photometric", "smoothness")
    return ("stereo", "hint", "depth", "selection") if options.loss_weights.selection > 0 else ("stereo", "hint", "depth")


def compute_loss(outputs: NetworkOutput, batch: dict[str, torch.Tensor], options: TrainOptions) -> dict[str, torch.Tensor]:
    """The objective for one batch (the paper's, or adaptation's); a seam so tests can inject non-finite losses."""
    if options.self_supervised is not None:
        return self_supervised_loss(outputs, batch, options.self_supervised)
    config = options.config
    return sdg_depth_loss(outputs, batch["gt_disparity"], batch["focal_baseline"], config.max_disparity,
                          options.loss_weights, with_propagation=config.ablation.use_propagation)
