"""Nearest 2x upsampling + 3x3 convolution as one transposed convolution: the same function."""

from __future__ import annotations

import copy

import pytest
import torch
from torch import nn

from sdgdepth_cli.model import SDGDepthNet, get_preset
from sdgdepth_cli.model.predictor import inference_copy
from sdgdepth_cli.model.subpixel import fuse_nearest_upsampling, upsampled_conv_as_transposed


@pytest.mark.parametrize("shape", [(2, 5, 4, 6), (1, 5, 1, 7), (1, 5, 3, 1)], ids=["4x6", "one row", "one column"])
@pytest.mark.parametrize("bias", [True, False])
def test_the_transposed_convolution_equals_upsampling_then_convolving(shape, bias):
    torch.manual_seed(0)
    conv = nn.Conv2d(5, 3, 3, 1, 1, bias=bias)
    x = torch.randn(shape, dtype=torch.float64)
    conv = conv.double()
    with torch.no_grad():
        expected = conv(nn.functional.interpolate(x, scale_factor=2, mode="nearest"))
        got = upsampled_conv_as_transposed(conv)(x)
    assert got.shape == expected.shape
    torch.testing.assert_close(got, expected, rtol=1e-12, atol=1e-12)


def test_a_sequence_with_a_nested_convolution_is_rewritten_and_keeps_its_function():
    torch.manual_seed(1)
    block = nn.Sequential(nn.Upsample(scale_factor=2), nn.Sequential(nn.Conv2d(4, 6, 3, 1, 1), nn.Identity()),
                          nn.ReLU()).eval()
    x = torch.randn(1, 4, 5, 7)
    with torch.no_grad():
        expected = block(x)
        fused = fuse_nearest_upsampling(copy.deepcopy(block))
        got = fused(x)
    assert isinstance(fused[0], nn.Identity) and isinstance(fused[1][0], nn.ConvTranspose2d)
    torch.testing.assert_close(got, expected, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("block", [
    nn.Sequential(nn.Upsample(scale_factor=2, mode="bilinear"), nn.Conv2d(4, 4, 3, 1, 1)),
    nn.Sequential(nn.Upsample(scale_factor=3), nn.Conv2d(4, 4, 3, 1, 1)),
    nn.Sequential(nn.Upsample(scale_factor=2), nn.Conv2d(4, 4, 3, 2, 1)),
    nn.Sequential(nn.Upsample(scale_factor=2), nn.Conv2d(4, 4, 5, 1, 2)),
    nn.Sequential(nn.Upsample(scale_factor=2), nn.ReLU(), nn.Conv2d(4, 4, 3, 1, 1)),
], ids=["bilinear", "3x", "strided", "5x5", "not adjacent"])
def test_other_layers_are_left_as_they_are(block):
    before = [type(m) for m in block.modules()]
    assert [type(m) for m in fuse_nearest_upsampling(block).modules()] == before


def test_a_convolution_that_cannot_absorb_the_upsampling_is_refused():
    with pytest.raises(ValueError, match="3x3"):
        upsampled_conv_as_transposed(nn.Conv2d(2, 2, 3, 1, 0))


def test_the_inference_copy_rewrites_every_decoder_upsampling_and_leaves_the_network_alone():
    network = SDGDepthNet(get_preset("lite")).eval()
    upsamplings = sum(isinstance(m, nn.Upsample) for m in network.modules())
    assert upsamplings > 0
    copied = inference_copy(network)
    assert not any(isinstance(m, nn.Upsample) for m in copied.modules())
    transposed = sum(isinstance(m, nn.ConvTranspose2d) for m in copied.modules())
    assert transposed == sum(isinstance(m, nn.ConvTranspose2d) for m in network.modules()) + upsamplings
    assert sum(isinstance(m, nn.Upsample) for m in network.modules()) == upsamplings
