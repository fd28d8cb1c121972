"""Which pixels of a depth map the inputs support, for ``infer --mask-unsupported``.

A depth value is supported when a LiDAR hint is in reach or when stereo sees the same disparity.
Anything else is the network or an interpolation inventing depth: the sky filled from the hints
below it, the top of the image above the LiDAR's field of view. A robot planning on such values
sees phantom obstacles; with the mask they are 0, "no value", in every map.

- *A hint in reach on the same surface*: hints of the pixel's colour within :func:`reach_radius`
  px, the larger of :data:`MIN_REACH_PX` and :data:`REACH_GAPS` times the median distance to the
  nearest hint over the rows the hints span. So the reach follows the hint pattern (it bridges the
  gaps between scan lines or uniformly sampled points and stops a few gaps above the top line), and
  the colour keeps a hint on a wall from vouching for the sky beside it. "Of the pixel's colour"
  is the prior's joint bilateral weight (:func:`~sdgdepth_cli.model.prior.joint_bilateral_prior`,
  flat in space, CIELAB sigma :data:`COLOUR_SIGMA`): their summed weight is at least
  :data:`MIN_HINT_WEIGHT`, one hint's worth.
- *Stereo evidence for the value*: on a textured patch (grey-level standard deviation of at least
  :data:`MIN_TEXTURE` over :data:`TEXTURE_WINDOW`, above a camera's noise), OpenCV's semi-global
  matcher with its left-right and uniqueness checks (:func:`~sdgdepth_cli.methods.classical.sgbm_disparity`)
  finds a match within :data:`STEREO_TOLERANCE_PX` of the map's disparity, at least
  :data:`EDGE_MARGIN` px inside the region where it does. Without the texture test, the matcher's
  smoothing carries a wall's disparity into the flat sky beside it, where a network that did the
  same would be confirmed; without the margin, the windows straddling the wall's edge do the same
  for the strip of sky along it. Stereo cannot vouch where the right camera does not
  see the point (``x - d < 0``) or beyond the disparities the method searched.

The constants were chosen on synthetic selection scenes (seed 3; never the held-out sets or a
real evaluation frame): see ``docs/lab/benchmarks-log.md``, "Masking".
"""

from __future__ import annotations

import cv2
import numpy as np
import torch

from sdgdepth_cli.core.geometry import depth_to_disparity
from sdgdepth_cli.inference.uncertainty import add_uncertainty, hint_reach, mask_maps
from sdgdepth_cli.methods.classical import SGBM_BLOCK_SIZE, sgbm_disparity
from sdgdepth_cli.model.config import PriorConfig
from sdgdepth_cli.model.prior import joint_bilateral_prior, window_offsets

MIN_REACH_PX = 8.0
"""A hint supports every pixel within this distance [px], whatever its pattern."""
REACH_GAPS = 2.0
"""... and within this many typical gaps of its pattern (the median distance to the nearest hint)."""
COLOUR_SIGMA = 8.0
"""How alike a hint's colour and the pixel's must be (CIELAB units, as the prior's colour sigma)."""
MIN_HINT_WEIGHT = 1.0
"""The summed colour weight of the hints in reach that supports a pixel."""
STEREO_TOLERANCE_PX = 1.0
"""Stereo supports a disparity it matches to within this [px]."""
MIN_TEXTURE = 3.0
"""Grey levels (0..255): the standard deviation of a patch that stereo can match."""
TEXTURE_WINDOW = 7
EDGE_MARGIN = max(SGBM_BLOCK_SIZE, TEXTURE_WINDOW) // 2
"""Stereo evidence stops this far [px] from the edge of the region it covers: half the larger of the
matcher's block and the texture window, which both straddle the region's edge that far."""
SIGMA_MARGIN = 0
"""The margin of the stereo evidence the standard deviation's "nothing supports it" term reads: none,
which ranks the errors of the training scenes better than :data:`EDGE_MARGIN` (``python -m
tools.fit_uncertainty --stereo-margin``, ``docs/lab/benchmarks-log.md``, "Uncertainty")."""
_FLAT = 1e6  # a spatial sigma that makes the prior's window flat: every hint in reach counts alike
_SEARCH_STEP = 16  # OpenCV's numDisparities is a multiple of 16
_SEARCH_MARGIN = 1.25  # searched up to this factor beyond the map's largest disparity


