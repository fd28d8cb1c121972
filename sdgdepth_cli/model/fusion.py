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

With an evidence radius, stereo's weight is further multiplied by :func:`hint_agreement`: it
counts only where its disparity lies among those of the nearby hints (between the nearest and
the farthest surface the LiDAR saw there). A stereo branch that fails on images unlike its
training data (real photographs after synthetic training) then cannot pull the depth away from
every LiDAR point around it: the network falls back to its prior.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from sdgdepth_cli.model.context import GuidedContextNet
from sdgdepth_cli.model.ddc import warp_right_image
from sdgdepth_cli.model.numerics import channel_softmax

CANDIDATES = 3
"""The disparity-averaged prior, the depth-averaged prior, stereo."""
GUIDE_CHANNELS = 3 * CANDIDATES + 2
"""Warp error of each candidate (RGB), their disparity differences to the near prior."""
EXTRA_CHANNELS = CANDIDATES + 1
"""Each candidate / max disparity, and the priors' support, at working resolution."""


def hint_range(hint: torch.Tensor, radius: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Smallest and largest hint ``(B, 1, H, W)`` [px, 0 = none] within ``radius`` px of each pixel
    (a square window), each ``(B, 1, H, W)``; both 0 where no hint is in reach.

    >>> hint = torch.zeros(1, 1, 1, 6); hint[0, 0, 0, 1], hint[0, 0, 0, 2] = 4.0, 9.0
    >>> [t.flatten().tolist() for t in hint_range(hint, 1)]
    [[4.0, 4.0, 4.0, 9.0, 0.0, 0.0], [4.0, 9.0, 9.0, 9.0, 0.0, 0.0]]
    """
    window = lambda x: F.max_pool2d(F.max_pool2d(x, (1, 2 * radius + 1), 1, (0, radius)),  # noqa: E731
                                    (2 * radius + 1, 1), 1, (radius, 0))  # separable: rows, then columns
    largest = window(hint)
    smallest = -window(torch.where(hint > 0, -hint, torch.full_like(hint, -torch.finfo(hint.dtype).max)))
    return torch.where(largest > 0, smallest, torch.zeros_like(smallest)), largest


def hint_agreement(stereo: torch.Tensor, hint: torch.Tensor, radius: int, tolerance: float) -> torch.Tensor:
    """How well ``stereo`` ``(B, 1, H, W)`` [px] agrees with the hints within ``radius`` px: 1 inside
    the range of their disparities, ``exp(-distance / tolerance)`` outside it, 0 with no hint in reach.

    >>> hint = torch.zeros(1, 1, 1, 4); hint[0, 0, 0, 0], hint[0, 0, 0, 1] = 10.0, 20.0
    >>> stereo = torch.tensor([15.0, 21.0, 30.0, 15.0]).view(1, 1, 1, 4)
    >>> [round(v, 3) for v in hint_agreement(stereo, hint, 1, 1.0).flatten().tolist()]
    [1.0, 0.368, 0.0, 0.0]
    """
    low, high = hint_range(hint, radius)
    outside = (low - stereo).clamp(min=0) + (stereo - high).clamp(min=0)
    return torch.where(high > 0, torch.exp(-outside / tolerance), torch.zeros_like(stereo))


def warp_to_left(right: torch.Tensor, disparity: torch.Tensor) -> torch.Tensor:
    """The right image ``(B, 3, H, W)`` resampled at ``x - disparity`` (the left view's pixel
    that sees the same point); zeros outside the image."""
    return warp_right_image(right, -disparity)


class PriorFusion(nn.Module):
    """``(left, right (B, 3, H, W) 0..255, priors (B, 2, H, W), stereo, support, hint (B, 1, H, W),
    focal_baseline (B,))`` -> the fused disparity, the fused prior (both px) and the stereo
    weight, each ``(B, 1, H, W)``. ``evidence`` = ``(radius, tolerance)`` of the hint-agreement
    gate (None: none)."""

    def __init__(self, max_disparity: int, scale: int, width: int, bottleneck: int, initial_stereo_logit: float,
                 switch_depth: float, switch_width: float, evidence: tuple[int, float] | None = None) -> None:
        super().__init__()
        self.evidence = evidence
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
                support: torch.Tensor, hint: torch.Tensor,
                focal_baseline: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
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
        # The priors' blend from their own two logits: renormalising the three-way weights instead
        # divides two underflowed numbers wherever stereo takes nearly all the weight.
        prior = (channel_softmax(logits[:, :2]) * priors).sum(dim=1, keepdim=True)
        stereo_weight = channel_softmax(logits)[:, 2:]
        if self.evidence is not None:
            stereo_weight = stereo_weight * hint_agreement(stereo, hint, *self.evidence)
        # A frame without a single hint has no prior (0 everywhere, read as infinitely far): stereo alone.
        stereo_weight = torch.where(near > 0, stereo_weight, torch.ones_like(stereo_weight))
        return torch.lerp(prior, stereo, stereo_weight), prior, stereo_weight
