"""Prior fusion: per pixel, which of the dense priors or the stereo disparity to trust.

The dense priors (:func:`sdgdepth_cli.model.prior.dense_prior`: the hints' disparity average,
right on near objects, and their depth average, right on far ones) are already good depth maps
wherever LiDAR is dense and the scene smooth; stereo is better at depth edges, in gaps between
scan lines and where the hints are wrong (points the LiDAR saw behind a foreground edge). A
guided encoder-decoder looks at all three candidates, at how well each explains the right image
(photometric warp error), at the priors' support and at the left image, and outputs softmax
weights ``w`` over them::

    fused = w_near * P_near + w_far * P_far + w_stereo * D

Its last layer starts at zero weights, so an untrained network returns a fixed blend of the
priors (the depth average beyond ``switch_depth``, a logistic of width ``switch_width``) with a
small stereo weight (``initial_stereo_logit``): training only learns corrections to a classical
method, and the hints are the easy path. A frame without a single hint (a LiDAR drop-out) has no
prior at all: it gets stereo alone.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from sdgdepth_cli.model.context import GuidedContextNet
from sdgdepth_cli.model.conversion import warp_right_image

CANDIDATES = 3
"""The disparity-averaged prior, the depth-averaged prior, stereo."""
GUIDE_CHANNELS = 3 * CANDIDATES + 2
"""Warp error of each candidate (RGB), their disparity differences to the near prior."""
EXTRA_CHANNELS = CANDIDATES + 1
"""Each candidate / max disparity, and the priors' support, at working resolution."""


def warp_to_left(right: torch.Tensor, disparity: torch.Tensor) -> torch.Tensor:
    """The right image ``(B, 3, H, W)`` resampled at ``x - disparity`` (the left view's pixel
    that sees the same point); zeros outside the image."""
    return warp_right_image(right, -disparity)


class PriorFusion(nn.Module):
    """``(left, right (B, 3, H, W) 0..255, priors (B, 2, H, W), stereo, support (B, 1, H, W),
    focal_baseline (B,))`` -> the fused disparity, the fused prior (both px) and the stereo
    weight, each ``(B, 1, H, W)``."""

    def __init__(self, max_disparity: int, scale: int, width: int, bottleneck: int, initial_stereo_logit: float,
                 switch_depth: float, switch_width: float) -> None:
        super().__init__()
        self.max_disparity = float(max_disparity)
        self.scale = scale
        self.switch_depth = switch_depth
        self.switch_width = switch_width
        self.context = GuidedContextNet(GUIDE_CHANNELS, extra_channels=EXTRA_CHANNELS, width=width, bottleneck=bottleneck)
        self.weight_head = nn.Conv2d(width, CANDIDATES, 3, 1, 1)
        nn.init.zeros_(self.weight_head.weight)
        with torch.no_grad():
            self.weight_head.bias.copy_(torch.tensor([0.0, 0.0, initial_stereo_logit]))

    def initial_logits(self, near: torch.Tensor, focal_baseline: torch.Tensor) -> torch.Tensor:
        """The fixed part of the logits ``(B, 3, H, W)``: the far prior gains beyond ``switch_depth``."""
        depth = focal_baseline.view(-1, 1, 1, 1).to(near.dtype) / near.clamp(min=1e-3)
        zero = torch.zeros_like(near)
        return torch.cat((zero, (depth - self.switch_depth) / self.switch_width, zero), dim=1)

    def forward(self, left: torch.Tensor, right: torch.Tensor, priors: torch.Tensor, stereo: torch.Tensor,
                support: torch.Tensor, focal_baseline: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        candidates = torch.cat((priors, stereo), dim=1)  # (B, 3, H, W)
        near = priors[:, :1]
        errors = [(left - warp_to_left(right, candidates[:, i : i + 1])) / 255.0 for i in range(CANDIDATES)]
        guide = torch.cat((*errors, (candidates[:, 1:] - near) / 8.0), dim=1)
        image_code, guide_code = self.context.encode_inputs(guide, left / 255.0, self.scale)
        size = image_code.shape[-2:]
        extra = F.interpolate(torch.cat((candidates / self.max_disparity, support), dim=1), size, mode="bilinear",
                              align_corners=False)
        learned = self.weight_head(self.context(image_code, guide_code, (extra,)))
        learned = F.interpolate(learned, priors.shape[-2:], mode="bilinear", align_corners=False)
        logits = learned + self.initial_logits(near, focal_baseline)
        # A frame without a single hint has no prior (0 everywhere, read as infinitely far): stereo alone.
        no_prior = logits[:, :2].masked_fill(near <= 0, float("-inf"))
        weights = torch.softmax(torch.cat((no_prior, logits[:, 2:]), dim=1), dim=1)
        fused = (weights * candidates).sum(dim=1, keepdim=True)
        prior_weights = weights[:, :2]
        prior = (prior_weights * priors).sum(dim=1, keepdim=True) / prior_weights.sum(dim=1, keepdim=True).clamp(min=1e-12)
        return fused, prior, weights[:, 2:]
