"""Writers of synthetic frames in the dataset layouts ``prepare`` reads (see LAYOUTS in the docs).

- ``kitti-raw``: ``ROOT/2011_09_26/{calib_cam_to_cam,calib_velo_to_cam}.txt`` and per drive
  ``image_02/data``, ``image_03/data`` (PNG) and ``velodyne_points/data`` (float32 x, y, z, refl).
- ``kitti-completion``: ``ROOT/<split>/<drive>/proj_depth/{velodyne_raw,groundtruth}/image_0{2,3}``
  (uint16 PNG, metres x 256) plus the raw images and calibration under ``ROOT/2011_09_26``.
- ``generic``: ``ROOT/{left,right}/<stem>.png``, ``ROOT/lidar/<stem>.bin``, ``ROOT/gt/<stem>.png``
  (dense depth) and ``ROOT/calib.json``.

A run of seed S writes drive ``2011_09_26_drive_<S mod 10000>_sync`` (generic: stems
``<S>_<frame>``), so runs with different seeds can share one root. Every file is written
atomically; :func:`frame_outputs` lists a frame's files so that a rerun can skip finished frames.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.io.atomic import write_bytes_atomic, write_text_atomic
from sdgdepth_cli.io.calibration import StereoCalibration, read_kitti_calibration
from sdgdepth_cli.io.images import write_rgb
from sdgdepth_cli.io.lidar import project_points, zbuffer
from sdgdepth_cli.io.maps import write_map
from sdgdepth_cli.synth.frame import SynthFrame
from sdgdepth_cli.synth.rig import DATE, KITTI_CAMERA_TX, Rig

LAYOUTS = ("kitti-raw", "kitti-completion", "generic")
SPLITS = ("train", "val")


def drive_name(seed: int) -> str:
    """The KITTI drive folder name of run ``seed``."""
    return f"{DATE}_drive_{seed % 10000:04d}_sync"


def frame_name(index: int) -> str:
    return f"{index:010d}"


def _fmt(values: np.ndarray | list[float]) -> str:
    return " ".join(f"{float(x):.6e}" for x in np.asarray(values, float).reshape(-1))


def cam_to_cam_text(rig: Rig) -> str:
    """``calib_cam_to_cam.txt`` in KITTI's format for the synthetic rig (rectified = raw)."""
    lines = ["calib_time: 09-Jan-2012 13:57:47", "corner_dist: 9.950000e-02"]
    for cam in range(4):
        size = [rig.width, rig.height]
        lines += [
            f"S_{cam:02d}: {_fmt(size)}",
            f"K_{cam:02d}: {_fmt(rig.K)}",
            f"D_{cam:02d}: {_fmt(np.zeros(5))}",
            f"R_{cam:02d}: {_fmt(np.eye(3))}",
            f"T_{cam:02d}: {_fmt([KITTI_CAMERA_TX[cam], 0.0, 0.0])}",
            f"S_rect_{cam:02d}: {_fmt(size)}",
            f"R_rect_{cam:02d}: {_fmt(np.eye(3))}",
            f"P_rect_{cam:02d}: {_fmt(rig.P_rect(cam))}",
        ]
    return "\n".join(lines) + "\n"


def velo_to_cam_text(rig: Rig) -> str:
    """``calib_velo_to_cam.txt`` in KITTI's format (KITTI 2011_09_26's R and T)."""
    T = rig.T_velo_to_cam
    return "\n".join([
        "calib_time: 15-Mar-2012 11:37:16",
        f"R: {_fmt(T[:3, :3])}",
        f"T: {_fmt(T[:3, 3])}",
        "delta_f: 0.000000e+00 0.000000e+00",
        "delta_c: 0.000000e+00 0.000000e+00",
    ]) + "\n"


def generic_calib(rig: Rig) -> dict[str, object]:
    """``calib.json`` of the generic layout: focal, baseline, left K and LiDAR -> left camera."""
    return {"fx": rig.fx, "baseline": rig.baseline, "K": rig.K.tolist(),
            "T_cam_lidar": rig.T_cam_velo(2).tolist()}


