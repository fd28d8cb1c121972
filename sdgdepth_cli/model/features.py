"""Feature pyramids: one for the stereo images, one for the (propagated) sparse hints.

Both are the same encoder-decoder (residual encoder down to 1/32 with pyramid pooling, a decoder
back to 1/2 with skip connections); they differ only in the input channels and in whether the
group-wise-correlation heads exist. Level ``i`` of every list is at resolution 1/2^(i+1).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from sdgdepth_cli.model.config import ModelConfig
from sdgdepth_cli.model.layers import FEATURE_LAYOUT, ResidualBlock, conv_bn, conv_bn_relu, inference_layout


class PyramidPooling(nn.Module):
    """Sum of the input and four average-pooled, 1x1-convolved, upsampled copies (ICNet style)."""

    def __init__(self, channels: int) -> None:
        super().__init__()
        self.branches = nn.ModuleList(
            nn.Sequential(nn.Conv2d(channels, channels, 1, bias=False), nn.BatchNorm2d(channels), nn.ReLU(inplace=True))
            for _ in range(4)
        )

    @staticmethod
    def pooling_windows(height: int, width: int) -> list[tuple[int, int]]:
        """Pooling windows, largest first: the input split into 2 .. min(H, W) cells (4 steps)."""
        cells = np.linspace(2, min(height, width), 4, dtype=int)
        return [(int(height / n), int(width / n)) for n in cells][::-1]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        height, width = x.shape[-2:]
        total = x
        for branch, window in zip(self.branches, self.pooling_windows(height, width)):
            pooled = branch(F.avg_pool2d(x, window, stride=window))
            total = total + 0.25 * F.interpolate(pooled, (height, width), mode="bilinear", align_corners=False)
        return torch.relu(total / 2.0)


@dataclass
class PyramidFeatures:
    """Per-level features at 1/2 .. 1/32: group-correlation features (images only) and concat features."""

    gwc: list[torch.Tensor] | None
    concat: list[torch.Tensor]


class FeaturePyramid(nn.Module):
    """Encoder-decoder feature pyramid with per-level heads.

    Input ``(B, in_channels, H, W)``; H and W multiples of 32. Outputs at 1/2, 1/4, 1/8, 1/16, 1/32.
    """

    def __init__(self, config: ModelConfig, in_channels: int, with_gwc_heads: bool) -> None:
        super().__init__()
        enc = config.encoder_channels
        stem = config.stem_channels
        self.stem = nn.Sequential(
            *conv_bn_relu(in_channels, stem, 3, 2, 1), *conv_bn_relu(stem, stem), *conv_bn_relu(stem, stem)
        )
        # Flattened so that the parameter names stay those of one residual block per level.
        widths = (stem, *enc)
        self.encoder = nn.ModuleList(
            nn.Sequential(ResidualBlock(widths[i], widths[i + 1], 1 if i == 0 else 2)) for i in range(len(enc))
        )
        self.pooling = PyramidPooling(enc[-1])
        # Decoder from 1/32 up to 1/2: upsample the coarser map, concatenate the encoder skip, merge.
        self.decoder_up = nn.ModuleList(
            nn.Sequential(nn.Upsample(scale_factor=2), conv_bn(enc[i + 1], enc[i], 3), nn.ReLU(inplace=True))
            for i in reversed(range(len(enc) - 1))
        )
        self.decoder_merge = nn.ModuleList(conv_bn_relu(2 * enc[i], enc[i]) for i in reversed(range(len(enc) - 1)))
        self.gwc_heads = None
        if with_gwc_heads:
            self.gwc_heads = nn.ModuleList(
                nn.Sequential(*conv_bn_relu(c, g), nn.Conv2d(g, g, 1, bias=False))
                for c, g in zip(enc, config.gwc_channels)
            )
        cc = config.concat_channels
        # The 1/2-resolution head is narrower (official: 32 hidden and cc/2 output channels).
        fine, coarse = config.concat_hidden_channels
        hidden = [fine] + [coarse] * (len(enc) - 1)
        outputs = [cc // 2] + [cc] * (len(enc) - 1)
        self.concat_heads = nn.ModuleList(
            nn.Sequential(*conv_bn_relu(c, h), nn.Conv2d(h, o, 1, bias=False)) for c, h, o in zip(enc, hidden, outputs)
        )

    def forward(self, x: torch.Tensor) -> PyramidFeatures:
        x = self.stem(inference_layout(x, self.training, FEATURE_LAYOUT))
        skips = []
        for level in self.encoder:
            x = level(x)
            skips.append(x)
        x = self.pooling(x)
        levels = [x]  # coarsest first while decoding
        for up, merge, skip in zip(self.decoder_up, self.decoder_merge, reversed(skips[:-1])):
            x = merge(torch.cat((skip, up(x)), dim=1))
            levels.append(x)
        levels.reverse()  # 1/2 .. 1/32
        gwc = None if self.gwc_heads is None else [head(f).contiguous() for head, f in zip(self.gwc_heads, levels)]
        return PyramidFeatures(gwc=gwc, concat=[head(f).contiguous() for head, f in zip(self.concat_heads, levels)])
