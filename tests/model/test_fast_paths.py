"""The CPU fast paths compute what the plain formulas compute: exp without its slow underflow path,
a convolution evaluated only where a bilinear downsampling reads it, pointwise 3D convolutions."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F
from torch import nn

from sdgdepth_cli.model.layers import Conv3d, conv_bilinear_downsampled
from sdgdepth_cli.model.numerics import EXP_FLOOR, flushed_exp


def test_flushed_exp_is_exp_where_float32_is_normal_and_zero_below():
    x = torch.tensor([3.0, 0.0, -1.0, -50.0, EXP_FLOOR + 0.5, EXP_FLOOR, -95.0, -1e4, float("-inf")])
    got = flushed_exp(x)
    normal = x > EXP_FLOOR
    assert torch.equal(got[normal], torch.exp(x[normal]))
    assert torch.equal(got[~normal], torch.zeros(int((~normal).sum())))
    assert bool((got[normal] >= torch.finfo(torch.float32).tiny).all())  # never subnormal


def test_flushed_exp_gradient_is_exps_where_normal():
    x = torch.tensor([-2.0, -10.0, -200.0], requires_grad=True)
    flushed_exp(x).sum().backward()
    assert torch.allclose(x.grad[:2], torch.exp(x.detach()[:2]))
    assert x.grad[2] == 0


@pytest.mark.parametrize("scale", [1, 2, 3, 4, 5, 6, 8])
@pytest.mark.parametrize("bias", [False, True])
def test_downsampled_convolution_equals_convolution_then_bilinear_resampling(scale: int, bias: bool):
    torch.manual_seed(scale)
    conv = nn.Conv2d(5, 7, 3, 1, 1, bias=bias)
    x = torch.randn(2, 5, 6 * scale, 10 * scale)
    size = (6, 10)
    expected = F.interpolate(conv(x), size, mode="bilinear", align_corners=False)
    got = conv_bilinear_downsampled(conv, x, size)
    assert got.shape == expected.shape
    assert torch.allclose(got, expected, atol=1e-5)


def test_downsampled_convolution_resamples_sizes_that_are_not_a_whole_multiple():
    torch.manual_seed(0)
    conv = nn.Conv2d(2, 3, 3, 1, 1)
    x = torch.randn(1, 2, 30, 50)
    expected = F.interpolate(conv(x), (7, 11), mode="bilinear", align_corners=False)
    assert torch.allclose(conv_bilinear_downsampled(conv, x, (7, 11)), expected, atol=1e-6)


def test_downsampled_convolution_passes_gradients_like_the_plain_formula():
    torch.manual_seed(1)
    conv = nn.Conv2d(3, 4, 3, 1, 1)
    x = torch.randn(1, 3, 16, 24)
    conv_bilinear_downsampled(conv, x, (4, 6)).square().sum().backward()
    fast = conv.weight.grad.clone()
    conv.weight.grad = None
    F.interpolate(conv(x), (4, 6), mode="bilinear", align_corners=False).square().sum().backward()
    assert torch.allclose(fast, conv.weight.grad, atol=1e-4)


@pytest.mark.parametrize("channels_last", [False, True])
@pytest.mark.parametrize("training", [False, True])
def test_pointwise_conv3d_matches_the_reference_kernel_in_either_layout(channels_last: bool, training: bool):
    torch.manual_seed(2)
    conv = Conv3d(4, 3, 1, 1, 0, bias=True).train(training)
    x = torch.randn(2, 4, 3, 5, 9)
    if channels_last:
        x = x.contiguous(memory_format=torch.channels_last_3d)
    with torch.no_grad():
        assert torch.allclose(conv(x), F.conv3d(x, conv.weight, conv.bias), atol=1e-6)


def test_a_single_channel_cost_head_matches_the_reference_kernel():
    torch.manual_seed(3)
    conv = Conv3d(8, 1, 3, 1, 1, bias=False).eval()
    x = torch.randn(1, 8, 6, 10, 14)
    with torch.no_grad():
        assert torch.allclose(conv(x), F.conv3d(x, conv.weight, padding=1), atol=1e-5)