def _write_once(path: Path, text: str) -> None:
    """Write ``text`` unless ``path`` already holds it; a different calibration already there
    means the root holds frames of another image size, which must not be mixed."""
    if path.is_file():
        if path.read_text(encoding="utf-8") == text:
            return
        raise InputError(path, "already holds a different calibration (frames of another image "
                               "size?); write to a new folder")
    write_text_atomic(path, text)


def write_calibration(root: Path, layout: str, rig: Rig) -> None:
    """Write the layout's calibration file(s) (the same for every seed of one image size)."""
    if layout == "generic":
        _write_once(root / "calib.json", json.dumps(generic_calib(rig), indent=2) + "\n")
        return
    _write_once(root / DATE / "calib_cam_to_cam.txt", cam_to_cam_text(rig))
    _write_once(root / DATE / "calib_velo_to_cam.txt", velo_to_cam_text(rig))


def frame_outputs(root: Path, layout: str, seed: int, index: int, split: str = "train") -> dict[str, Path]:
    """The files one frame is written to, keyed by content."""
    if layout == "generic":
        stem = f"{seed}_{index:06d}"
        return {"left": root / "left" / f"{stem}.png", "right": root / "right" / f"{stem}.png",
                "lidar": root / "lidar" / f"{stem}.bin", "gt": root / "gt" / f"{stem}.png"}
    drive, name = drive_name(seed), frame_name(index)
    raw = root / DATE / drive
    outputs = {"left": raw / "image_02" / "data" / f"{name}.png",
               "right": raw / "image_03" / "data" / f"{name}.png"}
    if layout == "kitti-raw":
        outputs["lidar"] = raw / "velodyne_points" / "data" / f"{name}.bin"
        return outputs
    proj = root / split / drive / "proj_depth"
    for cam in ("image_02", "image_03"):
        outputs[f"velodyne_raw_{cam}"] = proj / "velodyne_raw" / cam / f"{name}.png"
        outputs[f"groundtruth_{cam}"] = proj / "groundtruth" / cam / f"{name}.png"
    return outputs


def written_calibration(root: Path) -> StereoCalibration:
    """The calibration of a KITTI-layout root as ``prepare`` reads it (from the written files,
    so with their 7 significant digits)."""
    return read_kitti_calibration(root / DATE / "calib_cam_to_cam.txt", root / DATE / "calib_velo_to_cam.txt")


def sparse_lidar_depth(points: np.ndarray, calibration: StereoCalibration, shape: tuple[int, int],
                       camera: int = 2) -> np.ndarray:
    """The scan (N, >=3) projected into rectified camera 2 (left) or 3 (right), nearest point
    per pixel, (H, W) float32, with ``prepare``'s projection. Like KITTI's ``velodyne_raw`` it
    keeps the points the LiDAR sees past foreground edges (``prepare`` removes those from raw
    scans, not from these maps)."""
    if camera == 3:
        to_right = np.eye(4)
        to_right[0, 3] = -calibration.baseline_m
        calibration = dataclasses.replace(calibration, T_cam_lidar=to_right @ calibration.T_cam_lidar)
    return zbuffer(project_points(points, calibration, shape), shape)


def write_frame(root: Path, layout: str, frame: SynthFrame, rig: Rig, split: str = "train") -> None:
    """Write ``frame`` into ``root`` in ``layout`` (after :func:`write_calibration`)."""
    out = frame_outputs(root, layout, frame.seed, frame.index, split)
    write_rgb(out["left"], frame.left)
    write_rgb(out["right"], frame.right)
    if "lidar" in out:
        write_bytes_atomic(out["lidar"], np.ascontiguousarray(frame.points, "<f4").tobytes())
    if layout == "generic":
        write_map(out["gt"], frame.depth_left)
    if layout == "kitti-completion":
        calibration = written_calibration(root)
        for cam, gt in ((2, frame.semidense_left), (3, frame.semidense_right)):
            sparse = sparse_lidar_depth(frame.points, calibration, (rig.height, rig.width), cam)
            write_map(out[f"velodyne_raw_image_0{cam}"], sparse)
            write_map(out[f"groundtruth_image_0{cam}"], gt)
