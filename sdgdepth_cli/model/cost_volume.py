"""Cost volumes: full-range volumes at coarse scales, and volumes over per-pixel disparity samples.

Group-wise correlation (mean product of feature channels within each group) plus concatenation of
left and right features, as in GwcNet/CFNet. Right features are warped by whole-pixel
disparities; positions left of the image border contribute zeros.
"""

from __future__ import annotations

import torch


def group_correlation(left: torch.Tensor, right: torch.Tensor, groups: int) -> torch.Tensor:
    """Mean of ``left * right`` over the channels of each group: ``(B, C, ...)`` -> ``(B, G, ...)``."""
    b, c = left.shape[:2]
    if c % groups:
        raise ValueError(f"{c} feature channels cannot be split into {groups} groups")
    return (left * right).view(b, groups, c // groups, *left.shape[2:]).mean(dim=2)


def full_range_volumes(left_gwc: torch.Tensor, right_gwc: torch.Tensor, left_cat: torch.Tensor,
                       right_cat: torch.Tensor, max_disparity: int, groups: int) -> torch.Tensor:
    """Correlation and concatenation volume over disparities ``0 .. max_disparity - 1``.

    Features ``(B, C, h, w)``; returns ``(B, groups + 2 * C_cat, D, h, w)``. Cells with ``x < d``
    (no right pixel) are zero in every channel.
    """
    b, _, h, w = left_gwc.shape
    c = left_cat.shape[1]
    volume = left_gwc.new_zeros(b, groups + 2 * c, max_disparity, h, w)
    for d in range(max_disparity):
        volume[:, :groups, d, :, d:] = group_correlation(left_gwc[..., d:], right_gwc[..., : w - d], groups)
        volume[:, groups : groups + c, d, :, d:] = left_cat[..., d:]
        volume[:, groups + c :, d, :, d:] = right_cat[..., : w - d]
    return volume


def shift_right_features(right: torch.Tensor, disparity: torch.Tensor) -> torch.Tensor:
    """Right features at ``x - d`` for a whole-pixel disparity map ``(B, h, w)``: ``(B, C, h, w)``.

    Positions that fall left of the image are zero.
    """
    b, c, h, w = right.shape
    source = torch.arange(w, device=right.device, dtype=disparity.dtype) - disparity  # (B, h, w)
    index = source.clamp(0, w - 1).long().unsqueeze(1).expand(b, c, h, w)
    inside = ((source >= 0) & (source <= w - 1)).unsqueeze(1).to(right.dtype)
    return torch.gather(right, 3, index) * inside


def sampled_volume(left_gwc: torch.Tensor, right_gwc: torch.Tensor, left_cat: torch.Tensor,
                   right_cat: torch.Tensor, samples: torch.Tensor, groups: int) -> torch.Tensor:
    """Correlation, concatenation and the sample values themselves, over per-pixel samples.

    ``samples``: whole-pixel disparities ``(B, S, h, w)``. Returns
    ``(B, groups + 2 * C_cat + 1, S, h, w)``; the left features are not masked. Built one sample
    at a time so that no ``(B, C, S, h, w)`` copy of the warped correlation features is held.
    """
    b, s, h, w = samples.shape
    c = left_cat.shape[1]
    volume = left_gwc.new_empty(b, groups + 2 * c + 1, s, h, w)
    for k in range(s):
        disparity = samples[:, k]
        volume[:, :groups, k] = group_correlation(left_gwc, shift_right_features(right_gwc, disparity), groups)
        volume[:, groups + c : groups + 2 * c, k] = shift_right_features(right_cat, disparity)
    volume[:, groups : groups + c] = left_cat.unsqueeze(2)
    volume[:, -1] = samples
    return volume