def support_constants() -> dict[str, float]:
    """The constants the mask depends on, as an infer record keeps them (other ones redo the frames)."""
    return {"min_reach_px": MIN_REACH_PX, "reach_gaps": REACH_GAPS, "colour_sigma": COLOUR_SIGMA,
            "min_hint_weight": MIN_HINT_WEIGHT, "stereo_tolerance_px": STEREO_TOLERANCE_PX,
            "min_texture": MIN_TEXTURE, "texture_window": TEXTURE_WINDOW, "edge_margin": EDGE_MARGIN,
            "sigma_margin": SIGMA_MARGIN}


def hint_rows(hint_disparity: np.ndarray) -> slice:
    """The image rows from the first to the last with a hint (a LiDAR's vertical field of view; an
    empty slice without hints)."""
    rows = np.flatnonzero((hint_disparity > 0).any(axis=1))
    return slice(int(rows[0]), int(rows[-1]) + 1) if rows.size else slice(0, 0)


def reach_radius(reach: np.ndarray, hint_disparity: np.ndarray) -> float:
    """The distance [px] within which a hint supports a pixel (see the module docstring), from
    ``reach`` (each pixel's distance to the nearest hint, :func:`~sdgdepth_cli.inference.uncertainty.hint_reach`)."""
    rows = hint_rows(hint_disparity)
    if rows.stop == rows.start:
        return MIN_REACH_PX
    typical = float(np.median(reach[rows]))
    return max(MIN_REACH_PX, REACH_GAPS * typical)


def hints_of_the_colour(left: np.ndarray, hint_disparity: np.ndarray, radius: float) -> np.ndarray:
    """``(H, W)`` bool: where hints of the pixel's colour lie within ``radius`` px (their summed
    colour weight is at least :data:`MIN_HINT_WEIGHT`)."""
    config = PriorConfig(radius=max(1, int(round(radius))), spatial_sigma=_FLAT, colour_sigma=COLOUR_SIGMA)
    image = torch.from_numpy(np.ascontiguousarray(left)).permute(2, 0, 1)[None].float()
    _, support = joint_bilateral_prior(torch.from_numpy(hint_disparity)[None, None].float(), image, config)
    window = len(window_offsets(config.radius))  # the prior's support is a share of its window
    return support[0, 0].numpy() * window >= MIN_HINT_WEIGHT


def textured(left: np.ndarray) -> np.ndarray:
    """``(H, W)`` bool: the grey patches of ``left`` (uint8 RGB) with a standard deviation of at least
    :data:`MIN_TEXTURE` over :data:`TEXTURE_WINDOW` (OpenCV's box filter of the values and squares)."""
    grey = cv2.cvtColor(left, cv2.COLOR_RGB2GRAY).astype(np.float32)
    window = (TEXTURE_WINDOW, TEXTURE_WINDOW)
    mean = cv2.boxFilter(grey, -1, window)
    variance = cv2.boxFilter(grey * grey, -1, window) - mean * mean
    return variance >= MIN_TEXTURE**2


