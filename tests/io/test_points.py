"""Point clouds: back-projected points land on their pixels again, and another reader loads our PLY files."""

from __future__ import annotations

import numpy as np
import pytest
from plyfile import PlyData

from sdgdepth_cli.io.manifest import read_manifest
from sdgdepth_cli.io.maps import read_map
from sdgdepth_cli.io.points import depth_to_points, image_centre, to_lidar_frame, write_point_cloud
from tests.fixtures.cli import run_cli
from tests.fixtures.frames import write_ramp_frames


def _depth(shape=(24, 36), seed=0):
    rng = np.random.default_rng(seed)
    depth = rng.uniform(2, 40, shape).astype(np.float32)
    depth[rng.random(shape) < 0.3] = 0  # pixels without a value give no point
    return depth


def test_points_project_back_onto_their_pixels():
    depth, focal, centre = _depth(), 250.0, (17.3, 11.8)
    points = depth_to_points(depth, focal, centre)
    rows, cols = np.nonzero(depth > 0)
    assert len(points) == len(rows)
    np.testing.assert_allclose(focal * points[:, 0] / points[:, 2] + centre[0], cols, atol=1e-3)
    np.testing.assert_allclose(focal * points[:, 1] / points[:, 2] + centre[1], rows, atol=1e-3)
    np.testing.assert_allclose(points[:, 2], depth[rows, cols])


@pytest.mark.parametrize("principal_point", [(17.0, 11.0), None])
def test_plyfile_reads_our_cloud_with_its_colours(tmp_path, principal_point):
    depth = _depth()
    left = np.random.default_rng(1).integers(0, 256, (*depth.shape, 3), dtype=np.uint8)
    count = write_point_cloud(tmp_path / "f.ply", depth, left, 250.0, principal_point)
    ply = PlyData.read(str(tmp_path / "f.ply"))
    vertex = ply["vertex"]
    assert count == vertex.count == int(np.count_nonzero(depth))
    expected = depth_to_points(depth, 250.0, principal_point or image_centre(*depth.shape))
    np.testing.assert_array_equal(np.stack([vertex["x"], vertex["y"], vertex["z"]], axis=1), expected)
    np.testing.assert_array_equal(np.stack([vertex["red"], vertex["green"], vertex["blue"]], axis=1), left[depth > 0])
    assert any("image centre" in c for c in ply.comments) == (principal_point is None)


def test_infer_saves_the_cloud_of_the_depth_it_writes(tmp_path):
    manifest = write_ramp_frames(tmp_path / "data", [(40, 60)])
    result = run_cli("infer", manifest, "--out", tmp_path / "out", "--format", "exr", "--save", "points",
                     "--method", "lidar-linear")
    assert result.exit_code == 0, result.output
    entry = read_manifest(manifest)[0]
    depth = read_map(tmp_path / "out" / f"{entry.id}.exr", "depth")
    vertex = PlyData.read(str(tmp_path / "out" / "points" / f"{entry.id}.ply"))["vertex"]
    centre = entry.principal_point or image_centre(entry.height, entry.width)
    np.testing.assert_allclose(np.stack([vertex["x"], vertex["y"], vertex["z"]], axis=1),
                               depth_to_points(depth, entry.focal_px, centre), rtol=1e-6)


def test_lidar_frame_points_go_back_to_the_camera_with_the_transform():
    angle = 0.3
    T = np.eye(4)
    T[:3, :3] = [[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]]
    T[:3, 3] = [0.1, -0.2, 0.5]
    camera = depth_to_points(_depth(), 250.0, (17.3, 11.8))
    lidar = to_lidar_frame(camera, T)
    np.testing.assert_allclose(lidar @ T[:3, :3].T + T[:3, 3], camera, atol=1e-4)


def test_lidar_points_lie_on_the_lidars_own_points(tmp_path):
    """A synthetic drive's velodyne scan, and the cloud of lidar-nearest's depth in the LiDAR frame:
    at a pixel a scan point projects to, our point is that scan point (to the pixel's width)."""
    from sdgdepth_cli.io.lidar import read_points

    assert run_cli("synth", tmp_path / "drive", "-n", "1", "--size", "96x320", "--layout", "kitti-raw").exit_code == 0
    done = run_cli("infer", tmp_path / "drive", "--layout", "kitti-raw", "--out", tmp_path / "out",
                   "--method", "lidar-nearest", "--save", "lidar-points", "--format", "exr")
    assert done.exit_code == 0, done.output
    entry = read_manifest(tmp_path / "out" / "prepared" / "manifest.jsonl")[0]
    T = np.array(entry.T_cam_lidar)
    cloud = next((tmp_path / "out" / "lidar-points").rglob("*.ply"))
    assert b"LiDAR frame" in cloud.read_bytes()[:400]
    vertex = PlyData.read(cloud)["vertex"]
    ours = np.stack([vertex[axis] for axis in "xyz"], axis=1)
    depth = read_map(tmp_path / "out" / f"{entry.id}.exr", "depth")
    index = np.full(depth.shape, -1)
    index[depth > 0] = np.arange(len(ours))  # the cloud is row-major over the pixels with a depth
    scan = read_points(next((tmp_path / "drive").rglob("velodyne_points/data/*.bin")))[:, :3].astype(np.float64)
    camera = scan @ T[:3, :3].T + T[:3, 3]
    cx, cy = entry.principal_point
    ahead = camera[:, 2] > 1.0
    cols = np.rint(entry.focal_px * camera[ahead, 0] / camera[ahead, 2] + cx).astype(int)
    rows = np.rint(entry.focal_px * camera[ahead, 1] / camera[ahead, 2] + cy).astype(int)
    inside = (rows >= 0) & (rows < depth.shape[0]) & (cols >= 0) & (cols < depth.shape[1])
    hinted = read_map(entry.hint_depth, "depth")[rows[inside], cols[inside]] > 0
    mine = ours[index[rows[inside], cols[inside]][hinted]]
    gap = np.linalg.norm(mine - scan[ahead][inside][hinted], axis=1)
    assert len(gap) > 100 and np.median(gap) < 0.05  # half a pixel at tens of metres, and the PNG's 4 mm steps


def test_lidar_points_need_the_calibrations_transform(tmp_path):
    manifest = write_ramp_frames(tmp_path / "data", [(40, 60)])
    done = run_cli("infer", manifest, "--out", tmp_path / "out", "--method", "lidar-linear", "--save", "lidar-points")
    assert done.exit_code == 1 and "--save lidar-points needs each frame's T_cam_lidar" in done.stderr
