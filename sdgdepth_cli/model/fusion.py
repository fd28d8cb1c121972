"""Prior fusion: where to trust the stereo disparity over the dense prior from the hints.

The dense prior ``P`` (:mod:`sdgdepth_cli.model.prior`) is already a good depth map wherever
LiDAR is dense and the scene smooth; stereo ``D`` is better at depth edges, in gaps between scan
lines and where the hints are wrong (points the LiDAR saw behind a foreground edge). A guided
encoder-decoder looks at both, at how well each explains the right image (photometric warp
error), at the prior's support and at the left image, and outputs a per-pixel weight ``g``::

    fused = P + g * (D - P)

The last layer starts at zero weights with a strongly negative bias, so an untrained network
returns the prior (g ~ 0.02) and training only has to learn where stereo does better: the
hints are the easy path, the correction bounded by the two estimates.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from sdgdepth_cli.model.context import GuidedContextNet

GUIDE_CHANNELS = 7
"""Warp error of the prior and of stereo (3 each), their disparity difference."""
EXTRA_CHANNELS = 3
"""Prior, stereo disparity (both / max disparity) and the prior's support, at working resolution."""


def warp_to_left(right: torch.Tensor, disparity: torch.Tensor) -> torch.Tensor:
    """The right image ``(B, 3, H, W)`` resampled at ``x - disparity`` (the left view's pixel
    that sees the same point); zeros outside the image."""
    b, _, h, w = right.shape
    ys, xs = torch.meshgrid(torch.arange(h, device=right.device), torch.arange(w, device=right.device), indexing="ij")
    x = xs.to(right.dtype) - disparity[:, 0]
    y = ys.to(right.dtype).expand(b, h, w)
    grid = torch.stack((2 * x / (w - 1) - 1, 2 * y / (h - 1) - 1), dim=-1)
    return F.grid_sample(right, grid, mode="bilinear", padding_mode="zeros", align_corners=True)


class PriorFusion(nn.Module):
    """``(left, right (B, 3, H, W) 0..255, prior, stereo, support (B, 1, H, W))`` -> the fused
    disparity and the stereo weight ``g``, both ``(B, 1, H, W)``; disparities in px."""

    def __init__(self, max_disparity: int, scale: int, width: int, bottleneck: int, initial_logit: float) -> None:
        super().__init__()
        self.max_disparity = float(max_disparity)
        self.scale = scale
        self.context = GuidedContextNet(GUIDE_CHANNELS, extra_channels=EXTRA_CHANNELS, width=width, bottleneck=bottleneck)
        self.weight_head = nn.Conv2d(width, 1, 3, 1, 1)
        nn.init.zeros_(self.weight_head.weight)
        nn.init.constant_(self.weight_head.bias, initial_logit)

    def forward(self, left: torch.Tensor, right: torch.Tensor, prior: torch.Tensor, stereo: torch.Tensor,
                support: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        error_of = lambda d: (left - warp_to_left(right, d)) / 255.0  # noqa: E731
        guide = torch.cat((error_of(prior), error_of(stereo), (stereo - prior) / 8.0), dim=1)
        image_code, guide_code = self.context.encode_inputs(guide, left / 255.0, self.scale)
        size = image_code.shape[-2:]
        extra = F.interpolate(torch.cat((prior / self.max_disparity, stereo / self.max_disparity, support), dim=1),
                              size, mode="bilinear", align_corners=False)
        logits = self.weight_head(self.context(image_code, guide_code, (extra,)))
        logits = F.interpolate(logits, prior.shape[-2:], mode="bilinear", align_corners=False)
        weight = torch.sigmoid(logits)
        return prior + weight * (stereo - prior), weight
