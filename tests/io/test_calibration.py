"""Calibration readers: KITTI raw, KITTI cropped intrinsics, Virtual KITTI 2, MS2 calib.npy, generic calib.json."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.io.calibration import (
    read_calib_json,
    read_intrinsics_txt,
    read_kitti_calibration,
    read_ms2_calibration,
    read_vkitti2_calibration,
)
from tests.fixtures.calibration import write_kitti_calib
from tests.fixtures.datasets import MS2_K, write_ms2_calib, write_vkitti2


def _homogeneous(points):
    return np.hstack([points, np.ones((len(points), 1))])


def test_kitti_focal_baseline_and_intrinsics(tmp_path):
    write_kitti_calib(tmp_path)
    calibration = read_kitti_calibration(tmp_path / "calib_cam_to_cam.txt")
    assert calibration.focal_px == 721.5377
    assert calibration.baseline_m == pytest.approx((44.85728 + 339.5242) / 721.5377, rel=1e-12)
    assert calibration.baseline_m == pytest.approx(0.5327, abs=1e-4)
    np.testing.assert_array_equal(calibration.K, [[721.5377, 0, 609.5593], [0, 721.5377, 172.854], [0, 0, 1]])
    assert calibration.T_cam_lidar is None


def test_kitti_lidar_transform_reproduces_devkit_projection(tmp_path):
    """K @ T_cam_lidar must equal P_rect_02 @ R_rect_00 @ [R|T], the KITTI devkit's formula."""
    write_kitti_calib(tmp_path)
    calibration = read_kitti_calibration(tmp_path / "calib_cam_to_cam.txt", tmp_path / "calib_velo_to_cam.txt")
    P2 = np.array([721.5377, 0, 609.5593, 44.85728, 0, 721.5377, 172.854, 0.2163791, 0, 0, 1, 0.002745884]).reshape(3, 4)
    R_rect = np.eye(4)
    R_rect[:3, :3] = np.array([9.999239e-01, 9.837760e-03, -7.445048e-03, -9.869795e-03, 9.999421e-01,
                               -4.278459e-03, 7.402527e-03, 4.351614e-03, 9.999631e-01]).reshape(3, 3)
    T_velo = np.eye(4)
    T_velo[:3, :3] = np.array([7.533745e-03, -9.999714e-01, -6.166020e-04, 1.480249e-02, 7.280733e-04,
                               -9.998902e-01, 9.998621e-01, 7.523790e-03, 1.480755e-02]).reshape(3, 3)
    T_velo[:3, 3] = [-4.069766e-03, -7.631618e-02, -2.717806e-01]
    points = np.array([[10.0, 1.0, -1.0], [25.0, -4.0, 0.5], [6.0, 0.0, -1.6]])
    expected = (P2 @ R_rect @ T_velo @ _homogeneous(points).T).T
    ours = (calibration.K @ (calibration.T_cam_lidar @ _homogeneous(points).T)[:3]).T
    np.testing.assert_allclose(ours, expected, rtol=1e-9)
    # z in camera 2 is the depth the devkit's third row gives
    np.testing.assert_allclose((calibration.T_cam_lidar @ _homogeneous(points).T)[2], expected[:, 2], rtol=1e-9)
    assert calibration.lidar_offset_m == pytest.approx(0.2855, abs=1e-3)


def test_missing_kitti_calibration_names_the_file(tmp_path):
    with pytest.raises(InputError, match=r"calib_cam_to_cam.txt: calibration file not found"):
        read_kitti_calibration(tmp_path / "calib_cam_to_cam.txt")


@pytest.mark.parametrize(
    ("text", "problem"),
    [
        ("P_rect_02: 1 2 3\n", "'P_rect_02' needs 12 finite numbers, got 3"),
        ("P_rect_02: 7.2e+02 0 6e+02 4.4e+01 0 7.2e+02 1.7e+02 0 0 0 1 0\n", "no 'P_rect_03' entry"),
        ("P_rect_02: a b c\n", "'P_rect_02' has non-numeric values"),
        ("P_rect_02: 7.2e+02 0 nan 4.4e+01 0 7.2e+02 1.7e+02 0 0 0 1 0\n",
         "'P_rect_02' needs 12 finite numbers, but number 3 is nan"),
    ],
)
def test_malformed_kitti_calibration_is_one_line_error(tmp_path, text, problem):
    path = tmp_path / "calib_cam_to_cam.txt"
    path.write_text(text)
    with pytest.raises(InputError) as info:
        read_kitti_calibration(path)
    assert str(info.value) == f"{path}: {problem}"


