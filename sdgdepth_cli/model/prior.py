"""A dense prior from sparse hints: joint bilateral interpolation guided by the left image.

Each pixel p takes the weighted mean of the hints h_q within ``radius`` px, with weights
``exp(-|p - q|^2 / 2 s^2) * exp(-|Lab(p) - Lab(q)|^2 / 2 c^2)`` (a spatial Gaussian times a
CIELAB colour Gaussian of the left image: Kopf et al., "Joint Bilateral Upsampling", SIGGRAPH
2007). With a stereo check (``PriorConfig.photometric_scale``) each weight also has a factor
``exp(-|Lab_left(p) - Lab_right(p - d_q)|_1 / scale)``: the hint counts where its disparity d_q
explains the right image at p, which tells apart two surfaces of one colour. Pixels with no hint
in reach are filled from coarser levels of a normalised pyramid (push-pull), so the prior is
dense wherever the image has a hint at all.

Written in torch rather than taken from OpenCV (whose joint bilateral filter averages a dense
image and cannot skip empty pixels): the network computes it on its own device, inside a
batch, and the classical baselines of :mod:`sdgdepth_cli.methods.classical` (image-guided without the
check, stereo-guided with it) are this same function.
"""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor
from contextlib import nullcontext
from typing import NamedTuple

import torch
import torch.nn.functional as F

from sdgdepth_cli.model.config import PriorConfig
from sdgdepth_cli.model.numerics import flushed_exp
from sdgdepth_cli.model.tracing import exporting

_SRGB_TO_XYZ = (
    (0.412453, 0.357580, 0.180423),
    (0.212671, 0.715160, 0.072169),
    (0.019334, 0.119193, 0.950227),
)
_D65_WHITE = (0.950456, 1.0, 1.088754)
_HINTS_PER_CHUNK = 4096
_MIN_WEIGHT = 1e-20
"""Summed weights below this count as no hint reached (exp underflow of distant colours)."""


def rgb_to_lab(rgb: torch.Tensor) -> torch.Tensor:
    """``(B, 3, H, W)`` sRGB in 0..255 -> CIELAB (D65), L in 0..100; OpenCV's float formula.

    >>> lab = rgb_to_lab(torch.full((1, 3, 1, 1), 255.0))
    >>> [round(float(v), 2) for v in lab.flatten()]
    [100.0, 0.0, 0.0]
    """
    x = (rgb / 255.0).clamp(0, 1)
    linear = torch.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4)
    matrix = torch.tensor(_SRGB_TO_XYZ, dtype=rgb.dtype, device=rgb.device)
    xyz = torch.einsum("ij,bjhw->bihw", matrix, linear)
    xyz = xyz / torch.tensor(_D65_WHITE, dtype=rgb.dtype, device=rgb.device).view(1, 3, 1, 1)
    f = torch.where(xyz > 0.008856, xyz.clamp(min=1e-12) ** (1 / 3), 7.787 * xyz + 16 / 116)
    light = torch.where(xyz[:, 1:2] > 0.008856, 116 * f[:, 1:2] - 16, 903.3 * xyz[:, 1:2])
    return torch.cat((light, 500 * (f[:, 0:1] - f[:, 1:2]), 200 * (f[:, 1:2] - f[:, 2:3])), dim=1)


