"""LiDAR point files, projection into the left camera, z-buffer and see-through removal."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.io.calibration import StereoCalibration
from sdgdepth_cli.io.lidar import (
    ProjectedPoints,
    lidar_depth_map,
    project_points,
    read_points,
    remove_see_through,
    zbuffer,
)
from tests.fixtures.calibration import kitti_calibration
from tests.fixtures.datasets import analytic_depth, kitti_scan
from tests.fixtures.scene import HEIGHT, WIDTH

K = np.array([[100.0, 0, 20], [0, 100.0, 10], [0, 0, 1]])


def _rig(offset=(0.0, 0.0, 0.0)) -> StereoCalibration:
    T = np.eye(4)
    T[:3, 3] = offset
    return StereoCalibration(100.0, 0.5, K, T, "test rig")


def test_bin_points_round_trip(tmp_path):
    points = np.array([[1, 2, 3, 0.5], [4, 5, 6, 0.1], [np.nan, 0, 0, 0]], dtype=np.float32)
    points.tofile(tmp_path / "scan.bin")
    np.testing.assert_array_equal(read_points(tmp_path / "scan.bin"), points[:2, :3])


def test_bin_size_not_multiple_of_16_is_rejected(tmp_path):
    (tmp_path / "scan.bin").write_bytes(b"\0" * 36)
    with pytest.raises(InputError) as info:
        read_points(tmp_path / "scan.bin")
    assert str(info.value) == (
        f"{tmp_path / 'scan.bin'}: size 36 bytes is not a multiple of 16 (float32 x, y, z, reflectance per point)"
    )


@pytest.mark.parametrize(("name", "points", "problem"), [
    ("nan.bin", np.full((50, 4), np.nan, np.float32), "none of its 50 points is finite"),
    ("nan.npy", np.full((7, 3), np.inf), "none of its 7 points is finite"),
    ("empty.bin", np.zeros((0, 4), np.float32), "holds no points"),
])
def test_a_scan_without_a_finite_point_is_an_error(tmp_path, name, points, problem):
    path = tmp_path / name
    points.tofile(path) if name.endswith(".bin") else np.save(path, points)
    with pytest.raises(InputError, match=f"{name}: {problem}"):
        read_points(path)


@pytest.mark.parametrize("columns", [3, 4])
def test_npy_points(tmp_path, columns):
    points = np.arange(5 * columns, dtype=np.float64).reshape(5, columns)
    np.save(tmp_path / "p.npy", points)
    np.testing.assert_array_equal(read_points(tmp_path / "p.npy"), points[:, :3].astype(np.float32))


def test_npy_with_wrong_shape_is_rejected(tmp_path):
    np.save(tmp_path / "p.npy", np.zeros((5, 2)))
    with pytest.raises(InputError, match=r"p.npy: expected an N x 3 or N x 4 numeric point array"):
        read_points(tmp_path / "p.npy")


def test_projection_keeps_points_in_front_and_inside():
    points = np.array([
        [0.0, 0.0, 10.0],   # centre -> (20, 10)
        [1.0, 0.5, 10.0],   # (30, 15)
        [0.0, 0.0, -5.0],   # behind
        [0.0, 0.0, 0.05],   # closer than 0.1 m
        [10.0, 0.0, 10.0],  # right of the image
        [-2.04, 0.0, 10.0],  # u = -0.4 rounds to column 0
        [-2.06, 0.0, 10.0],  # u = -0.6 rounds to column -1: outside
    ])
    projected = project_points(points, _rig(), (20, 40))
    assert projected.cols.tolist() == [20, 30, 0]
    assert projected.rows.tolist() == [10, 15, 10]
    np.testing.assert_allclose(projected.depth, [10, 10, 10])


def test_projection_needs_K_and_T():
    calibration = StereoCalibration(100.0, 0.5, None, None, "calib.json")
    with pytest.raises(InputError, match="calib.json: no camera matrix K"):
        project_points(np.zeros((1, 3)), calibration, (10, 10))


def test_zbuffer_nearest_point_wins():
    projected = ProjectedPoints(
        rows=np.array([1, 1, 1, 0]), cols=np.array([2, 2, 2, 0]), depth=np.array([9.0, 3.0, 5.0, 7.0], np.float32)
    )
    depth = zbuffer(projected, (3, 4))
    assert depth[1, 2] == 3.0 and depth[0, 0] == 7.0
    assert np.count_nonzero(depth) == 2


def test_see_through_rule_on_a_box_in_front_of_a_wall():
    """A near point hides the far one beside it only when the LiDAR offset parallax exceeds 1 px."""
    depth = np.zeros((9, 9), np.float32)
    depth[4, 4] = 30.0  # background sample
    depth[3, 3] = 10.0  # near sample one pixel away: parallax 721.5 * 0.29 * (1/10 - 1/30) = 14 px
    depth[4, 8] = 29.0  # far from the near sample: kept
    out = remove_see_through(depth, 721.5, 0.29)
    assert out[4, 4] == 0 and out[3, 3] == 10.0 and out[4, 8] == 29.0
    # the same pair seen by a LiDAR 1 mm from the camera: parallax 0.05 px, nothing removed
    np.testing.assert_array_equal(remove_see_through(depth, 721.5, 0.001), depth)


def test_see_through_keeps_slanted_ground():
    """Neighbouring samples of a road differ by far less than 1 px of parallax: all kept."""
    rows = np.arange(200, 375)
    depth = np.zeros((375, 1242), np.float32)
    depth[rows, 600] = 721.5377 * 1.65 / (rows - 172.854)  # flat ground 1.65 m below the camera
    np.testing.assert_array_equal(remove_see_through(depth, 721.5377, 0.2855), depth)


@pytest.fixture(scope="module")
def kitti_scene(tmp_path_factory):
    calibration = kitti_calibration(tmp_path_factory.mktemp("calib"))
    return calibration, kitti_scan()[:, :3], analytic_depth()


def test_projected_scan_matches_analytic_depth(kitti_scene):
    calibration, points, truth = kitti_scene
    depth = lidar_depth_map(points, calibration, (HEIGHT, WIDTH))
    valid = depth > 0
    assert valid.sum() > 25000
    relative = np.abs(depth - truth) / np.maximum(truth, 1e-6)
    # Rounding to the pixel centre moves a point by at most half a pixel; on the ground and the
    # box tops that changes depth by well under 1 %.
    assert np.mean(relative[valid] < 0.01) > 0.99
    # Larger differences only where that half pixel crosses a depth edge of the scene.
    edge = cv2.dilate(truth, np.ones((3, 3))) > 1.05 * cv2.erode(truth, np.ones((3, 3)))
    assert not np.any(valid & (relative > 0.02) & ~edge)


def test_see_through_removal_on_synthetic_occluders(kitti_scene):
    """Without removal, wall/ground points show through the boxes; with it, none are left."""
    calibration, points, truth = kitti_scene
    raw = lidar_depth_map(points, calibration, (HEIGHT, WIDTH), remove_occluded=False)
    cleaned = lidar_depth_map(points, calibration, (HEIGHT, WIDTH), remove_occluded=True)

    def see_through(depth):
        valid = depth > 0
        return int(np.sum(depth[valid] > 1.05 * truth[valid]))

    assert see_through(raw) > 200
    assert see_through(cleaned) == 0
    correct = (raw > 0) & (np.abs(raw - truth) <= 0.01 * truth)
    kept = np.count_nonzero(correct & (cleaned > 0)) / np.count_nonzero(correct)
    assert kept > 0.99
