"""The fast CPU convolutions agree with PyTorch's own kernels, forwards and backwards."""

from __future__ import annotations

import pytest
import torch
from torch import nn

from sdgdepth_cli.model.layers import Conv3d, ConvTranspose3d, inference_layout


def test_conv3d_matches_the_reference_kernel():
    torch.manual_seed(0)
    fast = Conv3d(6, 5, 3, 2, 1, bias=False)
    x = torch.randn(1, 6, 4, 6, 40, requires_grad=True)
    expected = nn.functional.conv3d(x, fast.weight, None, 2, 1)
    got = fast(x)
    assert torch.allclose(got, expected, atol=1e-5)
    got.sum().backward()
    assert x.grad is not None and x.grad.shape == x.shape


@pytest.mark.parametrize("autograd", [True, False], ids=["by parity", "onednn transposed"])
def test_transposed_conv3d_matches_the_reference_kernel(autograd):
    torch.manual_seed(1)
    fast = ConvTranspose3d(8, 4, 3, stride=2, padding=1, output_padding=1, bias=True)
    x = torch.randn(2, 8, 3, 5, 7)
    with torch.no_grad():
        expected = nn.ConvTranspose3d.forward(fast, x)
    with torch.set_grad_enabled(autograd):
        got = fast(x)
    assert got.shape == expected.shape == (2, 4, 6, 10, 14)
    assert torch.allclose(got, expected, atol=1e-5)
    # inference hands on oneDNN's channels-last result; the parity path writes a contiguous one
    assert got.is_contiguous() == autograd and got.is_contiguous(memory_format=torch.channels_last_3d) != autograd


def test_other_configurations_fall_back_to_pytorch_with_autograd_and_take_onednn_without():
    odd = ConvTranspose3d(4, 6, 4, stride=2, padding=1, groups=2, bias=True)
    x = torch.randn(1, 4, 3, 3, 3)
    assert torch.equal(odd(x), nn.ConvTranspose3d.forward(odd, x))
    with torch.no_grad():
        expected = nn.ConvTranspose3d.forward(odd, x)
        got = odd(x)
    assert got.shape == expected.shape and torch.allclose(got, expected, atol=1e-5)
    assert got.is_contiguous(memory_format=torch.channels_last_3d) and not got.is_contiguous()


@pytest.mark.parametrize("shape, layout", [((1, 1, 8, 12), torch.channels_last), ((2, 1, 3, 8, 12), torch.channels_last_3d)])
def test_a_one_channel_map_gets_channels_last_strides_that_a_convolution_hands_on(shape, layout):
    x = torch.randn(shape)
    assert x.is_contiguous(memory_format=layout)  # ambiguous: both layouts claim it
    laid_out = inference_layout(x, training=False, memory_format=layout)
    assert torch.equal(laid_out, x) and laid_out.stride(1) == 1
    conv = (nn.Conv2d if x.ndim == 4 else nn.Conv3d)(1, 4, 3, 1, 1)
    with torch.no_grad():
        out = conv(laid_out)
    assert out.is_contiguous(memory_format=layout) and not out.is_contiguous()
    assert inference_layout(x, training=True, memory_format=layout) is x


@pytest.mark.parametrize("kernel, padding, bias", [(3, 1, False), (3, 0, True), ((1, 3, 3), (0, 1, 1), False), (5, 2, True)])
def test_a_one_channel_convolution_by_depth_planes_matches_the_reference_kernel(kernel, padding, bias):
    torch.manual_seed(2)
    layer = Conv3d(6, 1, kernel, 1, padding, bias=bias)
    x = torch.randn(2, 6, 7, 5, 9).contiguous(memory_format=torch.channels_last_3d)
    with torch.no_grad():
        assert layer._by_depth_planes(x)
        got = layer(x)
        expected = nn.functional.conv3d(x.contiguous(), layer.weight, layer.bias, 1, padding)
    assert got.shape == expected.shape
    torch.testing.assert_close(got, expected, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("kernel, padding", [(1, 0), (3, 1)])
@pytest.mark.parametrize("relu", [True, False])
def test_a_convolution_added_into_a_volume_in_one_call_matches_adding_its_output(kernel, padding, relu):
    torch.manual_seed(0)
    conv = Conv3d(8, 8, kernel, 1, padding, bias=True).eval()
    x = torch.randn(1, 8, 5, 6, 7).contiguous(memory_format=torch.channels_last_3d)
    into = torch.randn(1, 8, 5, 6, 7).contiguous(memory_format=torch.channels_last_3d)
    expected = into + nn.functional.conv3d(x, conv.weight, conv.bias, padding=padding)
    expected = torch.relu(expected) if relu else expected
    with torch.no_grad():
        target = into.clone()
        out = conv.add_into(target, x, relu)
    assert out.data_ptr() == target.data_ptr()  # written in place
    torch.testing.assert_close(out, expected, rtol=1e-5, atol=1e-5)
    assert (out < 0).any() != relu


def test_a_convolution_added_into_a_volume_keeps_autograd():
    conv = Conv3d(4, 4, 1, 1, 0, bias=True)
    x = torch.randn(1, 4, 3, 4, 5, requires_grad=True)
    out = conv.add_into(torch.zeros(1, 4, 3, 4, 5), x, relu=True)
    out.sum().backward()
    assert x.grad is not None and conv.weight.grad is not None
