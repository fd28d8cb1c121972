"""A known 3-D scene (ground, wall, boxes) and KITTI-style files generated from it, for tests.

Everything is expressed in the rectified left (KITTI camera 2) frame: x right, y down, z forward,
metres. The scene is a set of axis-aligned boxes, so both the camera's analytic depth and a
simulated 64-beam Velodyne scan come from one exact ray-box intersection.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from sdgdepth_cli.io.calibration import StereoCalibration, read_kitti_calibration

HEIGHT, WIDTH = 375, 1242

# KITTI 2011_09_26 calibration, verbatim values.
KITTI_CAM_TO_CAM = """calib_time: 09-Jan-2012 13:57:47
corner_dist: 9.950000e-02
S_00: 1.392000e+03 5.120000e+02
K_00: 9.842439e+02 0.000000e+00 6.900000e+02 0.000000e+00 9.808141e+02 2.331966e+02 0.000000e+00 0.000000e+00 1.000000e+00
D_00: -3.728755e-01 2.037299e-01 2.219027e-03 1.383707e-03 -7.233722e-02
R_00: 1.000000e+00 0.000000e+00 0.000000e+00 0.000000e+00 1.000000e+00 0.000000e+00 0.000000e+00 0.000000e+00 1.000000e+00
T_00: 2.573699e-16 -1.059758e-16 1.614870e-16
S_rect_00: 1.242000e+03 3.750000e+02
R_rect_00: 9.999239e-01 9.837760e-03 -7.445048e-03 -9.869795e-03 9.999421e-01 -4.278459e-03 7.402527e-03 4.351614e-03 9.999631e-01
P_rect_00: 7.215377e+02 0.000000e+00 6.095593e+02 0.000000e+00 0.000000e+00 7.215377e+02 1.728540e+02 0.000000e+00 0.000000e+00 0.000000e+00 1.000000e+00 0.000000e+00
S_01: 1.392000e+03 5.120000e+02
K_01: 9.895267e+02 0.000000e+00 7.020000e+02 0.000000e+00 9.878386e+02 2.455590e+02 0.000000e+00 0.000000e+00 1.000000e+00
D_01: -3.644661e-01 1.790019e-01 1.148107e-03 -6.298563e-04 -5.314062e-02
R_01: 9.993513e-01 1.860866e-02 -3.083487e-02 -1.887662e-02 9.997863e-01 -8.421873e-03 3.067156e-02 8.998467e-03 9.994890e-01
T_01: -5.370000e-01 4.822061e-03 -1.252488e-02
S_rect_01: 1.242000e+03 3.750000e+02
R_rect_01: 9.996878e-01 -8.976826e-03 2.331651e-02 8.876121e-03 9.999508e-01 4.418952e-03 -2.335503e-02 -4.210612e-03 9.997184e-01
P_rect_01: 7.215377e+02 0.000000e+00 6.095593e+02 -3.875744e+02 0.000000e+00 7.215377e+02 1.728540e+02 0.000000e+00 0.000000e+00 0.000000e+00 1.000000e+00 0.000000e+00
S_02: 1.392000e+03 5.120000e+02
K_02: 9.597910e+02 0.000000e+00 6.960217e+02 0.000000e+00 9.569251e+02 2.241806e+02 0.000000e+00 0.000000e+00 1.000000e+00
D_02: -3.691481e-01 1.968681e-01 1.353473e-03 5.677587e-04 -6.770705e-02
R_02: 9.999758e-01 -5.267463e-03 -4.552439e-03 5.251945e-03 9.999804e-01 -3.413835e-03 4.570332e-03 3.389843e-03 9.999838e-01
T_02: 5.956621e-02 2.900141e-04 2.577209e-03
S_rect_02: 1.242000e+03 3.750000e+02
R_rect_02: 9.998817e-01 1.511453e-02 -2.841595e-03 -1.511724e-02 9.998853e-01 -9.338510e-04 2.827154e-03 9.766976e-04 9.999955e-01
P_rect_02: 7.215377e+02 0.000000e+00 6.095593e+02 4.485728e+01 0.000000e+00 7.215377e+02 1.728540e+02 2.163791e-01 0.000000e+00 0.000000e+00 1.000000e+00 2.745884e-03
S_03: 1.392000e+03 5.120000e+02
K_03: 9.037596e+02 0.000000e+00 6.957519e+02 0.000000e+00 9.019653e+02 2.242509e+02 0.000000e+00 0.000000e+00 1.000000e+00
D_03: -3.639558e-01 1.788651e-01 6.029694e-04 -3.922424e-04 -5.382460e-02
R_03: 9.995599e-01 1.699522e-02 -2.431313e-02 -1.704422e-02 9.998531e-01 -1.809756e-03 2.427880e-02 2.223358e-03 9.997028e-01
T_03: -4.731050e-01 5.551470e-03 -5.250882e-03
S_rect_03: 1.242000e+03 3.750000e+02
R_rect_03: 9.998321e-01 -7.193136e-03 1.685599e-02 7.232804e-03 9.999712e-01 -2.293585e-03 -1.683901e-02 2.415116e-03 9.998553e-01
P_rect_03: 7.215377e+02 0.000000e+00 6.095593e+02 -3.395242e+02 0.000000e+00 7.215377e+02 1.728540e+02 2.199936e+00 0.000000e+00 0.000000e+00 1.000000e+00 2.729905e-03
"""

KITTI_VELO_TO_CAM = """calib_time: 15-Mar-2012 11:37:16
R: 7.533745e-03 -9.999714e-01 -6.166020e-04 1.480249e-02 7.280733e-04 -9.998902e-01 9.998621e-01 7.523790e-03 1.480755e-02
T: -4.069766e-03 -7.631618e-02 -2.717806e-01
delta_f: 0.000000e+00 0.000000e+00
delta_c: 0.000000e+00 0.000000e+00
"""

KITTI_BASELINE_M = (44.85728 + 339.5242) / 721.5377

# (x0, x1), (y0, y1), (z0, z1) in the camera frame [m].
SCENE_BOXES = (
    ((-60.0, 60.0), (1.65, 4.0), (0.5, 90.0)),  # ground, top surface 1.65 m below the camera
    ((-60.0, 60.0), (-30.0, 1.65), (35.0, 36.0)),  # wall across the road
    ((-5.0, -2.0), (-0.3, 1.65), (10.0, 14.0)),  # box on the left
    ((1.5, 3.5), (0.2, 1.65), (6.0, 8.0)),  # nearer box on the right
)


def raycast(origins: np.ndarray, directions: np.ndarray, boxes=SCENE_BOXES) -> np.ndarray:
    """Ray parameter ``s`` of the first hit (``origin + s * direction``), inf where nothing is hit."""
    origins = np.broadcast_to(origins, directions.shape)
    best = np.full(directions.shape[0], np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        for box in boxes:
            lo = np.array([b[0] for b in box])
            hi = np.array([b[1] for b in box])
            t1 = (lo - origins) / directions
            t2 = (hi - origins) / directions
            near = np.nanmax(np.minimum(t1, t2), axis=1)
            far = np.nanmin(np.maximum(t1, t2), axis=1)
            hit = (near <= far) & (near > 1e-6)
            best = np.where(hit & (near < best), near, best)
    return best


def camera_depth(K: np.ndarray, shape=(HEIGHT, WIDTH), origin=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Analytic z-depth [m] at every pixel centre of a camera at ``origin`` (0 where nothing is hit)."""
    height, width = shape
    rows, cols = np.mgrid[0:height, 0:width]
    pix = np.stack([cols.ravel(), rows.ravel(), np.ones(rows.size)], axis=1).astype(np.float64)
    directions = pix @ np.linalg.inv(K).T  # z component is 1, so s is the z-depth
    s = raycast(np.asarray(origin, dtype=np.float64), directions)
    return np.where(np.isfinite(s), s, 0).reshape(height, width).astype(np.float32)


