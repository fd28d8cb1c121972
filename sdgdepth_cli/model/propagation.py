"""Deformable propagation (DP): spread sparse LiDAR disparities to their neighbourhood.

At 1/4 resolution, each pixel looks at a (2r+1)^2 window of taps (9x9) displaced by learned
offsets, weights the taps by the softmax of its feature's correlation with theirs ("local
self-correlation"), and takes the weighted sum of the hints found there. The weighted share of
taps that carried a hint is the confidence of the propagated value.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from sdgdepth_cli.model.config import ModelConfig
from sdgdepth_cli.model.context import GuidedContextNet
from sdgdepth_cli.model.layers import FEATURE_LAYOUT, ConvBnAct, inference_layout
from sdgdepth_cli.model.shapes import check_shape


def _normalised_grid(points: torch.Tensor, height: int, width: int) -> torch.Tensor:
    """Pixel coordinates ``(..., 2)`` (x, y) to grid_sample's [-1, 1] range, corners aligned."""
    x = 2 * points[..., 0:1] / (width - 1) - 1
    y = 2 * points[..., 1:2] / (height - 1) - 1
    return torch.cat((x, y), dim=-1)


def window_offsets(radius: int, device: torch.device | None = None) -> torch.Tensor:
    """Regular window taps ``(T, 2)`` as (dx, dy), dx the slower-varying index (published order).

    >>> window_offsets(1)[:4].tolist()
    [[-1, -1], [-1, 0], [-1, 1], [0, -1]]
    """
    steps = torch.arange(-radius, radius + 1, device=device)
    dx, dy = torch.meshgrid(steps, steps, indexing="ij")
    return torch.stack((dx, dy)).reshape(2, -1).t()


