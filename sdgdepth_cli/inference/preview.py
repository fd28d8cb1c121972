"""A colour preview of a depth map beside its left image, for people to look at."""

from __future__ import annotations

import cv2
import numpy as np

#: Inverse depth is normalised by this percentile of the frame's valid values, so a few very
#: near pixels do not wash the rest of the frame out.
NEAR_PERCENTILE = 99.0


def colorize_depth(depth: np.ndarray) -> np.ndarray:
    """Colour-map a depth map (metres, 0 = no value) to uint8 RGB ``(H, W, 3)``.

    Uses OpenCV's turbo colormap on inverse depth (near = red, far = blue); no value = black.
    """
    depth = np.asarray(depth, np.float32)
    valid = np.isfinite(depth) & (depth > 0)
    inverse = np.zeros_like(depth)
    inverse[valid] = 1.0 / depth[valid]
    top = float(np.percentile(inverse[valid], NEAR_PERCENTILE)) if valid.any() else 1.0
    scaled = np.clip(inverse / max(top, 1e-12), 0.0, 1.0)
    colour = cv2.applyColorMap(np.rint(scaled * 255).astype(np.uint8), cv2.COLORMAP_TURBO)
    colour[~valid] = 0
    return cv2.cvtColor(colour, cv2.COLOR_BGR2RGB)


def depth_preview(left: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """The left image (uint8 RGB ``(H, W, 3)``) and its colour-mapped depth side by side;
    stacked one above the other for wide images (wider than twice their height, like KITTI's
    1242x375) so the preview stays readable on a screen."""
    colour = colorize_depth(depth)
    height, width = depth.shape
    return np.vstack([left, colour]) if width > 2 * height else np.hstack([left, colour])
