"""LiDAR point clouds to sparse depth maps of the rectified left camera.

Pipeline (:func:`lidar_depth_map`):

1. :func:`read_points`: KITTI Velodyne ``.bin`` (float32 x, y, z, reflectance per point) or
   ``.npy`` (N x 3 or N x 4); reflectance is not used. Non-finite points are dropped.
2. :func:`project_points`: ``X_cam = T_cam_lidar @ X``; points with ``z_cam <= min_depth_m``
   (behind or too close to the camera) are dropped; pixel = ``K @ X_cam / z_cam`` rounded to the
   nearest pixel centre (pixel ``(r, c)`` has its centre at ``u = c, v = r``, OpenCV's and
   KITTI's convention); points outside the image are dropped. Depth is ``z_cam`` in metres.
3. :func:`zbuffer`: where several points fall into one pixel, the nearest one wins.
4. :func:`remove_see_through` (optional, on by default for raw scans): drops points that the
   LiDAR sees but the camera does not.

The see-through rule. The LiDAR looks at the scene from a point ``t`` metres away from the
camera centre (``t = |T_cam_lidar[:3, 3]|``, 0.29 m on KITTI). A near surface at depth ``d_q``
therefore hides from the camera a band of farther background at depth ``d_p`` that the LiDAR
can still see, and that band is at most ``f * t * (1/d_q - 1/d_p)`` pixels wide: the parallax the
offset creates between the two depths. A projected point ``p`` is dropped when some point ``q``
within ``window`` (+-2 columns, +-3 rows by default: the horizontal and half the vertical
sample spacing of a 64-beam Velodyne at KITTI's focal length, so that a background point
showing through between two scan lines of a near surface always has a near neighbour) is
nearer and that parallax exceeds ``min_parallax_px`` (1 px). Below one pixel no pixel of the
band can be wrong, so ground planes and gently slanted surfaces, whose neighbouring samples
differ by far less, keep all their points; a rig without offset (``t = 0``) keeps everything.
The price is that a visible background point lying within the window of a depth edge is
dropped too (a band of at most ``window`` pixels beside near objects).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.io.calibration import StereoCalibration

POINT_SUFFIXES = (".bin", ".npy")
KITTI_POINT_BYTES = 16  # float32 x, y, z, reflectance
DEFAULT_MIN_DEPTH_M = 0.1
DEFAULT_SEE_THROUGH_WINDOW = (2, 3)  # half-width in columns, half-height in rows [px]
DEFAULT_MIN_PARALLAX_PX = 1.0


def read_points(path: str | Path) -> np.ndarray:
    """Read a point cloud as float32 ``(N, 3)`` x, y, z in metres (LiDAR frame).

    ``.bin``: KITTI Velodyne, little-endian float32 x, y, z, reflectance (16 bytes a point).
    ``.npy``: a numeric ``(N, 3)`` or ``(N, 4)`` array. Non-finite points are dropped; a scan
    without a finite point is an :class:`InputError` (it would give an empty hint).
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "point file not found")
    suffix = path.suffix.lower()
    if suffix == ".bin":
        size = path.stat().st_size
        if size % KITTI_POINT_BYTES:
            raise InputError(
                path, f"size {size} bytes is not a multiple of 16 (float32 x, y, z, reflectance per point)"
            )
        points = np.fromfile(path, dtype="<f4").reshape(-1, 4)
    elif suffix == ".npy":
        try:
            points = np.load(path, allow_pickle=False)
        except Exception as exc:
            raise InputError(path, f"cannot read this .npy ({exc})") from None
        if points.ndim != 2 or points.shape[1] not in (3, 4) or not np.issubdtype(points.dtype, np.number):
            raise InputError(path, f"expected an N x 3 or N x 4 numeric point array, got {points.dtype} {points.shape}")
    else:
        raise InputError(path, f"unsupported point file '{suffix}' (use .bin or .npy)")
    xyz = np.asarray(points[:, :3], dtype=np.float32)
    finite = xyz[np.all(np.isfinite(xyz), axis=1)]
    if not len(finite):
        raise InputError(path, "holds no points" if not len(xyz) else f"none of its {len(xyz)} points is finite")
    return finite


