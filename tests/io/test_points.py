"""Point clouds: back-projected points land on their pixels again, and another reader loads our PLY files."""

from __future__ import annotations

import numpy as np
import pytest
from plyfile import PlyData

from sdgdepth_cli.io.maps import read_map
from sdgdepth_cli.io.points import depth_to_points, image_centre, write_point_cloud
from sdgdepth_cli.manifest import read_manifest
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