class DeformablePropagation(nn.Module):
    """``(guide (B, Cg, H/2, W/2), left (B, 3, H, W), hint (B, 1, H, W))`` -> propagated hint and
    confidence, both ``(B, 1, H, W)``; the hint in full-resolution pixels, 0 where nothing reached."""

    def __init__(self, config: ModelConfig, guide_channels: int) -> None:
        super().__init__()
        self.scale = config.propagation_scale
        self.radius = config.propagation_radius
        self.offset_range = config.offset_range
        taps = config.propagation_taps
        width = config.unet_channels
        self.context = GuidedContextNet(guide_channels, width=width, bottleneck=config.unet_bottleneck_channels)
        self.offset_head = None
        if config.ablation.learned_offsets:
            self.offset_head = nn.Sequential(ConvBnAct(width, taps, 3), ConvBnAct(taps, 2 * taps, 3, relu=False))

    def tap_positions(self, features: torch.Tensor) -> torch.Tensor:
        """Where each pixel's taps land: ``(B, T, h, w, 2)`` pixel coordinates (x, y).

        Taps come out row by row (dy slower than dx); the offset head's channels ``2t, 2t + 1``
        displace tap ``t`` of :func:`window_offsets` (dx slower), the published layout. Always
        float32: in bf16, coordinates past x = 256 step by 2 px, more than the learned offsets.
        """
        b, _, h, w = features.shape
        side = 2 * self.radius + 1
        offsets = window_offsets(self.radius, features.device).float().view(1, -1, 1, 1, 2)
        if self.offset_head is not None:
            # in oneDNN's layout, where the larger of its convolutions runs faster
            laid_out = inference_layout(features, self.training, FEATURE_LAYOUT)
            learned = self.offset_range * (torch.sigmoid(self.offset_head(laid_out).float()) - 0.5) * 2.0
            centre = offsets.shape[1] // 2
            learned[:, 2 * centre : 2 * centre + 2] = 0  # the centre tap stays on the pixel itself
            offsets = offsets + learned.view(b, -1, 2, h, w).permute(0, 1, 3, 4, 2)
        offsets = offsets.view(offsets.shape[0], side, side, *offsets.shape[2:]).transpose(1, 2).reshape(offsets.shape)
        ys, xs = torch.meshgrid(torch.arange(h, device=features.device), torch.arange(w, device=features.device), indexing="ij")
        pixels = torch.stack((xs, ys), dim=-1).float()  # (h, w, 2)
        return pixels.view(1, 1, h, w, 2) + offsets

    def forward(self, guide: torch.Tensor, left: torch.Tensor, hint: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        check_shape("left", left, (None, 3, None, None))
        b, _, h, w = left.shape
        check_shape("guide", guide, (b, None, h // 2, w // 2))
        check_shape("hint", hint, (b, 1, h, w))
        features = self.context(*self.context.encode_inputs(guide, left, self.scale))  # (B, C, h, w)
        return self.propagate(features, hint)

    def propagate(self, features: torch.Tensor, hint: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Spread ``hint`` ``(B, 1, H, W)`` px with the self-correlation of ``features`` ``(B, C, H/s, W/s)``.

        Only the offset head follows autocast: the taps' positions, their correlation with the
        centre and the weighted hints are float32 (the correlations of fp16 features overflow it).
        """
        b, _, h, w = features.shape
        check_shape("hint", hint, (b, 1, h * self.scale, w * self.scale))
        positions = self.tap_positions(features)  # (B or 1 for a fixed window, T, h, w, 2)
        with torch.autocast(features.device.type, enabled=False):
            return self._weighted_hints(features.float(), positions, hint.float())

    def _weighted_hints(self, features: torch.Tensor, positions: torch.Tensor,
                        hint: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        b, c, h, w = features.shape
        low_hint = F.interpolate(hint, [hint.shape[-2] // self.scale, hint.shape[-1] // self.scale], mode="nearest") * (1 / self.scale)
        grid = _normalised_grid(positions, h, w)
        grid = grid.expand(b, *grid.shape[1:])
        taps = grid.shape[1]
        logits = self._tap_logits(features, grid)
        weights = torch.softmax(logits / math.sqrt(c), dim=1)  # (B, T, h*w)
        # The published network samples hints with grid_sample's default corner convention
        # (align_corners=False) on a grid normalised for aligned corners; kept for parity.
        tap_hints = F.grid_sample(low_hint, grid.reshape(b, taps * h, w, 2), mode="nearest", padding_mode="border",
                                  align_corners=False).view(b, taps, h * w)
        propagated = (weights * tap_hints).sum(dim=1).view(b, 1, h, w)
        confidence = (weights * (tap_hints > 0).to(weights.dtype)).sum(dim=1).view(b, 1, h, w)
        propagated = F.interpolate(propagated, scale_factor=self.scale, mode="nearest") * self.scale
        confidence = F.interpolate(confidence, scale_factor=self.scale, mode="nearest")
        return propagated, confidence

    def _tap_logits(self, features: torch.Tensor, grid: torch.Tensor) -> torch.Tensor:
        """Each tap's correlation with its own pixel's feature, ``(B, T, h*w)``, for taps at ``grid``
        (``(B, T, h, w, 2)``, grid_sample's [-1, 1] range, corners aligned).

        The published network samples C feature channels bilinearly at every tap (81 for
        ``official``) and dots them with the centre. A bilinear sample is linear in the features,
        so the same logit is the bilinear interpolation of the centre's dot products with the four
        whole pixels around the tap. Those products are computed once per whole displacement the
        taps can reach: ``(2R + 1)^2`` maps with ``R = radius + ceil(offset_range) + 1`` (169 for
        ``official``). grid_sample's mapping back to pixels and its border clamp are kept, and
        replicate padding gives the clamped pixels their values. Equal up to rounding (the parity tests
        against the authors' forward pass cover it), and cheaper: a product per displacement, not per tap.
        """
        b, _, h, w = features.shape
        taps = grid.shape[1]
        reach = self.radius + math.ceil(self.offset_range) + 1
        side = 2 * reach + 1
        padded = F.pad(features, (reach,) * 4, mode="replicate")
        products = torch.stack([(features * padded[:, :, i : i + h, j : j + w]).sum(dim=1)
                                for i in range(side) for j in range(side)], dim=1).view(b, side * side, h * w)
        x = ((grid[..., 0] + 1) / 2 * (w - 1)).clamp(0, w - 1)
        y = ((grid[..., 1] + 1) / 2 * (h - 1)).clamp(0, h - 1)
        left, top = x.floor(), y.floor()
        columns = torch.arange(w, device=x.device, dtype=x.dtype)
        rows = torch.arange(h, device=x.device, dtype=x.dtype).view(h, 1)
        corner = ((top - rows + reach) * side + (left - columns + reach)).long().view(b, taps, h * w)
        corner = corner.clamp(0, side * side - side - 2)  # inside already, unless an offset was NaN
        at = lambda shift: torch.gather(products[:, shift:], 1, corner)  # noqa: E731  (a neighbouring pixel)
        across = (x - left).view(b, taps, h * w)
        upper = torch.lerp(at(0), at(1), across)
        lower = torch.lerp(at(side), at(side + 1), across)
        return torch.lerp(upper, lower, (y - top).view(b, taps, h * w))
