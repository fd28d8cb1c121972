"""Nearest 2x upsampling followed by a 3x3 convolution, rewritten as one transposed convolution.

After ``nn.Upsample(scale_factor=2)`` (nearest) every 3x3 window of the upsampled map covers only
2x2 pixels of the input, and each kernel row (column) that lands on the same input pixel can be
summed beforehand. Along one axis, output ``2m`` reads ``x[m-1]`` with tap 0 and ``x[m]`` with taps
1 + 2; output ``2m+1`` reads ``x[m]`` with taps 0 + 1 and ``x[m+1]`` with tap 2. That is exactly a
stride-2 transposed convolution with a 4-tap kernel ``(w2, w1 + w2, w0 + w1, w0)`` and padding 1,
and it does 16 instead of 36 products per input pixel and output channel, without materialising
the upsampled map. The feature pyramids' decoders run this way in inference (``official``: 1119.1
GFLOP per 384x1280 frame against 1191.0, as ``benchmarks/bench_model.py`` counts them); the
trainable network and its checkpoints keep the published layers.
"""

from __future__ import annotations

import itertools

import torch
from torch import nn

from sdgdepth_cli.model.layers import is_same_3x3

# Row t of the 4-tap transposed kernel sums these taps of the 3-tap kernel (see the module's docstring).
_TAP_SUMS = torch.tensor([[0, 0, 1], [0, 1, 1], [1, 1, 0], [1, 0, 0]], dtype=torch.float64)


def _is_nearest_doubling(module: nn.Module) -> bool:
    return (isinstance(module, nn.Upsample) and module.mode == "nearest" and module.size is None
            and module.scale_factor in (2, 2.0, (2, 2), (2.0, 2.0)))


def upsampled_conv_as_transposed(conv: nn.Conv2d) -> nn.ConvTranspose2d:
    """The transposed convolution equal to ``conv(nearest_upsample_2x(x))`` for a 3x3 "same" ``conv``.

    The kernel is summed in float64; the sums of products then differ from the two layers' only
    in rounding.
    """
    if not is_same_3x3(conv):
        raise ValueError(f"only a 3x3, stride-1, padding-1 convolution can absorb the upsampling, got {conv}")
    weight = torch.einsum("ai,bj,oyij->oyab", _TAP_SUMS, _TAP_SUMS, conv.weight.detach().double())
    layer = nn.ConvTranspose2d(conv.in_channels, conv.out_channels, 4, stride=2, padding=1,
                               bias=conv.bias is not None, device=conv.weight.device, dtype=conv.weight.dtype)
    layer.weight = nn.Parameter(weight.transpose(0, 1).to(conv.weight.dtype).contiguous(), requires_grad=False)
    if conv.bias is not None:
        layer.bias = nn.Parameter(conv.bias.detach().clone(), requires_grad=False)
    return layer.eval()


def _first_layer(parent: nn.Module, name: str) -> tuple[nn.Module, str]:
    """``(owner, name)`` of child ``name`` of ``parent``, or of its first layer if it is an ``nn.Sequential``."""
    child = parent._modules[name]
    while isinstance(child, nn.Sequential) and len(child):
        parent, name = child, next(iter(child._modules))
        child = parent._modules[name]
    return parent, name


def fuse_nearest_upsampling(network: nn.Module) -> nn.Module:
    """Replace, in place, each ``nn.Upsample(scale_factor=2)`` that is followed in an ``nn.Sequential``
    by a 3x3 "same" convolution (directly, or as the first layer of a nested ``nn.Sequential``) with
    an identity, and that convolution with :func:`upsampled_conv_as_transposed`. For inference
    copies only (the new layers are not trainable). Returns ``network``."""
    for module in list(network.modules()):
        if not isinstance(module, nn.Sequential):
            continue
        for up_name, next_name in itertools.pairwise(list(module._modules)):
            if not _is_nearest_doubling(module._modules[up_name]):
                continue
            owner, conv_name = _first_layer(module, next_name)
            conv = owner._modules[conv_name]
            if is_same_3x3(conv):
                setattr(owner, conv_name, upsampled_conv_as_transposed(conv))
                setattr(module, up_name, nn.Identity())
    return network
