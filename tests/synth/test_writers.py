"""The layouts synth writes: file names, calibration contents, formats, resuming."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.io.maps import read_map
from sdgdepth_cli.synth.frame import render_frame
from sdgdepth_cli.synth.rig import KITTI_FX, Rig
from sdgdepth_cli.synth.writers import (
    cam_to_cam_text,
    frame_outputs,
    sparse_lidar_depth,
    velo_to_cam_text,
    write_calibration,
    write_frame,
    written_calibration,
)

RIG = Rig(width=160, height=64)


def _values(text: str, key: str) -> np.ndarray:
    for line in text.splitlines():
        if line.startswith(key + ":"):
            return np.array([float(x) for x in line.split(":", 1)[1].split()])
    raise KeyError(key)


def test_cam_to_cam_has_kitti_keys_and_rig_geometry() -> None:
    text = cam_to_cam_text(Rig())
    keys = [line.split(":")[0] for line in text.splitlines()]
    assert keys[:2] == ["calib_time", "corner_dist"]
    for cam in range(4):
        for key in ("S", "K", "D", "R", "T", "S_rect", "R_rect", "P_rect"):
            assert f"{key}_{cam:02d}" in keys
    p2, p3 = _values(text, "P_rect_02").reshape(3, 4), _values(text, "P_rect_03").reshape(3, 4)
    assert p2[0, 0] == pytest.approx(KITTI_FX)
    assert p2[0, 2] == pytest.approx(609.5593) and p2[1, 2] == pytest.approx(172.854)
    assert (p2[0, 3] - p3[0, 3]) / p2[0, 0] == pytest.approx(0.5327, abs=1e-3)
    assert list(_values(text, "S_rect_02")) == [1242, 375]


def test_velo_to_cam_is_kittis() -> None:
    text = velo_to_cam_text(Rig())
    assert _values(text, "T") == pytest.approx([-4.069766e-03, -7.631618e-02, -2.717806e-01])
    assert _values(text, "R")[0] == pytest.approx(7.533745e-03)
    assert "delta_f" in text and "delta_c" in text


def test_kitti_completion_files(tmp_path: Path) -> None:
    frame = render_frame(21, 4, RIG)
    write_calibration(tmp_path, "kitti-completion", RIG)
    write_frame(tmp_path, "kitti-completion", frame, RIG, split="val")
    out = frame_outputs(tmp_path, "kitti-completion", 21, 4, "val")
    drive = "2011_09_26_drive_0021_sync"
    assert out["groundtruth_image_02"] == (
        tmp_path / "val" / drive / "proj_depth" / "groundtruth" / "image_02" / "0000000004.png")
    assert out["left"] == tmp_path / "2011_09_26" / drive / "image_02" / "data" / "0000000004.png"
    assert all(p.is_file() for p in out.values())
    gt = read_map(out["groundtruth_image_02"])
    assert np.allclose(gt, frame.semidense_left, atol=1 / 256)
    sparse = read_map(out["velodyne_raw_image_02"])
    calibration = written_calibration(tmp_path)
    shape = (RIG.height, RIG.width)
    assert np.allclose(sparse, sparse_lidar_depth(frame.points, calibration, shape, 2), atol=1 / 256)
    # The right camera's scan map is the same scan seen from camera 3: shifted by the disparity.
    right = read_map(out["velodyne_raw_image_03"])
    assert np.allclose(right, sparse_lidar_depth(frame.points, calibration, shape, 3), atol=1 / 256)
    assert not np.array_equal(right > 0, sparse > 0)
    left = cv2.cvtColor(cv2.imread(str(out["left"])), cv2.COLOR_BGR2RGB)
    assert np.array_equal(left, frame.left)


def test_generic_files_and_calib(tmp_path: Path) -> None:
    frame = render_frame(2, 0, RIG)
    write_calibration(tmp_path, "generic", RIG)
    write_frame(tmp_path, "generic", frame, RIG)
    out = frame_outputs(tmp_path, "generic", 2, 0)
    assert sorted(p.relative_to(tmp_path).as_posix() for p in out.values()) == [
        "gt/2_000000.png", "left/2_000000.png", "lidar/2_000000.bin", "right/2_000000.png"]
    calib = json.loads((tmp_path / "calib.json").read_text())
    assert calib["fx"] == pytest.approx(RIG.fx) and calib["baseline"] == pytest.approx(RIG.baseline)
    points = np.fromfile(out["lidar"], "<f4").reshape(-1, 4)
    K, T = np.array(calib["K"]), np.array(calib["T_cam_lidar"])
    cam = (np.c_[points[:, :3], np.ones(len(points))] @ T.T)[:, :3]
    front = cam[:, 2] > 1
    uvw = cam[front] @ K.T
    u, v = np.rint(uvw[:, 0] / uvw[:, 2]).astype(int), np.rint(uvw[:, 1] / uvw[:, 2]).astype(int)
    inside = (u >= 0) & (u < RIG.width) & (v >= 0) & (v < RIG.height)
    gt = read_map(out["gt"])
    z = cam[front][inside, 2]
    assert np.median(np.abs(gt[v[inside], u[inside]] - z) / z) < 0.01


def test_calibration_of_another_size_is_refused(tmp_path: Path) -> None:
    write_calibration(tmp_path, "kitti-raw", RIG)
    write_calibration(tmp_path, "kitti-raw", RIG)  # same rig: fine
    with pytest.raises(InputError, match="calib_cam_to_cam.txt: already holds a different calibration"):
        write_calibration(tmp_path, "kitti-raw", Rig(width=320, height=128))
