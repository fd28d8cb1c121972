"""Disparity-depth conversion (DDC): learned residuals that turn the stereo disparity into depth.

From the warp error of the right image, the left image, the disparity D and its depth bf/D, a
guided encoder-decoder at 1/2 resolution predicts a disparity residual d1 in (-0.2, 0.2) px and a
depth residual d2 in (-0.6, 0.6) m; depth = bf / (D + d1) (+ d2 where the config applies it).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from sdgdepth_cli.model.config import ModelConfig
from sdgdepth_cli.model.context import GuidedContextNet
from sdgdepth_cli.model.layers import ConvBnAct
from sdgdepth_cli.model.shapes import check_stereo_inputs
from sdgdepth_cli.model.tracing import exporting


def warp_right_image(right: torch.Tensor, disparity: torch.Tensor) -> torch.Tensor:
    """Bilinearly resample ``right`` ``(B, C, H, W)`` at ``x + disparity`` (zeros outside).

    The published network samples at ``x + d`` (not ``x - d``); its checkpoints were trained on
    that warp error, so it is kept.
    """
    b, c, h, w = right.shape
    if exporting():
        return _warped_rows(right, torch.arange(w, device=right.device, dtype=right.dtype) + disparity[:, 0])
    ys, xs = torch.meshgrid(torch.arange(h, device=right.device), torch.arange(w, device=right.device), indexing="ij")
    x = xs.to(right.dtype) + disparity[:, 0]
    y = ys.to(right.dtype).expand(b, h, w)
    grid = torch.stack((2 * x / (w - 1) - 1, 2 * y / (h - 1) - 1), dim=-1)
    return F.grid_sample(right, grid, mode="bilinear", padding_mode="zeros", align_corners=True)


def _warped_rows(right: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """:func:`warp_right_image` for an export: each row read linearly at columns ``x`` ``(B, H, W)``
    by two gathers (onnxruntime's GridSample is several times slower on the CPU than the gathers,
    and the warp never leaves its row)."""
    b, c, h, w = right.shape
    whole = x.floor()
    fraction = (x - whole).unsqueeze(1)

    def column(at: torch.Tensor) -> torch.Tensor:  # right at whole columns ``at``, zero outside the image
        inside = ((at >= 0) & (at <= w - 1)).unsqueeze(1).to(right.dtype)
        return right.gather(3, at.clamp(0, w - 1).long().unsqueeze(1).expand(b, c, h, w)) * inside

    return column(whole) * (1 - fraction) + column(whole + 1) * fraction


def depth_from_disparity(disparity: torch.Tensor, focal_baseline: torch.Tensor, min_disparity: torch.Tensor | None = None) -> torch.Tensor:
    """``bf / (d + 1e-6)``; where ``min_disparity`` is given, 0 at or below it. ``focal_baseline`` (B,).

    >>> disparity = torch.tensor([8.0, 0.5]).view(1, 1, 1, 2)
    >>> depth_from_disparity(disparity, torch.tensor([400.0]), min_disparity=torch.tensor(1.0)).flatten().tolist()
    [50.0, 0.0]
    """
    fb = focal_baseline.view(-1, 1, 1, 1).to(disparity.dtype)
    depth = fb / (disparity + 1e-6)
    if min_disparity is None:
        return depth
    return torch.where(disparity > min_disparity, depth, torch.zeros_like(depth))


class DisparityDepthConversion(nn.Module):
    """``(left, right (B, 3, H, W), disparity (B, 1, H, W), focal_baseline (B,))`` -> refined disparity
    and depth ``(B, 1, H, W)``."""

    CONV_NORM_PAIRS = (("disparity_conv", "encoding_norm.0"), ("depth_conv", "encoding_norm.0"))

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.config = config
        width = config.unet_channels
        self.context = GuidedContextNet(3, extra_channels=16, width=width, bottleneck=config.unet_bottleneck_channels)
        self.disparity_conv = nn.Conv2d(1, 8, 3, 1, 1, bias=False)
        self.depth_conv = nn.Conv2d(1, 8, 3, 1, 1, bias=False)
        # One normalisation serves both encodings, as in the published network.
        self.encoding_norm = nn.Sequential(nn.BatchNorm2d(8), nn.ReLU(inplace=True))
        self.disparity_head = ConvBnAct(width + 8, 1, 3, relu=False)
        self.depth_head = ConvBnAct(width + 8, 1, 3, relu=False)

    def forward(self, left: torch.Tensor, right: torch.Tensor, disparity: torch.Tensor,
                focal_baseline: torch.Tensor, residual_share: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """``residual_share`` ``(B, 1, H, W)`` in 0..1: how much of the disparity residual to apply per
        pixel (None: all of it). A network with a prior fusion passes its stereo weight, so DDC
        corrects what stereo contributed and leaves the LiDAR prior as it is."""
        check_stereo_inputs(left, right, disparity, focal_baseline, map_name="disparity")
        cfg = self.config
        fb_min = focal_baseline.view(-1, 1, 1, 1).to(disparity.dtype) / cfg.min_depth_ratio
        depth = depth_from_disparity(disparity, focal_baseline, fb_min)
        error = left - warp_right_image(right, disparity)
        image_code, error_code = self.context.encode_inputs(error, left, cfg.conversion_scale)
        size = error_code.shape[-2:]
        disparity_code = F.interpolate(self.encoding_norm(self.disparity_conv(disparity)), size, mode="bilinear", align_corners=True)
        depth_code = F.interpolate(self.encoding_norm(self.depth_conv(depth)), size, mode="bilinear", align_corners=True)
        x = self.context(image_code, error_code, (disparity_code, depth_code))
        disparity_residual = self._residual(self.disparity_head(torch.cat((x, disparity_code), 1)), cfg.disparity_residual_range)
        if residual_share is not None:
            disparity_residual = disparity_residual * residual_share
        refined = torch.clamp(disparity + disparity_residual, min=0.0, max=float(cfg.max_disparity))
        depth = depth_from_disparity(refined, focal_baseline)
        if cfg.apply_depth_residual:
            depth = depth + self._residual(self.depth_head(torch.cat((x, depth_code), 1)), cfg.depth_residual_range)
        return refined, torch.clamp(depth, min=0.0, max=float(cfg.max_depth))

    def _residual(self, logits: torch.Tensor, bound: float) -> torch.Tensor:
        """Upsample to full resolution, squash into ``(-bound, bound)``."""
        scale = self.config.conversion_scale
        if scale != 1:
            logits = F.interpolate(logits, scale_factor=scale, mode="bilinear", align_corners=True)
        return (torch.sigmoid(logits) - 0.5) * 2.0 * bound
