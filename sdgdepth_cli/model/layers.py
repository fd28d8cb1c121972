"""Small building blocks shared by the 2D and 3D parts of the network."""

from __future__ import annotations

import torch
from torch import nn


class Conv3d(nn.Conv3d):
    """``nn.Conv3d`` that always takes oneDNN's kernel for float32 CPU tensors.

    PyTorch picks its kernel with a heuristic made for 2D inputs (batch x channels x depth x height
    > 20480); narrow cost volumes fail it and fall to the generic ``slow_conv3d``, 8-16x slower
    than oneDNN on the same shapes. Weights, outputs and gradients are those of ``nn.Conv3d``.
    """

    def _conv_forward(self, x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor | None) -> torch.Tensor:
        if (x.device.type == "cpu" and x.dtype == torch.float32 and weight.dtype == torch.float32
                and self.padding_mode == "zeros" and isinstance(self.padding, tuple)
                and torch.backends.mkldnn.is_available() and torch.backends.mkldnn.enabled):
            return torch.mkldnn_convolution(x, weight, bias, self.padding, self.stride, self.dilation, self.groups)
        return super()._conv_forward(x, weight, bias)


def conv_bn(in_ch: int, out_ch: int, kernel: int, stride: int = 1, pad: int = 1, dims: int = 2) -> nn.Sequential:
    """Convolution without bias followed by batch norm (2D or 3D)."""
    conv = nn.Conv2d if dims == 2 else Conv3d
    norm = nn.BatchNorm2d if dims == 2 else nn.BatchNorm3d
    return nn.Sequential(conv(in_ch, out_ch, kernel, stride, pad, bias=False), norm(out_ch))


def conv_bn_relu(in_ch: int, out_ch: int, kernel: int = 3, stride: int = 1, pad: int = 1, dims: int = 2) -> nn.Sequential:
    """:func:`conv_bn` then ReLU."""
    return nn.Sequential(conv_bn(in_ch, out_ch, kernel, stride, pad, dims), nn.ReLU(inplace=True))


def deconv_bn(in_ch: int, out_ch: int) -> nn.Sequential:
    """3D transposed convolution that doubles D, H and W exactly, then batch norm."""
    return nn.Sequential(
        nn.ConvTranspose3d(in_ch, out_ch, 3, stride=2, padding=1, output_padding=1, bias=False),
        nn.BatchNorm3d(out_ch),
    )


class ConvBnAct(nn.Module):
    """2D convolution (or transposed convolution), batch norm, optional ReLU."""

    def __init__(self, in_ch: int, out_ch: int, kernel: int, stride: int = 1, pad: int = 1,
                 transposed: bool = False, relu: bool = True) -> None:
        super().__init__()
        conv = nn.ConvTranspose2d if transposed else nn.Conv2d
        self.conv = conv(in_ch, out_ch, kernel, stride, pad, bias=False)
        self.bn = nn.BatchNorm2d(out_ch)
        self.relu = relu

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.bn(self.conv(x))
        return torch.relu(x) if self.relu else x


class ScaleFuse(nn.Module):
    """Change resolution by 2 (strided conv down, or transposed conv up), concatenate a skip, fuse."""

    def __init__(self, in_ch: int, out_ch: int, upsample: bool) -> None:
        super().__init__()
        self.conv1 = ConvBnAct(in_ch, out_ch, 4 if upsample else 3, stride=2, pad=1, transposed=upsample)
        self.conv2 = ConvBnAct(2 * out_ch, out_ch, 3)

    def forward(self, x: torch.Tensor, skip: torch.Tensor) -> torch.Tensor:
        x = self.conv1(x)
        if x.shape != skip.shape:
            raise ValueError(f"resolution mismatch {tuple(x.shape)} vs skip {tuple(skip.shape)}")
        return self.conv2(torch.cat((x, skip), dim=1))


class ResidualBlock(nn.Module):
    """Two 3x3 conv+BN with an identity (or 1x1 projected) shortcut and no final activation."""

    def __init__(self, in_ch: int, out_ch: int, stride: int) -> None:
        super().__init__()
        self.conv1 = conv_bn_relu(in_ch, out_ch, 3, stride, 1)
        self.conv2 = conv_bn(out_ch, out_ch, 3, 1, 1)
        self.downsample = None
        if stride != 1 or in_ch != out_ch:
            self.downsample = nn.Sequential(nn.Conv2d(in_ch, out_ch, 1, stride, bias=False), nn.BatchNorm2d(out_ch))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        shortcut = x if self.downsample is None else self.downsample(x)
        return self.conv2(self.conv1(x)) + shortcut