def test_right_camera_on_the_left_is_rejected(tmp_path):
    path = tmp_path / "calib_cam_to_cam.txt"
    path.write_text("P_rect_02: 700 0 600 -300 0 700 170 0 0 0 1 0\nP_rect_03: 700 0 600 40 0 700 170 0 0 0 1 0\n")
    with pytest.raises(InputError, match="baseline must be positive"):
        read_kitti_calibration(path)


def test_cropped_intrinsics(tmp_path):
    path = tmp_path / "k.txt"
    path.write_text("7.215377e+02 0.000000e+00 5.965593e+02 0.000000e+00 7.215377e+02 1.498540e+02 0 0 1\n")
    np.testing.assert_allclose(read_intrinsics_txt(path)[:2, 2], [596.5593, 149.854])
    path.write_text("1 2 3\n")
    with pytest.raises(InputError, match="k.txt: intrinsics must be 9 finite numbers"):
        read_intrinsics_txt(path)


def test_vkitti2_baseline_from_camera_centres(tmp_path):
    write_vkitti2(tmp_path, scenes=(("Scene01", "clone"),), frames=3)
    base = tmp_path / "Scene01" / "clone"
    table = read_vkitti2_calibration(base / "intrinsic.txt", base / "extrinsic.txt")
    assert sorted(table) == [0, 1, 2]
    for calibration in table.values():
        assert calibration.baseline_m == pytest.approx(0.532725, abs=1e-9)
        assert calibration.focal_px == 725.0087
        np.testing.assert_allclose(calibration.K[:2, 2], [620.5, 187.0])


def test_vkitti2_bad_row_names_file_and_line(tmp_path):
    write_vkitti2(tmp_path, scenes=(("Scene01", "clone"),), frames=1)
    base = tmp_path / "Scene01" / "clone"
    (base / "intrinsic.txt").write_text("frame cameraID K[0,0] K[1,1] K[0,2] K[1,2]\n0 0 725 725 620.5\n")
    with pytest.raises(InputError, match=r"intrinsic.txt:2: expected 6 columns, got 5"):
        read_vkitti2_calibration(base / "intrinsic.txt", base / "extrinsic.txt")


def test_calib_json_full_and_minimal(tmp_path):
    T = np.eye(4)
    T[:3, 3] = [0.1, -0.2, 0.3]
    path = tmp_path / "calib.json"
    path.write_text(json.dumps({"fx": 500.0, "baseline": 0.12, "K": [[500, 0, 320], [0, 500, 240], [0, 0, 1]],
                                "T_cam_lidar": T.tolist()}))
    calibration = read_calib_json(path)
    assert (calibration.focal_px, calibration.baseline_m) == (500.0, 0.12)
    assert calibration.focal_baseline == pytest.approx(60.0)
    np.testing.assert_array_equal(calibration.T_cam_lidar, T)
    path.write_text(json.dumps({"fx": 500.0, "baseline": 0.12}))
    minimal = read_calib_json(path)
    assert minimal.K is None and minimal.T_cam_lidar is None


