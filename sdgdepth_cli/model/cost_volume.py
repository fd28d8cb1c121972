"""Cost volumes: full-range volumes at coarse scales, and volumes over per-pixel disparity samples.

Group-wise correlation (mean product of feature channels within each group) plus concatenation of
left and right features, as in GwcNet/CFNet. Right features are warped by whole-pixel
disparities; positions left of the image border contribute zeros.
"""

from __future__ import annotations

import torch

INFERENCE_LAYOUT = torch.channels_last_3d
"""Volumes for inference are built channels-last, where oneDNN's 3D convolutions run fastest
(training keeps the default layout, see :func:`sdgdepth_cli.model.layers.inference_layout`)."""


def group_correlation(left: torch.Tensor, right: torch.Tensor, groups: int) -> torch.Tensor:
    """Mean of ``left * right`` over the channels of each group: ``(B, C, ...)`` -> ``(B, G, ...)``.

    fp16 features are multiplied in fp32 (their products overflow fp16 long before the mean does)
    and the mean is returned in fp16; other dtypes (bf16 has fp32's range) stay as they are.

    >>> left, right = torch.tensor([1.0, 2.0, 3.0, 4.0]).view(1, 4), torch.tensor([1.0, 1.0, 2.0, 2.0]).view(1, 4)
    >>> group_correlation(left, right, 2).tolist()  # (1 + 2) / 2, (6 + 8) / 2
    [[1.5, 7.0]]
    """
    b, c = left.shape[:2]
    if c % groups:
        raise ValueError(f"{c} feature channels cannot be split into {groups} groups")
    if left.dtype == torch.float16:
        return group_correlation(left.float(), right.float(), groups).half()
    return (left * right).view(b, groups, c // groups, *left.shape[2:]).mean(dim=2)


def full_range_volumes(left_gwc: torch.Tensor, right_gwc: torch.Tensor, left_cat: torch.Tensor,
                       right_cat: torch.Tensor, context: torch.Tensor, max_disparity: int, groups: int,
                       memory_format: torch.memory_format = INFERENCE_LAYOUT) -> torch.Tensor:
    """Correlation, concatenation and context volume over disparities ``0 .. max_disparity - 1``.

    Features ``(B, C, h, w)``; ``context`` ``(B, Cx, h, w)`` is repeated at every disparity. Returns
    ``(B, groups + 2 * C_cat + Cx, D, h, w)``. Correlation and concatenation cells with ``x < d``
    (no right pixel) are zero.
    """
    b, _, h, w = left_gwc.shape
    c = left_cat.shape[1]
    volume = torch.empty(b, groups + 2 * c + context.shape[1], max_disparity, h, w, dtype=left_gwc.dtype,
                         device=left_gwc.device, memory_format=memory_format).zero_()
    for d in range(min(max_disparity, w)):  # wider disparities see no right pixel at all
        volume[:, :groups, d, :, d:] = group_correlation(left_gwc[..., d:], right_gwc[..., : w - d], groups)
        volume[:, groups : groups + c, d, :, d:] = left_cat[..., d:]
        volume[:, groups + c : groups + 2 * c, d, :, d:] = right_cat[..., : w - d]
    volume[:, groups + 2 * c :] = context.unsqueeze(2)
    return volume


def shift_right_features(right: torch.Tensor, disparity: torch.Tensor) -> torch.Tensor:
    """Right features at ``x - d`` for a whole-pixel disparity map ``(B, h, w)``: ``(B, C, h, w)``.

    Positions that fall left of the image are zero.

    >>> row = torch.tensor([10.0, 20.0, 30.0, 40.0]).view(1, 1, 1, 4)
    >>> shift_right_features(row, torch.tensor([[[0.0, 1.0, 1.0, 5.0]]])).flatten().tolist()
    [10.0, 10.0, 20.0, 0.0]
    """
    b, c, h, w = right.shape
    source = torch.arange(w, device=right.device, dtype=disparity.dtype) - disparity  # (B, h, w)
    index = source.clamp(0, w - 1).long().unsqueeze(1).expand(b, c, h, w)
    inside = ((source >= 0) & (source <= w - 1)).unsqueeze(1).to(right.dtype)
    return torch.gather(right, 3, index) * inside


def sampled_volume(left_gwc: torch.Tensor, right_gwc: torch.Tensor, left_cat: torch.Tensor,
                   right_cat: torch.Tensor, context: torch.Tensor, samples: torch.Tensor, groups: int,
                   memory_format: torch.memory_format = INFERENCE_LAYOUT) -> torch.Tensor:
    """Correlation, concatenation, the sample values and the context, over per-pixel samples.

    ``samples``: whole-pixel disparities ``(B, S, h, w)``. Returns
    ``(B, groups + 2 * C_cat + 1 + Cx, S, h, w)``; the left features are not masked. Built one
    sample at a time so that no ``(B, C, S, h, w)`` copy of the warped correlation features is held.
    """
    b, s, h, w = samples.shape
    c = left_cat.shape[1]
    volume = torch.empty(b, groups + 2 * c + 1 + context.shape[1], s, h, w, dtype=left_gwc.dtype,
                         device=left_gwc.device, memory_format=memory_format)
    for k in range(s):
        disparity = samples[:, k]
        volume[:, :groups, k] = group_correlation(left_gwc, shift_right_features(right_gwc, disparity), groups)
        volume[:, groups + c : groups + 2 * c, k] = shift_right_features(right_cat, disparity)
    volume[:, groups : groups + c] = left_cat.unsqueeze(2)
    volume[:, groups + 2 * c] = samples
    volume[:, groups + 2 * c + 1 :] = context.unsqueeze(2)
    return volume
