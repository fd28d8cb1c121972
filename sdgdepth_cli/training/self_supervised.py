"""The objective of ``sdgdepth adapt``: the stereo pair and the LiDAR supervise the network, no ground truth.

- **Hold-out hints** (Ma, Cavalheiro and Karaman, "Self-supervised Sparse-to-Dense", ICRA 2019):
  each sample hides a random share of its hints from the network's input (``hidden_hint``); the
  prediction is penalised there by a robust (Huber) error of the log disparity, i.e. the relative
  depth error, so near and far points count alike.
- **Photometric reconstruction** (Godard et al., "Digging Into Self-Supervised Monocular Depth
  Estimation", ICCV 2019): the right image warped into the left view by the predicted disparity,
  compared with ``0.85 (1 - SSIM) / 2 + 0.15 L1`` over 3x3 windows. Pixels whose warp leaves the
  right image, and pixels another one occludes (a pixel to their right lands at or before them in
  the right image with a larger disparity), are masked.
- **Edge-aware smoothness** of the mean-normalised disparity (Godard et al., CVPR 2017), weak.

Each term is applied to the final disparity and, weighted by ``stereo_share``, to the finest
stereo stage, so that adaptation can improve what stereo contributes and not only the fusion.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

from sdgdepth_cli.model.fusion import warp_to_left
from sdgdepth_cli.model.outputs import NetworkOutput
from sdgdepth_cli.training.options import SelfSupervisedWeights


def hide_hints(hint: np.ndarray, share: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Split sparse hints ``(H, W)`` [px, 0 = none] into the ones the network sees and the ``share``
    it does not, drawn from ``rng``; both ``(H, W)`` float32, each hint in exactly one of them."""
    hidden = (hint > 0) & (rng.random(hint.shape) < share)
    return np.where(hidden, 0, hint).astype(np.float32), np.where(hidden, hint, 0).astype(np.float32)


def hint_error(disparity: torch.Tensor, hidden: torch.Tensor, huber: float) -> torch.Tensor:
    """Mean Huber error of ``log(disparity) - log(hidden)`` over the hidden hints ``(B, 1, H, W)``;
    0 (attached to the graph) when there are none."""
    mask = hidden > 0
    if not bool(mask.any()):
        return disparity.sum() * 0
    error = torch.log(disparity[mask].clamp(min=1e-3)) - torch.log(hidden[mask])
    return F.smooth_l1_loss(error, torch.zeros_like(error), beta=huber) / huber


def ssim_distance(x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """``(1 - SSIM) / 2`` over 3x3 windows (edge-padded), per channel; images in 0..1."""
    pad = lambda t: F.pad(t, (1, 1, 1, 1), mode="replicate")  # noqa: E731
    mean = lambda t: F.avg_pool2d(pad(t), 3, 1)  # noqa: E731
    mx, my = mean(x), mean(y)
    vx, vy, cxy = mean(x * x) - mx**2, mean(y * y) - my**2, mean(x * y) - mx * my
    c1, c2 = 0.01**2, 0.03**2
    ssim = ((2 * mx * my + c1) * (2 * cxy + c2)) / ((mx**2 + my**2 + c1) * (vx + vy + c2))
    return ((1 - ssim) / 2).clamp(0, 1)


def visible_in_right(disparity: torch.Tensor) -> torch.Tensor:
    """``(B, 1, H, W)`` bool: the pixel's point lands inside the right image and no pixel to its
    right lands at or left of it there with a larger disparity (that one would hide it).

    >>> visible_in_right(torch.tensor([[[[0.0, 3.0, 1.0, 1.0]]]])).flatten().tolist()
    [False, False, True, True]
    """
    width = disparity.shape[-1]
    x = torch.arange(width, device=disparity.device, dtype=disparity.dtype)
    target = x - disparity  # where each pixel lands in the right image
    # The smallest target of the pixels to the right of each one (a reversed running minimum).
    later = torch.flip(torch.cummin(torch.flip(target, [-1]), dim=-1).values, [-1])
    later = torch.cat((later[..., 1:], torch.full_like(later[..., :1], float("inf"))), dim=-1)
    return (target >= 0) & (later > target + 0.5)


def photometric_error(left: torch.Tensor, right: torch.Tensor, disparity: torch.Tensor) -> torch.Tensor:
    """Mean reconstruction error of ``left`` from ``right`` (``(B, 3, H, W)`` 0..255) warped by
    ``disparity`` ``(B, 1, H, W)`` over the pixels :func:`visible_in_right`."""
    mask = visible_in_right(disparity.detach())
    if not bool(mask.any()):
        return disparity.sum() * 0
    target, warped = left / 255.0, warp_to_left(right, disparity) / 255.0
    error = 0.85 * ssim_distance(warped, target).mean(1, keepdim=True) + 0.15 * (warped - target).abs().mean(1, keepdim=True)
    return error[mask].mean()


def edge_aware_smoothness(disparity: torch.Tensor, image: torch.Tensor) -> torch.Tensor:
    """Mean ``|d/dx d*| exp(-|d/dx I|) + |d/dy d*| exp(-|d/dy I|)``, ``d*`` the disparity over its mean."""
    d = disparity / disparity.mean(dim=(2, 3), keepdim=True).clamp(min=1e-3)
    grey = image.mean(1, keepdim=True) / 255.0
    dx = (d[..., :, 1:] - d[..., :, :-1]).abs() * torch.exp(-(grey[..., :, 1:] - grey[..., :, :-1]).abs())
    dy = (d[..., 1:, :] - d[..., :-1, :]).abs() * torch.exp(-(grey[..., 1:, :] - grey[..., :-1, :]).abs())
    return dx.mean() + dy.mean()


def self_supervised_loss(outputs: NetworkOutput, batch: dict[str, torch.Tensor],
                         weights: SelfSupervisedWeights = SelfSupervisedWeights()) -> dict[str, torch.Tensor]:
    """``total`` and its terms (``hint``, ``photometric``, ``smoothness``) for one batch with
    ``left``, ``right`` and ``hidden_hint``; reads no ground truth."""
    left, right, hidden = batch["left"], batch["right"], batch["hidden_hint"]
    terms = {"hint": 0.0, "photometric": 0.0, "smoothness": 0.0}
    for disparity, share in ((outputs.disparity_full, 1.0), (outputs.disparity_half, weights.stereo_share)):
        if share == 0:
            continue
        terms["hint"] = terms["hint"] + share * hint_error(disparity, hidden, weights.hint_huber)
        terms["photometric"] = terms["photometric"] + share * photometric_error(left, right, disparity)
        terms["smoothness"] = terms["smoothness"] + share * edge_aware_smoothness(disparity, left)
    total = (weights.hint * terms["hint"] + weights.photometric * terms["photometric"]
             + weights.smoothness * terms["smoothness"])
    return {"total": total, **terms}