@pytest.mark.parametrize(
    ("data", "problem"),
    [
        ({"fx": 500}, "missing 'baseline' (metres)"),
        ({"baseline": 0.1}, "missing 'fx' (pixels)"),
        ({"fx": 500, "baseline": 0.1, "K": [[400, 0, 1], [0, 400, 1], [0, 0, 1]]}, "'fx' (500.0) and K[0][0] (400.0) disagree"),
        ({"fx": 500, "baseline": 0.1, "T_cam_lidar": [[1, 0, 0], [0, 1, 0]]}, "T_cam_lidar must be a finite 4x4"),
        ({"fx": 500, "baseline": 0.1, "focal": 3}, "unknown key(s) focal"),
        ({"fx": 500, "baseline": -0.1}, "baseline must be positive"),
        ({"fx": True, "baseline": 0.3}, "'fx' must be a finite number, got True"),
        ({"fx": 500, "baseline": False}, "'baseline' must be a finite number, got False"),
        ({"fx": "500", "baseline": 0.3}, "'fx' must be a finite number, got '500'"),
        ({"fx": 1e308, "baseline": 0.3}, "focal length 1e+308 px is outside the plausible range 1 to 100000 px"),
        ({"fx": 0.5, "baseline": 0.3}, "focal length 0.5 px is outside the plausible range 1 to 100000 px"),
        ({"fx": 500, "baseline": 1e-30}, "baseline 1e-30 m is outside the plausible range 0.001 to 10 m"),
        ({"fx": 500, "baseline": 50}, "baseline 50 m is outside the plausible range 0.001 to 10 m"),
        ({"baseline": 0.3, "K": [[True, 0, 1], [0, 1, 1], [0, 0, 1]]}, "'K' entries must be a finite number, got True"),
        ({"fx": 500, "baseline": 0.3, "K": "eye"}, "'K' must be a list of rows of numbers"),
    ],
)
def test_calib_json_errors_name_the_file(tmp_path, data, problem):
    path = tmp_path / "calib.json"
    path.write_text(json.dumps(data))
    with pytest.raises(InputError) as info:
        read_calib_json(path)
    assert str(info.value).startswith(f"{path}: ") and problem in str(info.value)



def test_ms2_focal_from_K_rgbL_and_baseline_from_T_rgbR_in_millimetres(tmp_path):
    write_ms2_calib(tmp_path / "calib.npy")
    calibration = read_ms2_calibration(tmp_path / "calib.npy")
    assert calibration.focal_px == MS2_K[0, 0]
    assert calibration.baseline_m == pytest.approx(0.2997, rel=1e-12)
    np.testing.assert_array_equal(calibration.K, MS2_K)
    assert calibration.T_cam_lidar is None and calibration.source == str(tmp_path / "calib.npy")
    for T in (np.array([299.7, 0.4, 1.0]), np.array([[-299.7, 0.4, 1.0]], dtype=np.float32)):
        write_ms2_calib(tmp_path / "flat.npy", T_rgbR=T)
        assert read_ms2_calibration(tmp_path / "flat.npy").baseline_m == pytest.approx(0.2997, rel=1e-6)


def test_ms2_calibration_problems_name_the_file(tmp_path):
    path = tmp_path / "calib.npy"
    with pytest.raises(InputError, match=f"^{path}: file not found$"):
        read_ms2_calibration(path)
    np.save(path, {"K_rgbL": MS2_K, "T_thrR": np.zeros(3)})
    with pytest.raises(InputError, match=r"no 'T_rgbR' entry \(keys: K_rgbL, T_thrR\)"):
        read_ms2_calibration(path)
    write_ms2_calib(path, K=np.eye(4))
    with pytest.raises(InputError, match=r"'K_rgbL' must be 3x3, got shape \(4, 4\)"):
        read_ms2_calibration(path)
    write_ms2_calib(path, T_rgbR=np.zeros(2))
    with pytest.raises(InputError, match="'T_rgbR' must hold 3 values"):
        read_ms2_calibration(path)
    write_ms2_calib(path, T_rgbR=np.zeros((3, 1)))
    with pytest.raises(InputError, match="baseline must be positive"):
        read_ms2_calibration(path)
    np.save(path, {"K_rgbL": "intrinsics", "T_rgbR": np.zeros(3)})
    with pytest.raises(InputError, match="must be numeric arrays"):
        read_ms2_calibration(path)


def test_a_calibration_file_that_is_not_utf8_names_the_file(tmp_path):
    path = tmp_path / "calib_cam_to_cam.txt"
    path.write_bytes(b"P_rect_02: \xff\xfe 1 2 3\n")
    with pytest.raises(InputError, match=r"calib_cam_to_cam.txt: not a UTF-8 text calibration file \(byte 0xff"):
        read_kitti_calibration(path)
