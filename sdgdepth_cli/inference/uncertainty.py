"""A standard deviation per pixel for any method's depth map: how far from the truth each value may be.

Derived from the map itself and the hints, so it exists for the network (every preset) and for
the classical methods alike. Depth completion errs where its input says little: at depth edges,
where an interpolation or a network has to choose between a near and a far surface (on Middlebury's
Aloe most of the prior's squared error lies within a few pixels of an edge: ``benchmarks/eval_headroom.py``),
and far from every hint (sky, the top of the image above a LiDAR's field of view). So, in
disparity pixels,

    sigma_d = sqrt(floor^2 + (edge_gain * edge)^2 + (reach_gain * reach)^2 + (unsupported_gain * unsupported)^2)

with ``edge`` the range (max - min) of the map's disparity over a ``(2 EDGE_WINDOW + 1)^2``
window, ``reach`` the distance [px] to the nearest hint and ``unsupported`` 1 where neither hints of
the pixel's colour in reach nor a stereo match support the depth
(:func:`~sdgdepth_cli.inference.support.unsupported_pixels`: there the value is invented, the sky
or a wall above the LiDAR's reach filled from the hints below), else 0; in metres, to first order,
``sigma_z = sigma_d z^2 / (focal x baseline)``, at most :data:`MAX_SIGMA_M` (a 16-bit PNG holds
it; "this much or more"). The constants are fitted to the depth errors of the bundled network on
synthetic training scenes (``tools/fit_uncertainty.py``), never on an evaluation frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from sdgdepth_cli.core.geometry import depth_to_disparity

EDGE_WINDOW = 4
"""Half the side of the window whose disparity range measures an edge (9 x 9 px)."""
MAX_SIGMA_M = 255.0
"""The largest standard deviation given [m]: a 16-bit PNG's range (255.996 m), read as "or more"."""


@dataclass(frozen=True)
class UncertaintyModel:
    """The constants of the standard deviation (see the module docstring), in disparity pixels."""

    floor: float
    edge_gain: float
    reach_gain: float
    unsupported_gain: float = 0.0


FITTED = UncertaintyModel(floor=0.000563, edge_gain=0.121, reach_gain=0.00381, unsupported_gain=15.5)
"""``tools/fit_uncertainty.py`` on 32 synthetic training scenes of seed 5 (16 streets, 16
close-range yards; the bundled weights, ``infer --scale auto``), each with its LiDAR scan lines and
with uniformly sampled hints: a Laplace likelihood fit, then scaled so that 68 % of the errors lie
within one standard deviation."""


def edge_range(disparity: np.ndarray, window: int = EDGE_WINDOW) -> np.ndarray:
    """``(H, W)`` max - min of ``disparity`` over a ``(2 window + 1)^2`` window (OpenCV's dilation
    and erosion: a running max and min, the whole map in two passes)."""
    kernel = np.ones((2 * window + 1, 2 * window + 1), np.uint8)
    values = np.ascontiguousarray(disparity, dtype=np.float32)
    return cv2.dilate(values, kernel) - cv2.erode(values, kernel)


def hint_reach(hint_disparity: np.ndarray) -> np.ndarray:
    """``(H, W)`` distance [px] from each pixel to the nearest hint (OpenCV's distance transform);
    the image's diagonal everywhere when there is no hint."""
    has_hint = hint_disparity > 0
    if not has_hint.any():
        return np.full(hint_disparity.shape, float(np.hypot(*hint_disparity.shape)), np.float32)
    return cv2.distanceTransform((~has_hint).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)


def disparity_sigma(disparity: np.ndarray, hint_disparity: np.ndarray, model: UncertaintyModel = FITTED,
                    unsupported: np.ndarray | None = None) -> np.ndarray:
    """``(H, W)`` float32 standard deviation [px] of the disparity map ``disparity``; ``unsupported``
    (bool, ``(H, W)``) marks the pixels nothing supports (None: none)."""
    unsupported = np.zeros(disparity.shape, np.float32) if unsupported is None else unsupported.astype(np.float32)
    return feature_sigma(model, edge_range(disparity), hint_reach(hint_disparity), unsupported)


def feature_sigma(model: UncertaintyModel, edge: np.ndarray, reach: np.ndarray, unsupported: np.ndarray) -> np.ndarray:
    """The standard deviation [px] of the module docstring from its three features (arrays of one shape)."""
    return np.sqrt(model.floor ** 2 + (model.edge_gain * edge) ** 2 + (model.reach_gain * reach) ** 2
                   + (model.unsupported_gain * unsupported) ** 2).astype(np.float32)


def depth_sigma(depth: np.ndarray, hint_disparity: np.ndarray, focal_baseline: float,
                model: UncertaintyModel = FITTED, unsupported: np.ndarray | None = None) -> np.ndarray:
    """``(H, W)`` float32 standard deviation [m] of the depth map ``depth`` [m] (0 = no value, which
    gets :data:`MAX_SIGMA_M`), from its disparity's (:func:`disparity_sigma`).

    >>> depth = np.full((20, 30), 10.0, np.float32); depth[:, 15:] = 20.0   # an edge at column 15
    >>> hints = 100.0 / depth                                               # a hint at every pixel
    >>> sigma = depth_sigma(depth, hints, focal_baseline=100.0)
    >>> bool(sigma[10, 14] > 5 * sigma[10, 3])                              # larger at the edge
    True
    """
    disparity = depth_to_disparity(depth, focal_baseline)
    sigma = disparity_sigma(disparity, hint_disparity, model, unsupported) * depth ** 2 / focal_baseline
    return np.where(depth > 0, np.minimum(sigma, MAX_SIGMA_M), MAX_SIGMA_M).astype(np.float32)


def add_uncertainty(maps: dict[str, np.ndarray], hint_disparity: np.ndarray, focal_baseline: float,
                    max_sigma_m: float | None = None, model: UncertaintyModel = FITTED,
                    unsupported: np.ndarray | None = None) -> float | None:
    """Add ``maps["uncertainty"]``, the standard deviation of ``maps["depth"]`` (one frame's maps,
    ``(H, W)`` each; ``unsupported`` as for :func:`disparity_sigma`); with ``max_sigma_m``, set every
    map to 0, "no value", where it is larger and return the share of pixels so masked (None
    without). A robot planning on the map then sees holes where the inputs say little, not
    invented depth."""
    maps["uncertainty"] = depth_sigma(maps["depth"], hint_disparity, focal_baseline, model, unsupported)
    if max_sigma_m is None:
        return None
    masked = maps["uncertainty"] > max_sigma_m
    mask_maps(maps, masked)
    return float(masked.mean())


def mask_maps(maps: dict[str, np.ndarray], masked: np.ndarray) -> None:
    """Set every map of one frame (``(H, W)`` each) to 0, "no value", where ``masked``."""
    for values in maps.values():
        values[masked] = 0
