"""Batch norm folded into the convolution before it: the inference network, built once at load.

In eval mode a batch norm is a fixed per-channel affine map ``y = s * x + t`` with
``s = gamma / sqrt(running_var + eps)`` and ``t = beta - running_mean * s``. Applied right after a
convolution it can be absorbed into that convolution's weights (``s * W``) and bias (``s * b + t``),
which saves one pass over every activation. The folded network is a separate copy: the trainable
network, its ``state_dict()`` and its checkpoints keep their batch norms.

A norm folds into the convolution that feeds it when they are neighbours in an ``nn.Sequential``,
or when a module names the pair in ``CONV_NORM_PAIRS`` (dotted paths relative to the module; a
per-channel linear resampling such as bilinear interpolation may sit between them, since it
commutes with a per-channel affine map whose weights sum to one).
"""

from __future__ import annotations

import copy
import itertools
from collections.abc import Iterator

import torch
from torch import nn
from torch.nn.modules.batchnorm import _BatchNorm

_CONVOLUTIONS = (nn.Conv2d, nn.Conv3d, nn.ConvTranspose2d, nn.ConvTranspose3d)


def conv_norm_pairs(network: nn.Module) -> Iterator[tuple[str, str]]:
    """Dotted paths ``(convolution, batch norm)`` of every foldable pair in ``network``."""
    for path, module in network.named_modules():
        prefix = f"{path}." if path else ""
        if isinstance(module, nn.Sequential):
            for (conv_name, conv), (norm_name, norm) in itertools.pairwise(module.named_children()):
                if isinstance(conv, _CONVOLUTIONS) and isinstance(norm, _BatchNorm):
                    yield prefix + conv_name, prefix + norm_name
        for conv_name, norm_name in getattr(type(module), "CONV_NORM_PAIRS", ()):
            yield prefix + conv_name, prefix + norm_name


def _fold(conv: nn.Module, norm: _BatchNorm) -> None:
    """Give ``conv`` new weight and bias tensors that include ``norm`` (computed in float64)."""
    if norm.running_mean is None or norm.running_var is None:
        raise ValueError("a batch norm without running statistics cannot be folded")
    if isinstance(conv, (nn.ConvTranspose2d, nn.ConvTranspose3d)) and conv.groups != 1:
        raise ValueError("grouped transposed convolutions are not folded")
    var, mean = norm.running_var.double(), norm.running_mean.double()
    gamma = norm.weight.double() if norm.weight is not None else torch.ones_like(var)
    beta = norm.bias.double() if norm.bias is not None else torch.zeros_like(var)
    scale = gamma / torch.sqrt(var + norm.eps)
    out_dim = 1 if isinstance(conv, (nn.ConvTranspose2d, nn.ConvTranspose3d)) else 0
    shape = [1] * conv.weight.ndim
    shape[out_dim] = -1
    bias = conv.bias.double() if conv.bias is not None else torch.zeros_like(var)
    dtype = conv.weight.dtype
    conv.weight = nn.Parameter((conv.weight.double() * scale.view(shape)).to(dtype), requires_grad=False)
    conv.bias = nn.Parameter((bias * scale + beta - mean * scale).to(dtype), requires_grad=False)


def fold_batch_norm(network: nn.Module) -> nn.Module:
    """An eval-mode copy of ``network`` with every batch norm folded into its convolution.

    The copy shares every tensor it does not change with ``network`` (which is left as it was) and
    is meant for inference only. Raises ``ValueError`` naming any batch norm left unfolded.
    """
    memo = {id(t): t for t in itertools.chain(network.parameters(), network.buffers())}
    folded = copy.deepcopy(network, memo).eval()
    pairs = list(conv_norm_pairs(folded))
    for conv_path, norm_path in pairs:
        _fold(folded.get_submodule(conv_path), folded.get_submodule(norm_path))
    for norm_path in dict.fromkeys(norm for _, norm in pairs):
        parent, _, name = norm_path.rpartition(".")
        setattr(folded.get_submodule(parent), name, nn.Identity())
    left = [path for path, module in folded.named_modules() if isinstance(module, _BatchNorm)]
    if left:
        raise ValueError(f"{len(left)} batch norm(s) follow no known convolution: {', '.join(left[:3])}")
    return folded


def weights_signature(network: nn.Module) -> tuple[tuple[int, int], ...]:
    """Identity and version counter of every parameter and buffer: changes when any is replaced
    or modified in place (``load_state_dict``, an optimiser step), so a folded copy can be redone."""
    return tuple((id(t), t._version) for t in itertools.chain(network.parameters(), network.buffers()))
