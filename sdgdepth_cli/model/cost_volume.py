"""Cost volumes: full-range volumes at coarse scales, and volumes over per-pixel disparity samples.

Group-wise correlation (mean product of feature channels within each group) plus concatenation of
left and right features, as in GwcNet/CFNet. Right features are warped by whole-pixel
disparities; positions left of the image border contribute zeros.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from sdgdepth_cli.model.tracing import exporting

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
    if exporting():
        return _stacked_full_range_volumes(left_gwc, right_gwc, left_cat, right_cat, context, max_disparity, groups)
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


def _stacked_full_range_volumes(left_gwc: torch.Tensor, right_gwc: torch.Tensor, left_cat: torch.Tensor,
                                right_cat: torch.Tensor, context: torch.Tensor, max_disparity: int,
                                groups: int) -> torch.Tensor:
    """:func:`full_range_volumes` as a stack of one slab per disparity: no writes into a volume, which
    an exported graph holds as a scatter of the whole volume per write (each a pass over it)."""
    w = left_gwc.shape[-1]
    moved = lambda x, d: F.pad(x[..., : w - d], (d, 0)) if d < w else torch.zeros_like(x)  # noqa: E731  (x -> x + d)
    kept = lambda x, d: F.pad(x[..., d:], (d, 0)) if d < w else torch.zeros_like(x)  # noqa: E731  (zeros at x < d)
    disparities = range(max_disparity)
    correlation = torch.stack([group_correlation(left_gwc, moved(right_gwc, d), groups) for d in disparities], 2)
    left_features = torch.stack([kept(left_cat, d) for d in disparities], 2)
    right_features = torch.stack([moved(right_cat, d) for d in disparities], 2)
    repeated = context.unsqueeze(2).expand(-1, -1, max_disparity, -1, -1)
    return torch.cat((correlation, left_features, right_features, repeated), dim=1)


def _source_columns(disparity: torch.Tensor, width: int) -> tuple[torch.Tensor, torch.Tensor]:
    """For a whole-pixel disparity map ``(B, h, w)``: the right column ``x - d`` clamped into the
    image as an index ``(B, 1, h, w)``, and a mask ``(B, 1, h, w)``, true where it lies inside."""
    source = torch.arange(width, device=disparity.device, dtype=disparity.dtype) - disparity
    index = source.clamp(0, width - 1).long().unsqueeze(1)
    inside = ((source >= 0) & (source <= width - 1)).unsqueeze(1)
    return index, inside


def shift_right_features(right: torch.Tensor, disparity: torch.Tensor) -> torch.Tensor:
    """Right features at ``x - d`` for a whole-pixel disparity map ``(B, h, w)``: ``(B, C, h, w)``.

    Positions that fall left of the image are zero.

    >>> row = torch.tensor([10.0, 20.0, 30.0, 40.0]).view(1, 1, 1, 4)
    >>> shift_right_features(row, torch.tensor([[[0.0, 1.0, 1.0, 5.0]]])).flatten().tolist()
    [10.0, 10.0, 20.0, 0.0]
    """
    index, inside = _source_columns(disparity, right.shape[-1])
    return torch.gather(right, 3, index.expand_as(right)) * inside.to(right.dtype)


def sampled_volume(left_gwc: torch.Tensor, right_gwc: torch.Tensor, left_cat: torch.Tensor,
                   right_cat: torch.Tensor, context: torch.Tensor, samples: torch.Tensor, groups: int,
                   memory_format: torch.memory_format = INFERENCE_LAYOUT) -> torch.Tensor:
    """Correlation, concatenation, the sample values and the context, over per-pixel samples.

    ``samples``: whole-pixel disparities ``(B, S, h, w)``. Returns
    ``(B, groups + 2 * C_cat + 1 + Cx, S, h, w)``; the left features are not masked. Built one
    sample at a time so that no ``(B, C, S, h, w)`` copy of the warped correlation features is held;
    without autograd (inference) by :class:`_SampleWriter`, in fewer passes over memory.
    """
    if exporting():
        return _stacked_sampled_volume(left_gwc, right_gwc, left_cat, right_cat, context, samples, groups)
    b, s, h, w = samples.shape
    c = left_cat.shape[1]
    volume = torch.empty(b, groups + 2 * c + 1 + context.shape[1], s, h, w, dtype=left_gwc.dtype,
                         device=left_gwc.device, memory_format=memory_format)
    plain = torch.is_grad_enabled() or left_gwc.dtype == torch.float16
    fill = _fill_sample if plain else _SampleWriter(left_gwc, right_cat, groups)
    for k in range(s):
        fill(volume, k, left_gwc, right_gwc, right_cat, samples[:, k], groups)
    volume[:, groups : groups + c] = left_cat.unsqueeze(2)
    volume[:, groups + 2 * c] = samples
    volume[:, groups + 2 * c + 1 :] = context.unsqueeze(2)
    return volume


def _stacked_sampled_volume(left_gwc: torch.Tensor, right_gwc: torch.Tensor, left_cat: torch.Tensor,
                            right_cat: torch.Tensor, context: torch.Tensor, samples: torch.Tensor,
                            groups: int) -> torch.Tensor:
    """:func:`sampled_volume` as a stack of one slab per sample, for an export (see
    :func:`_stacked_full_range_volumes`)."""
    s = samples.shape[1]
    correlation = torch.stack([group_correlation(left_gwc, shift_right_features(right_gwc, samples[:, k]), groups)
                               for k in range(s)], 2)
    right_features = torch.stack([shift_right_features(right_cat, samples[:, k]) for k in range(s)], 2)
    repeat = lambda x: x.unsqueeze(2).expand(-1, -1, s, -1, -1)  # noqa: E731
    return torch.cat((correlation, repeat(left_cat), right_features, samples.unsqueeze(1), repeat(context)), dim=1)


def _fill_sample(volume: torch.Tensor, k: int, left_gwc: torch.Tensor, right_gwc: torch.Tensor,
                 right_cat: torch.Tensor, disparity: torch.Tensor, groups: int) -> None:
    """Sample ``k``'s correlation and right features into ``volume`` (differentiable; fp16 safe)."""
    c = right_cat.shape[1]
    volume[:, :groups, k] = group_correlation(left_gwc, shift_right_features(right_gwc, disparity), groups)
    volume[:, groups + c : groups + 2 * c, k] = shift_right_features(right_cat, disparity)


