"""Reference methods the network must beat, on the same frames and metrics.

- :func:`lidar_nearest`: every pixel takes the depth of the nearest LiDAR hint (LiDAR only).
- :func:`lidar_linear`: linear interpolation over a Delaunay triangulation of the hints
  (LiDAR only); pixels outside the hints' convex hull take the nearest hint.
- :func:`sgbm_depth`: OpenCV's semi-global block matching on the stereo pair (no LiDAR).

All take and return depth maps in metres, float32 ``(H, W)``, 0 = no value. OpenCV provides
the distance transform, the triangulation (``cv2.Subdiv2D``) and SGBM, so these need nothing
beyond the project's dependencies; only the per-pixel barycentric interpolation is numpy.
"""

from __future__ import annotations

import cv2
import numpy as np

_CHUNK_PIXELS = 1 << 20  # bounding-box pixels tested at once by lidar_linear
SGBM_MAX_DISPARITY = 192  # px; KITTI's usual search range (depth >= 2 m at 1242 px width)


def lidar_nearest(hint_depth: np.ndarray) -> np.ndarray:
    """Dense depth (H, W) float32: each pixel gets the value of the nearest (Euclidean) hint.

    Uses OpenCV's exact distance transform with per-pixel labels: every hint pixel is its own
    label, and each pixel learns the label of the nearest one.
    """
    hints = np.asarray(hint_depth, np.float32)
    valid = hints > 0
    if not valid.any():
        raise ValueError("no LiDAR hint to interpolate from")
    _, labels = cv2.distanceTransformWithLabels(
        (~valid).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE, labelType=cv2.DIST_LABEL_PIXEL
    )
    value_of_label = np.zeros(labels.max() + 1, np.float32)
    value_of_label[labels[valid]] = hints[valid]
    return value_of_label[labels]


def lidar_linear(hint_depth: np.ndarray) -> np.ndarray:
    """Dense depth (H, W) float32 by linear interpolation inside Delaunay triangles of the hints.

    Each pixel inside a triangle gets the barycentric blend of its three corner depths; pixels
    outside every triangle (beyond the convex hull of the hints) get the nearest hint.
    """
    hints = np.asarray(hint_depth, np.float32)
    height, width = hints.shape
    rows, cols = np.nonzero(hints > 0)
    if rows.size < 3:
        return lidar_nearest(hints)
    # A bounding rectangle far larger than the image pushes Subdiv2D's virtual outer vertices
    # away, so that the hull edges of the hints are Delaunay edges (no gaps along the border).
    span = 50 * max(width, height)
    subdiv = cv2.Subdiv2D((-span, -span, 2 * span + width, 2 * span + height))
    subdiv.insert(np.stack([cols, rows], axis=1).astype(np.float32))
    tri = subdiv.getTriangleList().reshape(-1, 3, 2)
    inside = np.all((tri[..., 0] >= 0) & (tri[..., 0] < width) & (tri[..., 1] >= 0) & (tri[..., 1] < height),
                    axis=1)
    tri = tri[inside]  # drops triangles touching Subdiv2D's virtual outer vertices
    if tri.shape[0] == 0:
        return lidar_nearest(hints)
    corners = tri.astype(np.int64)
    out = lidar_nearest(hints)
    values = hints[corners[..., 1], corners[..., 0]]  # (T, 3) corner depths
    # Exact rasterisation, vectorised: every pixel of every triangle's bounding box is tested
    # with barycentric weights, in chunks of triangles to bound memory. (OpenCV's fillConvexPoly
    # claims edge pixels outside thin triangles, which LiDAR scan lines produce in numbers.)
    lo, hi = corners.min(axis=1), corners.max(axis=1)
    box_w, box_h = hi[:, 0] - lo[:, 0] + 1, hi[:, 1] - lo[:, 1] + 1
    area = box_w * box_h
    ends = np.cumsum(area)
    start = 0
    while start < len(corners):
        stop = int(np.searchsorted(ends, ends[start] - area[start] + _CHUNK_PIXELS, side="right"))
        stop = max(stop, start + 1)
        t = np.repeat(np.arange(start, stop), area[start:stop])
        first = np.repeat(ends[start:stop] - area[start:stop], area[start:stop])
        local = np.arange(first.size) + first[0] - first
        px = lo[t, 0] + local % box_w[t]
        py = lo[t, 1] + local // box_w[t]
        weights = _barycentric(corners, t, px, py)
        inside = weights.min(axis=1) >= -1e-9
        blended = np.sum(weights[inside] * values[t[inside]], axis=1)
        out[py[inside], px[inside]] = blended.astype(np.float32)
        start = stop
    return out


def _barycentric(corners: np.ndarray, t: np.ndarray, px: np.ndarray, py: np.ndarray) -> np.ndarray:
    """Barycentric weights (n, 3) of pixels (px, py) (n,) in triangles ``corners[t]`` (T, 3, 2);
    degenerate (collinear) triangles give -1 weights (inside none)."""
    a, b, c = (corners[t, k].astype(np.float64) for k in range(3))
    den = (b[:, 1] - c[:, 1]) * (a[:, 0] - c[:, 0]) + (c[:, 0] - b[:, 0]) * (a[:, 1] - c[:, 1])
    ok = np.abs(den) > 1e-9
    den = np.where(ok, den, 1.0)
    wa = ((b[:, 1] - c[:, 1]) * (px - c[:, 0]) + (c[:, 0] - b[:, 0]) * (py - c[:, 1])) / den
    wb = ((c[:, 1] - a[:, 1]) * (px - c[:, 0]) + (a[:, 0] - c[:, 0]) * (py - c[:, 1])) / den
    weights = np.stack([wa, wb, 1.0 - wa - wb], axis=1)
    weights[~ok] = -1.0
    return weights


def sgbm_depth(left: np.ndarray, right: np.ndarray, focal_baseline: float,
               max_disparity: int = SGBM_MAX_DISPARITY, block_size: int = 5) -> np.ndarray:
    """Depth (H, W) float32 from OpenCV StereoSGBM on uint8 RGB images; 0 where SGBM finds no
    valid match (occlusions, the left border, failed uniqueness/speckle checks).

    Parameters are OpenCV's commonly used KITTI settings: 3-way SGBM, P1 = 8*3*b^2,
    P2 = 32*3*b^2, uniqueness 10 %, speckle filter 100 px / 2 px, left-right check 1 px.
    """
    num_disparities = max(16, int(np.ceil(max_disparity / 16)) * 16)
    matcher = cv2.StereoSGBM_create(
        minDisparity=0, numDisparities=num_disparities, blockSize=block_size,
        P1=8 * 3 * block_size**2, P2=32 * 3 * block_size**2, disp12MaxDiff=1,
        uniquenessRatio=10, speckleWindowSize=100, speckleRange=2, mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY,
    )
    disparity = matcher.compute(cv2.cvtColor(left, cv2.COLOR_RGB2BGR),
                                cv2.cvtColor(right, cv2.COLOR_RGB2BGR)).astype(np.float32) / 16.0
    valid = disparity > 0
    depth = np.zeros(disparity.shape, np.float32)
    depth[valid] = np.float32(focal_baseline) / disparity[valid]
    return depth
