"""Writers of small datasets in each layout's exact folder and file names, from the synthetic scene.

Content comes from :mod:`tests.synthetic_scene`, so tests can compare what ``prepare`` writes
with the scene's analytic depth.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import cv2
import numpy as np

from tests.synthetic_scene import (
    HEIGHT,
    KITTI_CAM_TO_CAM,
    KITTI_VELO_TO_CAM,
    WIDTH,
    camera_depth,
    stereo_images,
    velodyne_scan,
    write_depth_png,
    write_png_rgb,
)
from sdgdepth_cli.io.calibration import read_kitti_calibration

DATE = "2011_09_26"
KITTI_K = np.array([[721.5377, 0, 609.5593], [0, 721.5377, 172.854], [0, 0, 1]])
CROP_W, CROP_H = 1216, 352
CROP_X, CROP_Y = (WIDTH - CROP_W) // 2, HEIGHT - CROP_H  # KITTI's cropped val: bottom, centred
VKITTI2_K = np.array([[725.0087, 0, 620.5], [0, 725.0087, 187.0], [0, 0, 1]])
VKITTI2_BASELINE = 0.532725


@lru_cache(maxsize=4)
def _depth(K_key: tuple[float, ...], shape: tuple[int, int]) -> np.ndarray:
    return camera_depth(np.array(K_key).reshape(3, 3), shape)


def analytic_depth(K: np.ndarray = KITTI_K, shape: tuple[int, int] = (HEIGHT, WIDTH)) -> np.ndarray:
    """The scene's z-depth at each pixel centre of a camera with intrinsics ``K`` (cached)."""
    return _depth(tuple(np.asarray(K, dtype=float).ravel()), shape).copy()


@lru_cache(maxsize=1)
def kitti_scan() -> np.ndarray:
    """The simulated Velodyne scan of the scene with KITTI 2011_09_26's calibration, (N, 4) float32."""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        write_kitti_calib(Path(tmp))
        calibration = read_kitti_calibration(Path(tmp) / "calib_cam_to_cam.txt", Path(tmp) / "calib_velo_to_cam.txt")
    return velodyne_scan(calibration.T_cam_lidar)


def write_kitti_calib(date_dir: Path) -> None:
    date_dir.mkdir(parents=True, exist_ok=True)
    (date_dir / "calib_cam_to_cam.txt").write_text(KITTI_CAM_TO_CAM)
    (date_dir / "calib_velo_to_cam.txt").write_text(KITTI_VELO_TO_CAM)


def write_kitti_raw_drive(root: Path, drive_number: int = 1, frames: int = 2, velodyne: bool = True) -> Path:
    """``root/<date>/<date>_drive_<NNNN>_sync`` with images and Velodyne scans; returns the drive folder."""
    write_kitti_calib(root / DATE)
    drive = root / DATE / f"{DATE}_drive_{drive_number:04d}_sync"
    depth = analytic_depth()
    left, right = stereo_images(depth, 721.5377 * (44.85728 + 339.5242) / 721.5377)
    for index in range(frames):
        stem = f"{index:010d}"
        write_png_rgb(drive / "image_02" / "data" / f"{stem}.png", left)
        write_png_rgb(drive / "image_03" / "data" / f"{stem}.png", right)
        if velodyne:
            (drive / "velodyne_points" / "data").mkdir(parents=True, exist_ok=True)
            kitti_scan().tofile(drive / "velodyne_points" / "data" / f"{stem}.bin")
    return drive


def sparse_from(depth: np.ndarray, keep_every: int, seed: int = 0) -> np.ndarray:
    """A sparse depth map keeping about 1/``keep_every`` of the valid pixels (LiDAR-like hint)."""
    rng = np.random.default_rng(seed)
    return np.where(rng.integers(0, keep_every, depth.shape) == 0, depth, 0).astype(np.float32)


def write_kitti_completion(root: Path, raw_root: Path | None = None, frames: int = 2) -> dict[str, Path]:
    """A depth-completion root with a train and a val drive, raw images + calib (under ``raw_root`` or ``root``)."""
    raw_root = raw_root or root
    depth = analytic_depth()
    written = {}
    for split, number in (("train", 1), ("val", 2)):
        drive_name = f"{DATE}_drive_{number:04d}_sync"
        write_kitti_raw_drive(raw_root, number, frames=frames + 5, velodyne=False)
        base = root / split / drive_name / "proj_depth"
        for index in range(5, 5 + frames):  # KITTI's annotations skip the first and last 5 frames
            stem = f"{index:010d}"
            write_depth_png(base / "velodyne_raw" / "image_02" / f"{stem}.png", sparse_from(depth, 20, index))
            write_depth_png(base / "groundtruth" / "image_02" / f"{stem}.png", sparse_from(depth, 3, 100 + index))
            write_depth_png(base / "velodyne_raw" / "image_03" / f"{stem}.png", sparse_from(depth, 20, 50 + index))
        written[split] = base
    return written