class _SampleWriter:
    """:func:`_fill_sample` without autograd, in fewer passes over memory.

    The shifted features go into buffers reused for every sample (a fresh 40 MB tensor costs its
    page faults each time), the products are taken in place, and the out-of-image mask is applied
    to the group means on their way into the volume instead of to every feature channel. A factor
    of 1 or 0 commutes with the mean, so the cells are bit for bit those of :func:`_fill_sample`
    (not for fp16, whose products :func:`group_correlation` takes in fp32).
    """

    def __init__(self, left_gwc: torch.Tensor, right_cat: torch.Tensor, groups: int) -> None:
        b, _, h, w = left_gwc.shape
        self.shifted_gwc = torch.empty_like(left_gwc, memory_format=torch.contiguous_format)
        self.shifted_cat = torch.empty_like(right_cat, memory_format=torch.contiguous_format)
        self.means = torch.empty(b, groups, h, w, dtype=left_gwc.dtype, device=left_gwc.device)

    def __call__(self, volume: torch.Tensor, k: int, left_gwc: torch.Tensor, right_gwc: torch.Tensor,
                 right_cat: torch.Tensor, disparity: torch.Tensor, groups: int) -> None:
        b, c, h, w = left_gwc.shape
        c_cat = right_cat.shape[1]
        index, inside = _source_columns(disparity, w)
        inside = inside.to(volume.dtype)
        torch.gather(right_gwc, 3, index.expand(b, c, h, w), out=self.shifted_gwc)
        products = self.shifted_gwc.mul_(left_gwc).view(b, groups, c // groups, h, w)
        torch.mean(products, dim=2, out=self.means)
        torch.mul(self.means, inside, out=volume[:, :groups, k])
        torch.gather(right_cat, 3, index.expand(b, c_cat, h, w), out=self.shifted_cat)
        torch.mul(self.shifted_cat, inside, out=volume[:, groups + c_cat : groups + 2 * c_cat, k])
