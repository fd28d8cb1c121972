"""Coloured point clouds from depth maps, as binary PLY files (Open3D, CloudCompare, ROS read them).

Back-projection: pixel ``(row v, column u)`` at depth ``z`` [m] is the point
``((u - cx) z / f, (v - cy) z / f, z)`` of the rectified left camera (x right, y down, z forward;
pixel centres at whole numbers, square pixels), with ``f`` the manifest's focal length and
``(cx, cy)`` its principal point, the image centre where the calibration gives none (the file's
header then says so). Pixels without a depth (0) give no point. In the LiDAR's frame (with the
calibration's ``T_cam_lidar``, camera = T lidar) each point is ``R^T (p - t)``, ``T = [R t]``: the
cloud then lies where the LiDAR's own points do.

The writer is ours: a binary PLY is a short text header and one structured numpy array, which
needs no dependency; the tests read the files back with ``plyfile``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sdgdepth_cli.io.atomic import write_bytes_atomic

POINT_DTYPE = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("red", "u1"), ("green", "u1"), ("blue", "u1")])


def image_centre(height: int, width: int) -> tuple[float, float]:
    """``(cx, cy)`` of the middle of an image whose pixel centres are whole numbers."""
    return (width - 1) / 2, (height - 1) / 2


def depth_to_points(depth: np.ndarray, focal_px: float, principal_point: tuple[float, float]) -> np.ndarray:
    """``(N, 3)`` float32 points [m] of the pixels of ``depth`` ``(H, W)`` [m] that have a value,
    in row-major order (see the module docstring)."""
    rows, cols = np.nonzero(depth > 0)
    z = depth[rows, cols].astype(np.float64)
    cx, cy = principal_point
    return np.stack(((cols - cx) * z / focal_px, (rows - cy) * z / focal_px, z), axis=1).astype(np.float32)


def ply_bytes(points: np.ndarray, colours: np.ndarray, comments: tuple[str, ...] = ()) -> bytes:
    """A binary little-endian PLY of ``points`` ``(N, 3)`` [m] with ``colours`` ``(N, 3)`` uint8 RGB."""
    if points.shape != colours.shape or points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"points {points.shape} and colours {colours.shape} must both be (N, 3)")
    vertices = np.empty(len(points), POINT_DTYPE)
    for axis, name in enumerate("xyz"):
        vertices[name] = points[:, axis]
    for channel, name in enumerate(("red", "green", "blue")):
        vertices[name] = colours[:, channel]
    header = ["ply", "format binary_little_endian 1.0", *(f"comment {c}" for c in comments),
              f"element vertex {len(points)}", "property float x", "property float y", "property float z",
              "property uchar red", "property uchar green", "property uchar blue", "end_header"]
    return ("\n".join(header) + "\n").encode("ascii") + vertices.tobytes()


def to_lidar_frame(points: np.ndarray, T_cam_lidar: np.ndarray) -> np.ndarray:
    """``(N, 3)`` camera points [m] in the LiDAR's frame, with ``T_cam_lidar`` (4x4, LiDAR to camera)."""
    T = np.asarray(T_cam_lidar, dtype=np.float64)
    rotation, translation = T[:3, :3], T[:3, 3]
    return ((points.astype(np.float64) - translation) @ rotation).astype(np.float32)  # R^T (p - t), row by row


def write_point_cloud(path: str | Path, depth: np.ndarray, left_rgb: np.ndarray, focal_px: float,
                      principal_point: tuple[float, float] | None, T_cam_lidar: np.ndarray | None = None) -> int:
    """Write the coloured point cloud of ``depth`` (colours from ``left_rgb`` ``(H, W, 3)`` uint8)
    atomically to ``path``, in the left camera's frame or, with ``T_cam_lidar``, the LiDAR's;
    returns the number of points."""
    height, width = depth.shape
    comments = ("sdgdepth: rectified left camera, x right, y down, z forward, metres" if T_cam_lidar is None
                else "sdgdepth: LiDAR frame (the calibration's T_cam_lidar inverted), metres",)
    if principal_point is None:
        principal_point = image_centre(height, width)
        comments += ("principal point not calibrated: taken at the image centre",)
    points = depth_to_points(depth, focal_px, principal_point)
    if T_cam_lidar is not None:
        points = to_lidar_frame(points, T_cam_lidar)
    colours = left_rgb[depth > 0]
    write_bytes_atomic(path, ply_bytes(points, colours, comments))
    return len(points)
