"""Running the network on resized frames and bringing its maps back to the input's exact size.

Conventions: a scale ``s`` maps an ``H x W`` frame to ``round(H s) x round(W s)``; pixel centres
are aligned (input pixel ``(r, c)`` lies in output pixel ``floor((r + 0.5) h / H)``). Disparity
is horizontal, so disparities and the focal length scale by the width ratio ``w / W``; depth
[m] and confidence do not scale. Images are averaged when shrunk (``INTER_AREA``). Depth-like
maps are never averaged: a sparse hint keeps the nearest surface that falls in each output
pixel, and maps come back by nearest-neighbour upsampling, so an edge between a near and a far
surface stays one pixel of one or the other, never a depth in between.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import cv2
import numpy as np

SCALE_STEP = 0.01
"""Scales chosen for the user (``--scale auto``, suggestions) are multiples of this."""

DISPARITY_MAPS = frozenset({"refined_disparity", "disparity", "disparity_s3", "disparity_s4", "hint", "prior"})
"""Network outputs in pixels of disparity: rescaled by ``W / w`` when brought back."""


def scaled_size(height: int, width: int, scale: float) -> tuple[int, int]:
    """``(h, w)`` of an ``height x width`` frame at ``scale`` (0 < scale <= 1), at least 1 x 1.

    >>> scaled_size(375, 1242, 0.5)
    (188, 621)
    """
    if not 0 < scale <= 1:
        raise ValueError(f"scale must be in (0, 1], got {scale}")
    return max(1, round(height * scale)), max(1, round(width * scale))


def floor_scale(scale: float) -> float:
    """``scale`` rounded down to a multiple of :data:`SCALE_STEP` (at least one step), at most 1.

    >>> floor_scale(0.6789), floor_scale(1.7), floor_scale(0.001)
    (0.67, 1.0, 0.01)
    """
    steps = math.floor(scale / SCALE_STEP + 1e-9)
    return round(min(1.0, max(1, steps) * SCALE_STEP), 6)


def resize_image(image: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """An image ``(H, W, C)`` resized to ``size = (h, w)``, pixel areas averaged (no aliasing).

    >>> resize_image(np.zeros((4, 6, 3), np.uint8), (2, 3)).shape
    (2, 3, 3)
    """
    if image.shape[:2] == size:
        return image
    return cv2.resize(image, (size[1], size[0]), interpolation=cv2.INTER_AREA)


def resample_hint(hint_disparity: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Sparse disparity hints ``(H, W)`` [px, 0 = none] moved to ``size = (h, w)``.

    Every output pixel takes the largest disparity (the nearest surface) among the hints whose
    pixel centres fall in it, rescaled by ``w / W``; pixels without a hint stay 0. Written by
    hand because OpenCV's resizers mix values (and the 0 of "no hint") or drop points.

    >>> hint = np.zeros((2, 4), np.float32); hint[0, 0], hint[1, 1] = 10.0, 40.0
    >>> resample_hint(hint, (1, 2))  # both in output pixel (0, 0): the nearer (40 px) wins, halved
    array([[20.,  0.]], dtype=float32)
    """
    if hint_disparity.ndim != 2:
        raise ValueError(f"hint_disparity must be (H, W), got {hint_disparity.shape}")
    height, width = hint_disparity.shape
    if (height, width) == size:
        return hint_disparity
    rows, cols = np.nonzero(hint_disparity > 0)
    values = hint_disparity[rows, cols].astype(np.float32) * np.float32(size[1] / width)
    out = np.zeros(size, np.float32)
    np.maximum.at(out, ((2 * rows + 1) * size[0] // (2 * height), (2 * cols + 1) * size[1] // (2 * width)), values)
    return out


def restore_map(values: np.ndarray, size: tuple[int, int], disparity: bool) -> np.ndarray:
    """A map ``(h, w)`` the network made brought back to ``size = (H, W)`` by nearest neighbour
    (``INTER_NEAREST_EXACT``: centre-aligned, like the downscaling); ``disparity`` maps are
    rescaled by ``W / w``.

    >>> restore_map(np.array([[1.0, 8.0]], np.float32), (2, 4), disparity=True)
    array([[ 2.,  2., 16., 16.],
           [ 2.,  2., 16., 16.]], dtype=float32)
    """
    if values.shape == size:
        return values
    restored = cv2.resize(values, (size[1], size[0]), interpolation=cv2.INTER_NEAREST_EXACT)
    return restored * np.float32(size[1] / values.shape[1]) if disparity else restored


def restore_maps(maps: Mapping[str, np.ndarray], size: tuple[int, int]) -> dict[str, np.ndarray]:
    """Every network output map of one frame brought back to ``size`` (:func:`restore_map`)."""
    return {name: restore_map(values, size, name in DISPARITY_MAPS) for name, values in maps.items()}


def range_scale(max_hint_disparity: float, usable_disparity: float) -> float:
    """The largest scale (a multiple of :data:`SCALE_STEP`, at most 1) that brings a hinted
    disparity of ``max_hint_disparity`` px inside the network's ``usable_disparity`` px.

    >>> range_scale(250.0, 190.0), range_scale(100.0, 190.0)
    (0.76, 1.0)
    """
    if max_hint_disparity <= usable_disparity:
        return 1.0
    return floor_scale(usable_disparity / max_hint_disparity)
