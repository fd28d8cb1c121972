"""Gaussian modulation of cost volumes by disparity hints.

Each cost-volume cell at candidate disparity ``d`` is scaled by ``1 - m + m * a * exp(-(h - d)^2 / (2 w^2))``,
where ``h`` is the hint disparity, ``m`` says where a hint is trusted, ``a`` is the gain:

- raw LiDAR hints (GSM style, Poggi et al.): ``m`` = hint present, ``a = k`` (k=10, w=1);
- propagated hints, confidence-based (CG): ``m`` = confidence > rho, ``a = confidence * k`` (k=2, w=8,
  rho=0.4), so uncertain propagated hints sharpen the volume less.

The arithmetic follows the published network's operation order, so results match it to the last bit
as far as the floating-point library allows.
"""

from __future__ import annotations

import torch

from sdgdepth_cli.model.numerics import flushed_exp


def subsample_hint(hint: torch.Tensor, factor: int, rescale: bool = True) -> torch.Tensor:
    """Every ``factor``-th pixel of a full-resolution map, divided by ``factor`` for disparities.

    Point sampling (not pooling) keeps hint values exact at the coarse grid: ``(B, 1, H, W)`` ->
    ``(B, 1, H/factor, W/factor)``.

    >>> subsample_hint(torch.arange(16.0).view(1, 1, 4, 4), 2).flatten().tolist()
    [0.0, 1.0, 4.0, 5.0]
    """
    sub = hint[:, :, ::factor, ::factor]
    return sub / factor if rescale else sub


def _gaussian(hint: torch.Tensor, disparities: torch.Tensor, width: float) -> torch.Tensor:
    return flushed_exp(-torch.square(hint - disparities) / (2 * width**2))


def raw_hint_weights(disparities: torch.Tensor, hint: torch.Tensor, gain: float, width: float) -> torch.Tensor:
    """GSM-style weights ``(B, D, h, w)`` around raw hints ``(B, 1, h, w)`` (0 = none).

    ``disparities``: the candidate disparity of every cell, ``(1 or B, D, 1 or h, 1 or w)``.

    >>> hint = torch.tensor([3.0, 0.0]).view(1, 1, 1, 2)  # a hint of 3 px, then none
    >>> raw_hint_weights(torch.tensor([3.0]).view(1, 1, 1, 1), hint, gain=10.0, width=1.0).flatten().tolist()
    [10.0, 1.0]
    """
    mask = (hint > 0).to(hint.dtype)
    return 1 - mask + mask * gain * _gaussian(hint, disparities, width)


def confidence_weights(disparities: torch.Tensor, hint: torch.Tensor, confidence: torch.Tensor,
                       gain: float, width: float, threshold: float) -> torch.Tensor:
    """CG weights ``(B, D, h, w)`` around propagated hints whose confidence exceeds ``threshold``."""
    mask = (confidence > threshold).to(hint.dtype)
    return 1 - mask + mask * (confidence * gain * _gaussian(hint, disparities, width))