def stereo_evidence(left: np.ndarray, right: np.ndarray, disparity: np.ndarray,
                    max_disparity: float | None = None, margin: int = EDGE_MARGIN) -> np.ndarray:
    """``(H, W)`` bool: where stereo matches ``disparity`` [px] (see the module docstring) on the
    uint8 RGB pair, at least ``margin`` px inside the region where it does; the search covers the
    map's disparities (up to ``max_disparity`` [px], and at most half the image width)."""
    width = disparity.shape[1]
    limit = width / 2 if max_disparity is None else min(max_disparity, width / 2)
    wanted = min(float(disparity.max(initial=0.0)) * _SEARCH_MARGIN, limit)
    count = max(_SEARCH_STEP, int(np.ceil(wanted / _SEARCH_STEP)) * _SEARCH_STEP)
    # Padded so that the matcher searches every column: it gives no value to the first `count`
    # columns of an image, where most pixels are still seen by the right camera, nor to the last.
    pad = lambda image: cv2.copyMakeBorder(image, 0, 0, count, SGBM_BLOCK_SIZE, cv2.BORDER_REPLICATE)  # noqa: E731
    matched = sgbm_disparity(pad(left), pad(right), 0, count)[:, count : count + width]
    columns = np.arange(width, dtype=np.float32)[None]
    seen_by_right = columns - disparity >= 0
    in_range = (disparity > 0) & (disparity <= limit)
    agrees = (matched > 0) & (np.abs(matched - disparity) <= STEREO_TOLERANCE_PX)
    return inside(agrees & seen_by_right & in_range & textured(left), margin)


def inside(region: np.ndarray, margin: int) -> np.ndarray:
    """``(H, W)`` bool: the pixels of ``region`` at least ``margin`` px from its edge (OpenCV's
    erosion). Within half a window of its edge, a region's texture and match come from the windows
    straddling the edge: the nearer surface's, which the matcher (and a network) extends into the
    background beside it."""
    if margin == 0:
        return region
    kernel = np.ones((2 * margin + 1, 2 * margin + 1), np.uint8)
    return cv2.erode(region.astype(np.uint8), kernel).astype(bool)


def _support(depth: np.ndarray, left: np.ndarray, right: np.ndarray, hint_disparity: np.ndarray,
             focal_baseline: float, max_disparity: float | None) -> tuple[np.ndarray, np.ndarray]:
    """Where hints of the pixel's colour are in reach, and where stereo matches ``depth`` (no margin)."""
    radius = reach_radius(hint_reach(hint_disparity), hint_disparity)
    near_hints = hints_of_the_colour(left, hint_disparity, radius)
    stereo = stereo_evidence(left, right, depth_to_disparity(depth, focal_baseline), max_disparity, margin=0)
    return near_hints, stereo


def unsupported_pixels(depth: np.ndarray, left: np.ndarray, right: np.ndarray, hint_disparity: np.ndarray,
                       focal_baseline: float, max_disparity: float | None = None, margin: int = EDGE_MARGIN) -> np.ndarray:
    """``(H, W)`` bool: the pixels of ``depth`` [m] that neither hints in reach nor stereo (``margin``
    px inside its region) support (``hint_disparity`` [px], 0 = none; images uint8 RGB;
    ``max_disparity`` [px] the largest the method could find by stereo, None for half the width)."""
    near_hints, stereo = _support(depth, left, right, hint_disparity, focal_baseline, max_disparity)
    return ~near_hints & ~inside(stereo, margin)


def finish_maps(maps: dict[str, np.ndarray], left: np.ndarray, right: np.ndarray, hint_disparity: np.ndarray,
                focal_baseline: float, max_disparity: float | None, uncertainty: bool,
                max_sigma_m: float | None = None, mask: bool = False, measure: bool = False) -> float | None:
    """One frame's maps after the method: with ``uncertainty`` its standard deviation added
    (``maps["uncertainty"]``, every map emptied where it exceeds ``max_sigma_m``), with ``mask``
    every map emptied at the :func:`unsupported_pixels`; the support these read is found once (the
    standard deviation's with :data:`SIGMA_MARGIN`, the mask's with :data:`EDGE_MARGIN`). With
    ``measure``, returns the share of the pixels :func:`unsupported_pixels` finds (before any
    masking); else None."""
    if not (uncertainty or mask or measure):
        return None
    near_hints, stereo = _support(maps["depth"], left, right, hint_disparity, focal_baseline, max_disparity)
    unsupported = ~near_hints & ~inside(stereo, EDGE_MARGIN)
    share = float(unsupported.mean()) if measure else None
    if uncertainty:
        add_uncertainty(maps, hint_disparity, focal_baseline, max_sigma_m,
                        unsupported=~near_hints & ~inside(stereo, SIGMA_MARGIN))
    if mask:
        mask_maps(maps, unsupported)
    return share