def velodyne_scan(T_cam_lidar: np.ndarray, azimuth_step_deg: float = 0.09) -> np.ndarray:
    """A simulated 64-beam scan (+2 to -24.8 deg) of the scene, float32 ``(N, 4)`` in the LiDAR frame."""
    elevation = np.deg2rad(np.linspace(2.0, -24.8, 64))
    azimuth = np.deg2rad(np.arange(-50.0, 50.0, azimuth_step_deg))
    el, az = np.meshgrid(elevation, azimuth, indexing="ij")
    # Velodyne frame: x forward, y left, z up.
    dirs = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], axis=-1).reshape(-1, 3)
    R, t = T_cam_lidar[:3, :3], T_cam_lidar[:3, 3]
    s = raycast(t, dirs @ R.T)
    keep = np.isfinite(s)
    velo = dirs[keep] * s[keep, None]
    reflectance = np.full((velo.shape[0], 1), 0.5)
    return np.hstack([velo, reflectance]).astype(np.float32)


def kitti_calibration(tmp: Path) -> StereoCalibration:
    """Write the KITTI files into ``tmp`` and read them back as the calibration under test."""
    (tmp / "calib_cam_to_cam.txt").write_text(KITTI_CAM_TO_CAM)
    (tmp / "calib_velo_to_cam.txt").write_text(KITTI_VELO_TO_CAM)
    return read_kitti_calibration(tmp / "calib_cam_to_cam.txt", tmp / "calib_velo_to_cam.txt")


def stereo_images(depth: np.ndarray, focal_baseline: float, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A textured left image and the right image it implies (warped by the scene's disparity), uint8 RGB."""
    rng = np.random.default_rng(seed)
    height, width = depth.shape
    texture = cv2.resize(rng.integers(0, 255, (height // 4 + 1, width // 4 + 1, 3), dtype=np.uint8), (width, height))
    disparity = np.where(depth > 0, focal_baseline / np.maximum(depth, 1e-3), 0).astype(np.float32)
    cols = np.arange(width, dtype=np.float32)[None, :] + disparity
    rows = np.repeat(np.arange(height, dtype=np.float32)[:, None], width, axis=1)
    right = cv2.remap(texture, cols, rows, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    return texture, right


def write_png_rgb(path: Path, image: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    assert cv2.imwrite(str(path), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))


def write_depth_png(path: Path, depth: np.ndarray) -> None:
    """KITTI-convention uint16 depth PNG (metres x 256)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    codes = np.where(depth > 0, np.clip(np.rint(depth * 256), 1, 65535), 0).astype(np.uint16)
    assert cv2.imwrite(str(path), codes)