@dataclass(frozen=True)
class ProjectedPoints:
    """Points that fall inside the image: integer pixel ``rows``/``cols`` and ``depth`` [m], all ``(M,)``."""

    rows: np.ndarray
    cols: np.ndarray
    depth: np.ndarray


def _require_projection(calibration: StereoCalibration) -> tuple[np.ndarray, np.ndarray]:
    where = calibration.source or None
    if calibration.K is None:
        raise InputError(where, "no camera matrix K: needed to project LiDAR points into the image")
    if calibration.T_cam_lidar is None:
        raise InputError(where, "no LiDAR-to-camera transform (T_cam_lidar): needed to project LiDAR points")
    return calibration.K, calibration.T_cam_lidar


def project_points(
    points: np.ndarray,
    calibration: StereoCalibration,
    shape: tuple[int, int],
    min_depth_m: float = DEFAULT_MIN_DEPTH_M,
) -> ProjectedPoints:
    """Project ``(N, 3)`` LiDAR points into the rectified left image of ``shape = (H, W)``."""
    K, T = _require_projection(calibration)
    height, width = shape
    xyz = np.asarray(points, dtype=np.float64)[:, :3]
    cam = xyz @ T[:3, :3].T + T[:3, 3]
    cam = cam[cam[:, 2] > min_depth_m]
    pix = cam @ K.T
    u = pix[:, 0] / pix[:, 2]
    v = pix[:, 1] / pix[:, 2]
    cols = np.floor(u + 0.5)
    rows = np.floor(v + 0.5)
    inside = (cols >= 0) & (cols < width) & (rows >= 0) & (rows < height)
    return ProjectedPoints(
        rows=rows[inside].astype(np.int64),
        cols=cols[inside].astype(np.int64),
        depth=cam[inside, 2].astype(np.float32),
    )


def zbuffer(projected: ProjectedPoints, shape: tuple[int, int]) -> np.ndarray:
    """Float32 ``(H, W)`` depth map [m] of the nearest point per pixel; 0 where none fell."""
    height, width = shape
    flat = projected.rows * width + projected.cols
    # Sort by pixel, then by depth: the first entry of each pixel is its nearest point.
    order = np.lexsort((projected.depth, flat))
    flat, depth = flat[order], projected.depth[order]
    first = np.ones(flat.shape, dtype=bool)
    first[1:] = flat[1:] != flat[:-1]
    out = np.zeros(height * width, dtype=np.float32)
    out[flat[first]] = depth[first]
    return out.reshape(height, width)


def remove_see_through(
    depth: np.ndarray,
    focal_px: float,
    lidar_offset_m: float,
    window: tuple[int, int] = DEFAULT_SEE_THROUGH_WINDOW,
    min_parallax_px: float = DEFAULT_MIN_PARALLAX_PX,
) -> np.ndarray:
    """Drop points of a sparse ``(H, W)`` depth map [m] that the camera cannot see (module docstring).

    A point ``p`` goes when a point ``q`` within ``window = (half_cols, half_rows)`` satisfies
    ``focal_px * lidar_offset_m * (1/d_q - 1/d_p) > min_parallax_px``. Returns a new map.
    """
    depth = np.asarray(depth, dtype=np.float32)
    valid = depth > 0
    inverse = np.zeros_like(depth)
    inverse[valid] = 1.0 / depth[valid]
    half_cols, half_rows = window
    kernel = np.ones((2 * half_rows + 1, 2 * half_cols + 1), dtype=np.uint8)
    # A grey-scale dilation is a sliding-window maximum: the nearest neighbour's inverse depth.
    nearest_inverse = cv2.dilate(inverse, kernel, borderType=cv2.BORDER_CONSTANT, borderValue=0)
    parallax = float(focal_px) * float(lidar_offset_m) * (nearest_inverse - inverse)
    return np.where(valid & (parallax <= min_parallax_px), depth, np.float32(0)).astype(np.float32)


def lidar_depth_map(
    points: np.ndarray,
    calibration: StereoCalibration,
    shape: tuple[int, int],
    remove_occluded: bool = True,
) -> np.ndarray:
    """Sparse float32 ``(H, W)`` depth [m] of the left camera from LiDAR points; 0 = no value."""
    depth = zbuffer(project_points(points, calibration, shape), shape)
    if remove_occluded:
        depth = remove_see_through(depth, calibration.focal_px, calibration.lidar_offset_m)
    return depth
