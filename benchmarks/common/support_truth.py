"""Which pixels the inputs support, known from the ground truth: the yardstick of ``infer --mask-unsupported``.

The mask (:mod:`sdgdepth_cli.inference.support`) has to guess from the inputs alone; a frame with
dense ground truth says what the inputs really support:

- *a hint on the same surface in reach*: a hint within the mask's reach
  (:func:`~sdgdepth_cli.inference.support.reach_radius`) whose depth is within
  :data:`SAME_SURFACE` of the pixel's true depth (the mask judges "the same surface" by colour);
- *stereo evidence*: the mask's own stereo test
  (:func:`~sdgdepth_cli.inference.support.stereo_evidence`) passes for the true disparity, without
  its margin at the region's edges: a textured patch, seen by the right camera, where the matcher
  finds the true disparity.

A pixel with neither, or without ground truth (the sky), is unsupported. So a supported pixel the
mask removes is one where the method's value disagrees with what supports the truth: the mask is
right to drop that value, and only a better method keeps the pixel.
"""

from __future__ import annotations

import numpy as np

from sdgdepth_cli.core.geometry import depth_to_disparity, disparity_to_depth
from sdgdepth_cli.inference.support import reach_radius, stereo_evidence
from sdgdepth_cli.inference.uncertainty import hint_reach

SAME_SURFACE = 0.05
"""A hint lies on the pixel's surface when its depth is within this share of the pixel's true depth."""


def hint_on_the_surface(gt_depth: np.ndarray, hint_depth: np.ndarray, radius: float) -> np.ndarray:
    """``(H, W)`` bool: pixels with a hint within ``radius`` px whose depth is within
    :data:`SAME_SURFACE` of the pixel's true depth (every hint's disc visited; no library gives a
    "nearest point of a similar value" search)."""
    height, width = gt_depth.shape
    rows, cols = np.nonzero(hint_depth > 0)
    values = hint_depth[rows, cols]
    reach = int(np.ceil(radius))
    found = np.zeros(gt_depth.shape, bool)
    for dy in range(-reach, reach + 1):
        for dx in range(-reach, reach + 1):
            if dy * dy + dx * dx > radius * radius:
                continue
            y, x = rows + dy, cols + dx
            inside = (y >= 0) & (y < height) & (x >= 0) & (x < width)
            y, x, value = y[inside], x[inside], values[inside]
            truth = gt_depth[y, x]
            same = (truth > 0) & (np.abs(value - truth) <= SAME_SURFACE * truth)
            found[y[same], x[same]] = True
    return found


def supported_pixels(gt_depth: np.ndarray, hint_disparity: np.ndarray, left: np.ndarray, right: np.ndarray,
                     focal_baseline: float) -> np.ndarray:
    """``(H, W)`` bool: the ground-truth pixels the inputs support (see the module docstring);
    depths [m], disparities [px], images uint8 RGB."""
    radius = reach_radius(hint_reach(hint_disparity), hint_disparity)
    near = hint_on_the_surface(gt_depth, disparity_to_depth(hint_disparity, focal_baseline), radius)
    stereo = stereo_evidence(left, right, depth_to_disparity(gt_depth, focal_baseline), margin=0)
    return (gt_depth > 0) & (near | stereo)
