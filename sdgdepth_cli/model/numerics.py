"""Elementwise functions the model needs with a CPU cost that does not depend on their arguments."""

from __future__ import annotations

import torch

from sdgdepth_cli.model.tracing import exporting

EXP_FLOOR = -87.0
"""``exp(-87) = 1.6e-38``, just above float32's smallest normal number (1.18e-38)."""


def flushed_exp(x: torch.Tensor) -> torch.Tensor:
    """``exp(x)``, with the results that float32 cannot hold as normal numbers (``x <= -87``) set to 0.

    torch's vectorised CPU ``exp`` leaves its fast path for arguments below about -87, many times
    slower per element on AVX-512 CPUs (denormal flushing does not help).
    Gaussian weights of far-off disparities and colours land there in most cells, and subnormal
    results would slow every product after them. Values are ``exp``'s wherever it is normal.

    >>> flushed_exp(torch.tensor([0.0, -1.0, -90.0, -1e4])).tolist()[::2]
    [1.0, 0.0]
    """
    return torch.where(x > EXP_FLOOR, torch.exp(x.clamp(min=EXP_FLOOR)), torch.zeros((), dtype=x.dtype, device=x.device))


def channel_softmax(x: torch.Tensor) -> torch.Tensor:
    """``softmax`` over dim 1 of ``(B, C, H, W)``; exported as elementwise operations over the few
    channels, since onnxruntime's Softmax over a dimension other than the last moves the whole map
    twice.

    >>> channel_softmax(torch.zeros(1, 2, 1, 1)).flatten().tolist()
    [0.5, 0.5]
    """
    if not exporting():
        return torch.softmax(x, dim=1)
    shifted = torch.exp(x - x.amax(dim=1, keepdim=True))
    return shifted / shifted.sum(dim=1, keepdim=True)