def write_val_selection_cropped(root: Path, raw_root: Path | None = None, frames: int = 2, right: bool = True) -> Path:
    """``val_selection_cropped`` (image, velodyne_raw, groundtruth_depth, intrinsics) of drive 0002."""
    raw_root = raw_root or root
    drive_name = f"{DATE}_drive_0002_sync"
    drive = write_kitti_raw_drive(raw_root, 2, frames=frames, velodyne=False)
    if not right:
        for path in (drive / "image_03" / "data").glob("*.png"):
            path.unlink()
    folder = root / "val_selection_cropped"
    depth = analytic_depth()[CROP_Y:, CROP_X : CROP_X + CROP_W]
    K = KITTI_K.copy()
    K[0, 2] -= CROP_X
    K[1, 2] -= CROP_Y
    for index in range(frames):
        number = f"{index:010d}"
        left = cv2.imread(str(drive / "image_02" / "data" / f"{number}.png"))[CROP_Y:, CROP_X : CROP_X + CROP_W]
        (folder / "image").mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(folder / "image" / f"{drive_name}_image_{number}_image_02.png"), left)
        write_depth_png(folder / "velodyne_raw" / f"{drive_name}_velodyne_raw_{number}_image_02.png", sparse_from(depth, 20))
        write_depth_png(folder / "groundtruth_depth" / f"{drive_name}_groundtruth_depth_{number}_image_02.png", sparse_from(depth, 3))
        (folder / "intrinsics").mkdir(parents=True, exist_ok=True)
        text = " ".join(f"{v:.6e}" for v in K.ravel())
        (folder / "intrinsics" / f"{drive_name}_image_{number}_image_02.txt").write_text(text + "\n")
    return folder


def write_vkitti2(root: Path, scenes=(("Scene01", "clone"), ("Scene06", "fog")), frames: int = 2) -> None:
    """Virtual KITTI 2 variations with jpg images, centimetre depth PNGs and the calibration tables."""
    depth = analytic_depth(VKITTI2_K)
    left, right = stereo_images(depth, 725.0087 * VKITTI2_BASELINE)
    codes = np.where(depth > 0, np.rint(depth * 100), 65535).astype(np.uint16)
    codes[:20, :] = 65535  # sky
    for scene, variation in scenes:
        base = root / scene / variation
        intrinsic = ["frame cameraID K[0,0] K[1,1] K[0,2] K[1,2]"]
        extrinsic = ["frame cameraID r1,1 r1,2 r1,3 t1 r2,1 r2,2 r2,3 t2 r3,1 r3,2 r3,3 t3 0 0 0 1"]
        for index in range(frames):
            number = f"{index:05d}"
            for camera, image in ((0, left), (1, right)):
                path = base / "frames" / "rgb" / f"Camera_{camera}" / f"rgb_{number}.jpg"
                path.parent.mkdir(parents=True, exist_ok=True)
                cv2.imwrite(str(path), cv2.cvtColor(image, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 95])
                intrinsic.append(f"{index} {camera} 725.0087 725.0087 620.5 187")
                # World-to-camera; the rig drives forward along z, camera 1 is 0.532725 m to the right.
                tx = -VKITTI2_BASELINE * camera
                extrinsic.append(f"{index} {camera} 1 0 0 {tx:.6f} 0 1 0 0 0 0 1 {-0.8 * index:.6f} 0 0 0 1")
            depth_path = base / "frames" / "depth" / "Camera_0" / f"depth_{number}.png"
            depth_path.parent.mkdir(parents=True, exist_ok=True)
            cv2.imwrite(str(depth_path), codes)
        (base / "intrinsic.txt").write_text("\n".join(intrinsic) + "\n")
        (base / "extrinsic.txt").write_text("\n".join(extrinsic) + "\n")


GENERIC_K = np.array([[400.0, 0, 160.0], [0, 400.0, 120.0], [0, 0, 1]])
GENERIC_SHAPE = (240, 320)
# LiDAR 10 cm above and 20 cm behind the camera, axes x forward, y left, z up.
GENERIC_T = np.array([[0, -1, 0, 0], [0, 0, -1, -0.1], [1, 0, 0, -0.2], [0, 0, 0, 1]], dtype=float)


