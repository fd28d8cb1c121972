"""The 3D CNN: residual stems, hourglasses, the multi-scale fusion hourglass, and the
uncertainty-driven disparity search of the coarse-to-fine stages."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from sdgdepth_cli.model.layers import Conv3d, conv_bn, conv_bn_relu, deconv_bn


def add_shortcut_relu(x: torch.Tensor, shortcut: nn.Sequential, source: torch.Tensor) -> torch.Tensor:
    """``relu(x + shortcut(source))`` written into ``x``, a fresh layer output that nothing else reads
    (batch norm's backward does not need its output), so that no third volume is allocated.

    ``shortcut`` is a :func:`conv_bn`; once its batch norm is folded (inference) the convolution adds
    itself into ``x`` in one pass (:meth:`Conv3d.add_into`).
    """
    conv, norm = shortcut
    if isinstance(norm, nn.Identity):
        return conv.add_into(x, source, relu=True)
    return torch.relu_(x.add_(shortcut(source)))


class ResidualStem3d(nn.Module):
    """Two conv layers into ``channels``, then a residual pair: the entry of every volume branch."""

    def __init__(self, in_ch: int, channels: int) -> None:
        super().__init__()
        self.enter = nn.Sequential(*conv_bn_relu(in_ch, channels, dims=3), *conv_bn_relu(channels, channels, dims=3))
        self.refine = nn.Sequential(*conv_bn_relu(channels, channels, dims=3), conv_bn(channels, channels, 3, dims=3))

    def forward(self, volume: torch.Tensor) -> torch.Tensor:
        x = self.enter(volume)
        return self.refine(x).add_(x)  # in place: one volume fewer at the peak


class Hourglass(nn.Module):
    """3D encoder-decoder down to 1/4 of its input (D, H, W) and back, with 1x1 shortcuts."""

    def __init__(self, ch: int) -> None:
        super().__init__()
        self.conv1 = conv_bn_relu(ch, 2 * ch, 3, 2, 1, dims=3)
        self.conv2 = conv_bn_relu(2 * ch, 2 * ch, dims=3)
        self.conv3 = conv_bn_relu(2 * ch, 4 * ch, 3, 2, 1, dims=3)
        self.conv4 = conv_bn_relu(4 * ch, 4 * ch, dims=3)
        self.conv5 = deconv_bn(4 * ch, 2 * ch)
        self.conv6 = deconv_bn(2 * ch, ch)
        self.redir1 = conv_bn(ch, ch, 1, 1, 0, dims=3)
        self.redir2 = conv_bn(2 * ch, 2 * ch, 1, 1, 0, dims=3)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        conv2 = self.conv2(self.conv1(x))
        conv4 = self.conv4(self.conv3(conv2))
        conv5 = add_shortcut_relu(self.conv5(conv4), self.redir2, conv2)
        return add_shortcut_relu(self.conv6(conv5), self.redir1, x)


class FusionHourglass(nn.Module):
    """Hourglass over the 1/8 volume that takes in the 1/16 and 1/32 volumes on its way down."""

    def __init__(self, ch: int, mid_ch: int, low_ch: int) -> None:
        super().__init__()
        self.conv1 = Conv3d(ch, 2 * ch, 3, 2, 1, bias=False)
        self.combine1 = conv_bn_relu(2 * ch + mid_ch, 2 * ch, dims=3)
        self.conv2 = conv_bn_relu(2 * ch, 2 * ch, dims=3)
        self.conv3 = Conv3d(2 * ch, 4 * ch, 3, 2, 1, bias=False)
        self.combine2 = conv_bn_relu(4 * ch + low_ch, 4 * ch, dims=3)
        self.conv4 = conv_bn_relu(4 * ch, 4 * ch, dims=3)
        self.conv8 = deconv_bn(4 * ch, 2 * ch)
        self.conv9 = deconv_bn(2 * ch, ch)
        self.redir1 = conv_bn(ch, ch, 1, 1, 0, dims=3)
        self.redir2 = conv_bn(2 * ch, 2 * ch, 1, 1, 0, dims=3)

    def forward(self, x: torch.Tensor, mid: torch.Tensor, low: torch.Tensor) -> torch.Tensor:
        conv2 = self.conv2(self.combine1(torch.cat((self.conv1(x), mid), dim=1)))
        conv4 = self.conv4(self.combine2(torch.cat((self.conv3(conv2), low), dim=1)))
        conv8 = add_shortcut_relu(self.conv8(conv4), self.redir2, conv2)
        return add_shortcut_relu(self.conv9(conv8), self.redir1, x)


def cost_head(ch: int) -> nn.Sequential:
    """3D conv head from ``ch`` channels to one matching-cost channel."""
    return nn.Sequential(*conv_bn_relu(ch, ch, dims=3), Conv3d(ch, 1, 3, 1, 1, bias=False))


def cost_probability(cost: torch.Tensor) -> torch.Tensor:
    """A cost head's output ``(B, 1, D, h, w)`` as a distribution over its disparities, ``(B, D, h, w)``.

    >>> cost_probability(torch.zeros(1, 1, 4, 1, 1)).flatten().tolist()
    [0.25, 0.25, 0.25, 0.25]
    """
    return torch.softmax(cost.squeeze(1), dim=1)


def expected_disparity(probability: torch.Tensor, disparities: torch.Tensor) -> torch.Tensor:
    """Soft-argmax: ``sum_d p(d) * d`` over dim 1, keeping it: ``(B, D, h, w)`` -> ``(B, 1, h, w)``.

    >>> probability, disparities = torch.tensor([0.25, 0.75]).view(1, 2, 1, 1), torch.tensor([2.0, 6.0]).view(1, 2, 1, 1)
    >>> expected_disparity(probability, disparities).item()
    5.0
    """
    return torch.sum(probability * disparities, dim=1, keepdim=True)


def disparity_std(probability: torch.Tensor, disparities: torch.Tensor, mean: torch.Tensor) -> torch.Tensor:
    """Standard deviation of the disparity distribution, ``(B, 1, h, w)``: the stage's uncertainty.

    >>> disparity_std(torch.tensor([0.5, 0.5]).view(1, 2, 1, 1), torch.tensor([2.0, 6.0]).view(1, 2, 1, 1),
    ...               torch.tensor(4.0)).item()
    2.0
    """
    return torch.sum(probability * (disparities - mean) ** 2, dim=1, keepdim=True).sqrt()


def disparity_moments(probability: torch.Tensor, disparities: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Mean and standard deviation ``(B, 1, h, w)`` of ``probability`` ``(B, D, h, w)`` over
    ``disparities``; the std's gradient goes through the probabilities only, not the mean (as published)."""
    mean = expected_disparity(probability, disparities)
    return mean, disparity_std(probability, disparities, mean.detach())


def search_range(low: torch.Tensor, high: torch.Tensor, min_width: int, limit: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Widen ``[low, high]`` symmetrically to at least ``min_width`` and clamp it to ``[0, limit]``.

    >>> [float(x) for x in search_range(torch.tensor(5.0), torch.tensor(6.0), min_width=4, limit=10)]
    [3.5, 7.5]
    """
    widen = torch.clamp(min_width - high + low, min=0) / 2.0
    return torch.clamp(low - widen, min=0, max=limit), torch.clamp(high + widen, min=0, max=limit)


def whole_pixel_samples(low: torch.Tensor, high: torch.Tensor, count: int) -> torch.Tensor:
    """``count`` evenly spaced samples strictly inside ``[low, high]`` plus floor(low) and ceil(high),
    truncated to whole pixels: ``(B, 1, h, w)`` -> ``(B, count + 2, h, w)``.

    Whole pixels let the right features be gathered without interpolation (as published). The
    published truncation (``.long()``) passes no gradient, so the learned range scale and offset
    of each stage never trained; here the truncation is a straight-through estimate: the values
    are exactly the truncated ones, and the gradient is that of the untruncated samples.

    >>> whole_pixel_samples(torch.full((1, 1, 1, 1), 2.5), torch.full((1, 1, 1, 1), 4.5), 3).flatten().tolist()
    [2.0, 3.0, 3.0, 4.0, 5.0]
    """
    step = (high - low) / (count + 1)
    ranks = torch.arange(1.0, count + 1, 1, device=low.device, dtype=low.dtype).view(count, 1, 1)
    inner = low + step * ranks
    samples = torch.cat((torch.floor(low), inner, torch.ceil(high)), dim=1)
    truncated = samples.long().to(low.dtype)
    # Exact in floating point: truncated and samples differ by less than one, so their difference
    # is exact (Sterbenz) and adding it back gives the whole number itself.
    return samples + (truncated - samples).detach()


def upsample_range(values: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """Disparity map ``(B, 1, h, w)`` to the next finer stage: values x2, bilinear (corners aligned).

    >>> upsample_range(torch.tensor([[[[1.0, 3.0]]]]), (1, 3)).flatten().tolist()
    [2.0, 4.0, 6.0]
    """
    return F.interpolate(values * 2, size, mode="bilinear", align_corners=True)
