"""The fast CPU convolutions agree with PyTorch's own kernels, forwards and backwards."""

from __future__ import annotations

import pytest
import torch
from torch import nn

from sdgdepth_cli.model.layers import Conv3d, ConvTranspose3d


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