def write_generic(root: Path, kinds=("bin", "npy", "png")) -> dict[str, np.ndarray]:
    """A custom rig: one frame per LiDAR kind, named ``frame_<kind>``; returns analytic depth per stem."""
    import json

    from tests.synthetic_scene import velodyne_scan

    depth = analytic_depth(GENERIC_K, GENERIC_SHAPE)
    left, right = stereo_images(depth, 400.0 * 0.3)
    scan = velodyne_scan(GENERIC_T)
    (root / "calib.json").parent.mkdir(parents=True, exist_ok=True)
    (root / "calib.json").write_text(json.dumps({"fx": 400.0, "baseline": 0.3, "K": GENERIC_K.tolist(),
                                                 "T_cam_lidar": GENERIC_T.tolist()}))
    truth = {}
    for kind in kinds:
        stem = f"frame_{kind}"
        write_png_rgb(root / "left" / f"{stem}.png", left)
        write_png_rgb(root / "right" / f"{stem}.png", right)
        (root / "lidar").mkdir(parents=True, exist_ok=True)
        if kind == "bin":
            scan.tofile(root / "lidar" / f"{stem}.bin")
        elif kind == "npy":
            np.save(root / "lidar" / f"{stem}.npy", scan[:, :3].astype(np.float64))
        else:
            write_depth_png(root / "lidar" / f"{stem}.png", sparse_from(depth, 10))
        write_depth_png(root / "gt" / f"{stem}.png", depth)
        truth[stem] = depth
    return truth


MS2_TEST_SEQUENCE = "_2021-08-13-16-08-46"
MS2_TRAIN_SEQUENCES = ("_2021-08-06-11-23-45", "_2021-08-13-16-14-48", "_2021-08-13-16-31-10", "_2021-08-13-17-06-04")
MS2_K = np.array([[64.0, 0, 31.5], [0, 64.0, 23.5], [0, 0, 1]])
MS2_SHAPE = (48, 64)
MS2_T_RGBR_MM = np.array([[-299.7], [0.42], [-1.3]])  # right RGB camera translation, millimetres
MS2_BASELINE_M = 0.2997


def write_ms2_calib(path: Path, K: np.ndarray = MS2_K, T_rgbR: np.ndarray = MS2_T_RGBR_MM) -> None:
    """An MS2 ``calib.npy``: ``np.save`` of a dict with the RGB pair and, as in MS2, other cameras."""
    path.parent.mkdir(parents=True, exist_ok=True)
    np.save(path, {"K_rgbL": K, "K_rgbR": K.copy(), "R_rgbR": np.eye(3), "T_rgbR": T_rgbR,
                   "K_thrL": np.diag([400.0, 400.0, 1.0]), "T_thrR": np.array([[-250.1], [0.0], [0.0]])})


def _encoded_png(image: np.ndarray) -> bytes:
    ok, data = cv2.imencode(".png", image)
    assert ok
    return data.tobytes()


def write_ms2(root: Path, frames: dict[str, int], content: bool = True) -> dict[str, list[str]]:
    """MS2 sequences ``{sequence: image count}`` under ``root``; returns the image names per sequence.

    ``content=False`` writes empty left images only (enough for frame listing); otherwise every
    frame gets the same textured stereo pair of the analytic scene, a sparse hint and a filtered
    GT (a copy of the scene depth with holes), and each sequence its ``calib.npy``.
    """
    names = {}
    if content:
        depth = analytic_depth(MS2_K, MS2_SHAPE)
        left, right = stereo_images(depth, MS2_K[0, 0] * MS2_BASELINE_M)
        files = {"left": _encoded_png(cv2.cvtColor(left, cv2.COLOR_RGB2BGR)),
                 "right": _encoded_png(cv2.cvtColor(right, cv2.COLOR_RGB2BGR))}
        for kind, values in (("depth", sparse_from(depth, 6, 1)), ("depth_filtered", sparse_from(depth, 2, 2))):
            files[kind] = _encoded_png(np.where(values > 0, np.rint(values * 256), 0).astype(np.uint16))
    for sequence, count in frames.items():
        sync, proj = root / "sync_data" / sequence / "rgb", root / "proj_depth" / sequence / "rgb"
        names[sequence] = [f"{index:06d}.png" for index in range(count)]
        folders = {"left": sync / "img_left"}
        if content:
            folders |= {"right": sync / "img_right", "depth": proj / "depth", "depth_filtered": proj / "depth_filtered"}
            write_ms2_calib(root / "sync_data" / sequence / "calib.npy")
        for folder in folders.values():
            folder.mkdir(parents=True, exist_ok=True)
        for name in names[sequence]:
            for kind, folder in folders.items():
                (folder / name).write_bytes(files[kind] if content else b"")
    return names
