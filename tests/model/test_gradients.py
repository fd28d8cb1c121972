"""Gradients: the fast CPU convolutions against PyTorch's reference ops, and every parameter the
loss should train, in every preset, receives a finite nonzero gradient (a layer that detached its
weights fails here; ``official`` at a small input, marked slow)."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from sdgdepth_cli.model import SDGDepthNet, get_preset
from sdgdepth_cli.model.aggregation import whole_pixel_samples
from sdgdepth_cli.model.layers import Conv3d, ConvTranspose3d
from sdgdepth_cli.model.outputs import Head
from sdgdepth_cli.training.losses import sdg_depth_loss

NEVER_TRAINED = ("conversion.depth_head.",)
"""Computed by the published DDC but not applied (``apply_depth_residual=False``): no gradient."""


def _compare_gradients(fast: torch.nn.Module, reference) -> None:
    torch.manual_seed(0)
    x = torch.randn(2, 4, 6, 8, 10, requires_grad=True)
    out = fast(x)
    grad_out = torch.randn_like(out)
    gx, gw = torch.autograd.grad(out, (x, fast.weight), grad_out)
    x_ref = x.detach().clone().requires_grad_(True)
    weight = fast.weight.detach().clone().requires_grad_(True)
    out_ref = reference(x_ref, weight)
    gx_ref, gw_ref = torch.autograd.grad(out_ref, (x_ref, weight), grad_out)
    torch.testing.assert_close(out, out_ref, atol=1e-4, rtol=1e-4)
    torch.testing.assert_close(gx, gx_ref, atol=1e-4, rtol=1e-4)
    torch.testing.assert_close(gw, gw_ref, atol=1e-3, rtol=1e-4)


def test_conv3d_gradients_match_pytorch() -> None:
    conv = Conv3d(4, 5, 3, 1, 1, bias=False)
    _compare_gradients(conv, lambda x, w: F.conv3d(x, w, None, 1, 1))


def test_transposed_conv3d_gradients_match_pytorch() -> None:
    deconv = ConvTranspose3d(4, 5, 3, stride=2, padding=1, output_padding=1, bias=False)
    _compare_gradients(deconv, lambda x, w: F.conv_transpose3d(x, w, None, 2, 1, 1))


def test_whole_pixel_samples_keep_truncated_values_and_pass_gradients() -> None:
    low = torch.tensor([[[[3.7]]]], requires_grad=True)
    high = torch.tensor([[[[9.2]]]], requires_grad=True)
    samples = whole_pixel_samples(low, high, 2)
    assert samples.flatten().tolist() == [3.0, 5.0, 7.0, 10.0]
    samples.sum().backward()
    assert low.grad is not None and high.grad is not None and float(low.grad) != 0


@pytest.mark.parametrize("preset", ["lite", "guided", pytest.param("official", marks=pytest.mark.slow)])
def test_every_parameter_receives_a_finite_nonzero_gradient(preset: str) -> None:
    torch.manual_seed(0)
    network = SDGDepthNet(get_preset(preset)).train()
    if network.fusion is not None:
        # Its head starts at zero weights (the network returns the prior), so the layers before it
        # learn from the second step on; give it the small weights a first step would.
        torch.nn.init.normal_(network.fusion.weight_head.weight, std=1e-3)
    left = torch.rand(2, 3, 128, 128) * 255
    right = torch.roll(left, -8, dims=-1)
    gt = torch.full((2, 1, 128, 128), 8.0)
    hint = torch.where(torch.rand(2, 1, 128, 128) < 0.05, gt, torch.zeros_like(gt))
    fb = torch.tensor([380.0, 380.0])
    out = network(left, right, hint, fb)
    assert [h.head for h in out.heads] == list(Head)  # every supervised head, DDC's included
    sdg_depth_loss(out, gt, fb, network.config.max_disparity)["total"].backward()
    silent = [name for name, p in network.named_parameters()
              if not name.startswith(NEVER_TRAINED) and (p.grad is None or not bool(p.grad.abs().sum() > 0))]
    assert silent == []
    broken = [name for name, p in network.named_parameters() if p.grad is not None and not bool(p.grad.isfinite().all())]
    assert broken == []