def push_pull_fill(values: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """Fill pixels whose ``weights`` are 0 from ever coarser 2x2-averaged levels of
    ``values * weights`` / ``weights``; values ``(B, C, H, W)``, weights ``(B, 1, H, W)``."""
    if min(values.shape[-2:]) < 2 or (not exporting() and bool((weights > 0).all())):
        return values
    coarse_num = F.avg_pool2d(values * weights, 2, ceil_mode=True)
    coarse_den = F.avg_pool2d(weights, 2, ceil_mode=True)
    coarse = torch.where(coarse_den > 0, coarse_num / coarse_den.clamp(min=1e-12), torch.zeros_like(coarse_num))
    coarse = push_pull_fill(coarse, coarse_den)
    up = F.interpolate(coarse, scale_factor=2, mode="nearest")[..., : values.shape[-2], : values.shape[-1]]
    return torch.where(weights > 0, values, up)


class _StereoCheck(NamedTuple):
    """What the photometric check of each hint's window reads (see ``PriorConfig.photometric_scale``)."""

    right_planes: torch.Tensor
    """``(3, P')`` Lab of the right image, padded (wider than the left image's planes) and flattened."""
    starts: torch.Tensor
    """``(N,)`` flat position in ``right_planes`` of the whole pixel left of each hint's ``q - d_q``."""
    fractions: torch.Tensor
    """``(N,)`` how far past that pixel ``q - d_q`` lies (0..1)."""
    offsets: torch.Tensor
    """``(K,)`` the window's flat offsets in ``right_planes``."""
    inverse_scale: float


def _stereo_check(right: torch.Tensor, hint_disparity: torch.Tensor, hints: tuple[torch.Tensor, torch.Tensor, torch.Tensor],
                  window: tuple[torch.Tensor, torch.Tensor], radius: int, scale: float) -> _StereoCheck:
    """The right image's planes and each hint's shifted window: a hint's disparity d_q is one shift
    for its whole window, so pixel p of it reads the right image at ``p - d_q`` with one fraction.
    The planes are padded on the left by the largest shift that reads the image, so no read leaves its row."""
    batch, ys, xs = hints
    dy, dx = window
    b, _, h, w = right.shape
    # A window shifted by more than w + radius + 1 reads only the padding left of column 0, as one
    # shifted by exactly that does: clamped so, the padding needs no size read from the hints (an
    # export holds no data-dependent size).
    disparities = hint_disparity.float()[batch, 0, ys, xs].clamp(max=w + radius + 1)
    margin = w + 2 * radius + 2
    planes = F.pad(rgb_to_lab(right.float()), (margin, radius + 1, radius, radius), mode="replicate")
    row_length = w + margin + radius + 1
    shifted = xs.float() + margin - disparities  # each hint's x - d_q in the padded planes
    whole = shifted.floor()
    starts = (batch * (h + 2 * radius) + ys + radius) * row_length + whole.long()
    return _StereoCheck(planes.permute(1, 0, 2, 3).reshape(3, -1), starts, shifted - whole, dy * row_length + dx,
                        1.0 / scale)


def joint_bilateral_prior(hint: torch.Tensor, image: torch.Tensor, config: PriorConfig = PriorConfig(),
                          right: torch.Tensor | None = None,
                          hint_disparity: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """Dense prior and its support from sparse ``hint`` ``(B, C, H, W)`` (hints where channel 0
    is > 0; the other channels are further values of the same hints, averaged with the same
    weights) guided by ``image`` ``(B, 3, H, W)`` RGB 0..255. With ``config.photometric_scale``
    set, each hint's weights are also checked against the ``right`` image ``(B, 3, H, W)`` at the
    hint's disparity, ``hint_disparity`` ``(B, 1, H, W)`` [px] (read at the hints).

    Returns ``prior`` ``(B, C, H, W)`` (the hints' units; dense unless a frame has no hint at
    all, which stays 0) and ``support`` ``(B, 1, H, W)`` in 0..1: the summed weight of the hints
    reached over the summed spatial weight of the whole window (1 = every neighbour a hint of
    the same colour).

    >>> hint = torch.zeros(1, 1, 8, 8); hint[0, 0, 2, 2] = 5.0
    >>> prior, support = joint_bilateral_prior(hint, torch.zeros(1, 3, 8, 8))
    >>> float(prior.min()), float(prior.max())
    (5.0, 5.0)
    """
    if hint.ndim != 4 or image.shape != (hint.shape[0], 3, *hint.shape[-2:]):
        raise ValueError(f"hint must be (B, C, H, W) and image (B, 3, H, W) of the same size, "
                         f"got {tuple(hint.shape)} and {tuple(image.shape)}")
    if config.photometric_scale is not None and (right is None or hint_disparity is None or right.shape != image.shape):
        raise ValueError("the prior's stereo check needs a right image of the left one's shape and the hints' disparities")
    hint = hint.float()
    lab = rgb_to_lab(image.float())
    numerator, denominator = _scattered_sums(hint, lab, config, right, hint_disparity)
    spatial_total = sum(math.exp(_log_spatial(y, x, config)) for y, x in window_offsets(config.radius))
    denominator = torch.where(denominator > _MIN_WEIGHT, denominator, torch.zeros_like(denominator))
    prior = torch.where(denominator > 0, numerator / denominator.clamp(min=_MIN_WEIGHT), torch.zeros_like(numerator))
    support = denominator / spatial_total
    reached = (denominator > 0).float()
    return push_pull_fill(prior, reached).to(hint.dtype), support.clamp(max=1).to(hint.dtype)


def window_offsets(radius: int) -> list[tuple[int, int]]:
    """The window's ``(row, column)`` offsets: a disc of ``radius`` (the corners of the square carry
    weights below exp(-r^2 / 2 s^2)). Python numbers, so that an export holds them as constants."""
    return [(y, x) for y in range(-radius, radius + 1) for x in range(-radius, radius + 1) if y * y + x * x <= radius**2]


def _log_spatial(y: int, x: int, config: PriorConfig) -> float:
    """The log spatial weight of window offset ``(y, x)``."""
    return -(y * y + x * x) / (2 * config.spatial_sigma**2)


def _scattered_sums(hint: torch.Tensor, lab: torch.Tensor, config: PriorConfig, right: torch.Tensor | None,
                    hint_disparity: torch.Tensor | None) -> tuple[torch.Tensor, torch.Tensor]:
    """The weighted sums of the hints ``(B, C, H, W)`` and the summed weights ``(B, 1, H, W)``, each hint
    adding its window into them: work proportional to the hints (a few percent of the pixels)."""
    b, c, h, w = hint.shape
    r = config.radius
    hp, wp = h + 2 * r, w + 2 * r
    window = window_offsets(r)
    dy = torch.tensor([y for y, _ in window], device=hint.device)
    dx = torch.tensor([x for _, x in window], device=hint.device)
    log_spatial = torch.tensor([_log_spatial(y, x, config) for y, x in window], device=hint.device)
    # Colour planes of the padded image, flat: every hint's window then lies inside them, and its
    # pixels are the hint's flat position plus a fixed list of offsets.
    planes = F.pad(lab, (r, r, r, r), mode="replicate").permute(1, 0, 2, 3).reshape(3, b * hp * wp)
    offsets = dy * wp + dx  # (K,) flat offsets of the window's pixels
    colour_scale = -1.0 / (2 * config.colour_sigma**2)
    batch, ys, xs = torch.nonzero(hint[:, 0] > 0, as_tuple=True)
    centres = (batch * hp + ys + r) * wp + xs + r  # each hint's flat position in the padded planes
    values = hint[batch, :, ys, xs]  # (N, C)
    check = None
    if config.photometric_scale is not None:
        check = _stereo_check(right, hint_disparity, (batch, ys, xs), (dy, dx), r, config.photometric_scale)
    sums = _added_windows(planes, centres, values, offsets, log_spatial, colour_scale, check)
    sums = sums.view(c + 1, b, hp, wp)[:, :, r : r + h, r : r + w].permute(1, 0, 2, 3)
    return sums[:, :c], sums[:, c:]


def _added_windows(planes: torch.Tensor, centres: torch.Tensor, values: torch.Tensor, offsets: torch.Tensor,
                   log_spatial: torch.Tensor, colour_scale: float, check: _StereoCheck | None) -> torch.Tensor:
    """Each hint's window added up: ``(C + 1, P)`` (weighted values..., weights) of hints at flat
    ``centres`` ``(N,)`` of the Lab ``planes`` ``(3, P)`` with ``values`` ``(N, C)``."""
    rows = values.shape[1] + 1
    # One flat scatter_add_ per row: several times faster on the CPU than adding rows together. It
    # runs on one thread there, so the rows (independent) are added by a thread each. An export
    # records one chunk of every hint, on one thread, and no size that depends on the hints (the files
    # take any number of them). scatter_add_, not index_add_: an export holds index_add_ as ONNX
    # ScatterND, whose additions onnxruntime runs on several threads at once, losing some where two
    # windows overlap; it runs scatter_add_'s ScatterElements on one.
    export = exporting()
    sums = torch.zeros(rows, planes.shape[1], device=planes.device)
    workers = min(rows, torch.get_num_threads()) if sums.device.type == "cpu" and not export else 1
    hint_ids = torch.arange(centres.numel(), device=centres.device)
    with ThreadPoolExecutor(workers) if workers > 1 else nullcontext() as pool:
        for chunk in [hint_ids] if export else hint_ids.split(_HINTS_PER_CHUNK):
            centre = centres[chunk]
            targets = (centre[:, None] + offsets[None]).view(-1)  # (n * K,)
            window_lab = planes.index_select(1, targets).view(3, -1, offsets.numel())
            distance = (window_lab - planes[:, centre, None]).square_().sum(dim=0)  # (n, K)
            log_weight = colour_scale * distance + log_spatial
            if check is not None:
                log_weight -= check.inverse_scale * _photometric_cost(check, chunk, window_lab)
            weight = flushed_exp(log_weight)
            sources = [(weight * values[chunk, channel, None]).view(-1) for channel in range(rows - 1)]
            sources.append(weight.view(-1))
            add = lambda row: sums[row].scatter_add_(0, targets, sources[row])  # noqa: E731
            list(pool.map(add, range(rows)) if pool is not None else map(add, range(rows)))
    return sums


def _photometric_cost(check: _StereoCheck, chunk: torch.Tensor, window_lab: torch.Tensor) -> torch.Tensor:
    """``|Lab_left(p) - Lab_right(p - d_q)|_1`` for each window pixel p of each hint q of ``chunk``,
    ``(n, K)``; the right image read linearly between the two pixels around ``p - d_q``."""
    k = window_lab.shape[2]
    reads = (check.starts[chunk, None] + check.offsets[None]).view(-1)
    fractions = check.fractions[chunk, None].expand(-1, k).reshape(-1)
    warped = torch.lerp(check.right_planes.index_select(1, reads), check.right_planes.index_select(1, reads + 1), fractions)
    return (warped.view(3, -1, k) - window_lab).abs_().sum(dim=0)


def dense_prior(hint_disparity: torch.Tensor, image: torch.Tensor, focal_baseline: torch.Tensor,
                config: PriorConfig, right: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """Two dense priors of disparity hints ``(B, 1, H, W)`` [px], as disparities ``(B, 2, H, W)``
    [px], and their support ``(B, 1, H, W)`` (0..1); ``focal_baseline`` ``(B,)`` [px m].

    Channel 0 averages the hints' disparities, channel 1 their depths (shown as a disparity). The
    same weights give both, but where a near and a far surface meet they differ: a disparity
    average leans to the near surface (a pole at 10 m weighs 6x a wall at 60 m), which is right
    on near objects and metres wrong on far ones; a depth average is the other way round. The
    fusion picks per pixel. At 1/``config.scale`` resolution the nearest hint of each block is kept.
    ``right`` ``(B, 3, H, W)`` is the right image for ``config.photometric_scale``'s stereo check.
    """
    s = config.scale
    fb = focal_baseline.view(-1, 1, 1, 1).to(hint_disparity.dtype)
    size = hint_disparity.shape[-2:]
    if s > 1:
        hint_disparity = F.max_pool2d(hint_disparity, s) / s  # largest disparity = nearest surface
        image, fb = F.avg_pool2d(image, s), fb / s
        right = F.avg_pool2d(right, s) if right is not None else None
    as_other = lambda x: torch.where(x > 0, fb / x.clamp(min=1e-6), torch.zeros_like(x))  # noqa: E731
    averages, support = joint_bilateral_prior(torch.cat((hint_disparity, as_other(hint_disparity)), dim=1), image, config,
                                              right, hint_disparity)
    priors = torch.cat((averages[:, :1], as_other(averages[:, 1:])), dim=1)
    if s > 1:
        priors = F.interpolate(priors * s, size, mode="bilinear", align_corners=False)
        support = F.interpolate(support, size, mode="bilinear", align_corners=False)
    return priors, support
