"""Classical depth baselines the network is compared against: LiDAR-only interpolation and SGBM.

Both return ``(H, W)`` float32 depth [m], 0 where they give no value (score fills such holes the
way the KITTI devkit does).
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy.interpolate import LinearNDInterpolator


def lidar_linear_interpolation(hint_depth: np.ndarray) -> np.ndarray:
    """Piecewise-linear interpolation of the sparse LiDAR depths over their Delaunay triangulation
    (SciPy; OpenCV has no scattered-data interpolator); 0 outside the points' convex hull."""
    rows, cols = np.nonzero(hint_depth > 0)
    if rows.size < 3:
        return np.zeros_like(hint_depth, dtype=np.float32)
    interpolate = LinearNDInterpolator(np.stack((cols, rows), axis=1).astype(np.float64),
                                       hint_depth[rows, cols].astype(np.float64), fill_value=0.0)
    grid_x, grid_y = np.meshgrid(np.arange(hint_depth.shape[1]), np.arange(hint_depth.shape[0]))
    return interpolate(grid_x, grid_y).astype(np.float32)


def sgbm_depth(left: np.ndarray, right: np.ndarray, focal_baseline: float, max_disparity: int = 192,
               block_size: int = 5) -> np.ndarray:
    """OpenCV semi-global block matching on uint8 RGB views, as depth ``focal_baseline / d``.

    Parameters follow OpenCV's stereo_match sample (P1 = 8*3*b^2, P2 = 32*3*b^2, 3-way mode,
    uniqueness 10 %, speckle filter 100 px / 32); invalid matches are 0.
    """
    num_disparities = int(np.ceil(max_disparity / 16) * 16)
    matcher = cv2.StereoSGBM_create(minDisparity=0, numDisparities=num_disparities, blockSize=block_size,
                                    P1=8 * 3 * block_size ** 2, P2=32 * 3 * block_size ** 2, disp12MaxDiff=1,
                                    uniquenessRatio=10, speckleWindowSize=100, speckleRange=32,
                                    mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY)
    disparity = matcher.compute(cv2.cvtColor(left, cv2.COLOR_RGB2GRAY), cv2.cvtColor(right, cv2.COLOR_RGB2GRAY))
    disparity = disparity.astype(np.float32) / 16.0  # OpenCV returns fixed point, 4 fractional bits
    depth = np.zeros_like(disparity)
    valid = disparity > 0
    depth[valid] = focal_baseline / disparity[valid]
    return depth
