"""The image-guided 2D encoder-decoder shared by deformable propagation and depth conversion.

It fuses the (downsampled) left image with a guidance map (stereo features for DP, the warp
error for DDC) and optional extra encodings, and runs two stacked hourglasses down to 1/32 of its
working resolution, which is why inputs must be multiples of 128 at full resolution.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from sdgdepth_cli.model.layers import FEATURE_LAYOUT, ConvBnAct, ScaleFuse, conv_bilinear_downsampled, inference_layout


class GuidedContextNet(nn.Module):
    """``(guide (B, Cg, h', w'), image (B, 3, H, W))`` -> ``(B, C, h, w)`` at 1/``scale`` of the image.

    The guide is resampled to the working resolution; ``extra`` maps (already at that resolution)
    are concatenated after the image and guide encodings.
    """

    CONV_NORM_PAIRS = (("guide_conv", "guide_norm.0"),)  # resampled in between: still foldable

    def __init__(self, guide_channels: int, extra_channels: int = 0, width: int = 32, bottleneck: int = 48) -> None:
        super().__init__()
        self.image_stem = nn.Sequential(ConvBnAct(3, 16, 3), ConvBnAct(16, 16, 3))
        self.guide_conv = nn.Conv2d(guide_channels, 16, 3, 1, 1, bias=False)
        self.guide_norm = nn.Sequential(nn.BatchNorm2d(16), nn.ReLU(inplace=True))
        in_ch = 32 + extra_channels
        self.full_skip = ConvBnAct(in_ch, width, 3)
        self.down_stem = nn.Sequential(ConvBnAct(in_ch, width, 3), ConvBnAct(width, width, 5, 2, 2), ConvBnAct(width, width, 3))
        depth_widths = (width, width, width, bottleneck)
        self.encoder_a = nn.ModuleList(
            ConvBnAct(width, c, 3, stride=2) for c in depth_widths
        )
        self.decoder_a = nn.ModuleList(
            ScaleFuse(c_in, width, upsample=True) for c_in in reversed(depth_widths)
        )
        self.encoder_b = nn.ModuleList(ScaleFuse(width, c, upsample=False) for c in depth_widths)
        self.decoder_b = nn.ModuleList(
            ScaleFuse(c_in, width, upsample=True) for c_in in (*reversed(depth_widths), width)
        )
        self.out_conv = ConvBnAct(width, width, 3)
        self.out_merge = ConvBnAct(2 * width, width, 3)

    def encode_inputs(self, guide: torch.Tensor, image: torch.Tensor, scale: int) -> tuple[torch.Tensor, torch.Tensor]:
        """Image and guide encodings at 1/``scale`` of the image: ``(B, 16, h, w)`` each."""
        if scale != 1:
            image = F.interpolate(image, [image.shape[-2] // scale, image.shape[-1] // scale],
                                  mode="bilinear", align_corners=False)
        image_code = self.image_stem(image)
        guide_code = conv_bilinear_downsampled(self.guide_conv, guide, image_code.shape[-2:])
        return image_code, self.guide_norm(guide_code)

    def forward(self, image_code: torch.Tensor, guide_code: torch.Tensor,
                extra: tuple[torch.Tensor, ...] = ()) -> torch.Tensor:
        x = inference_layout(torch.cat((image_code, guide_code, *extra), dim=1), self.training, FEATURE_LAYOUT)
        full = self.full_skip(x)
        x = self.down_stem(x)
        skips = [x]
        for down in self.encoder_a:
            x = down(x)
            skips.append(x)
        bottom = skips.pop()
        first_pass = []
        for up, skip in zip(self.decoder_a, reversed(skips)):
            x = up(x, skip)
            first_pass.append(x)
        first_pass.reverse()  # finest first: first_pass[0] is at 1/2 of the working resolution
        second_pass = []
        for down, skip in zip(self.encoder_b, (*first_pass[1:], bottom)):
            x = down(x, skip)
            second_pass.append(x)
        for up, skip in zip(self.decoder_b, (*reversed(second_pass[:-1]), first_pass[0], full)):
            x = up(x, skip)
        x = self.out_conv(x)
        coarse = F.interpolate(first_pass[0], x.shape[-2:], mode="bilinear", align_corners=False)
        return self.out_merge(torch.cat((x, coarse), dim=1)).contiguous()
