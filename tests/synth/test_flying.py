"""Flying objects over photographs: exact geometry, consistent views and LiDAR, the CLI."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from sdgdepth_cli.io.calibration import StereoCalibration
from sdgdepth_cli.io.lidar import project_points
from sdgdepth_cli.io.maps import read_map
from sdgdepth_cli.synth.flying import (
    MAX_DISPARITY_PX,
    FlyingObject,
    FlyingScene,
    _mirrored,
    list_photos,
    render_flying_view,
    sample_flying_scene,
)
from sdgdepth_cli.synth.frame import render_frame
from sdgdepth_cli.synth.lidar import LidarSpec
from sdgdepth_cli.synth.rig import Rig
from tests.fixtures.cli import run_cli

RIG = Rig(width=320, height=96)


@pytest.fixture
def photos(tmp_path: Path) -> tuple[Path, ...]:
    """Three 'photographs': smooth random colour fields, as JPEG and PNG."""
    rng = np.random.default_rng(0)
    folder = tmp_path / "photos"
    (folder / "sub").mkdir(parents=True)
    for name in ("a.jpg", "b.png", "sub/c.jpg"):
        small = rng.integers(0, 256, (24, 32, 3)).astype(np.uint8)
        cv2.imwrite(str(folder / name), cv2.resize(small, (640, 480), interpolation=cv2.INTER_CUBIC))
    (folder / "notes.txt").write_text("not a photograph")
    return list_photos(folder)


def _plane(z: float, photo: int = 0) -> FlyingObject:
    axes = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])  # normal along z: facing the rig
    return FlyingObject(0, np.array([0.0, 0.0, z]), axes, np.array([100.0, 100.0]), 40.0, photo, (0, 0, 640, 480),
                        np.array([0.0, 0.0, -1.0]), 1.0, tiles=8.0)


def test_photographs_are_listed_in_name_order_and_an_empty_folder_is_refused(photos, tmp_path: Path) -> None:
    assert [p.name for p in photos] == ["a.jpg", "b.png", "c.jpg"]
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="empty: no photographs"):
        list_photos(tmp_path / "empty")


def test_a_plane_and_a_sphere_have_their_exact_depth(photos, neutral) -> None:
    sphere = FlyingObject(1, np.array([0.0, 0.0, 5.0]), np.eye(3)[:2], np.array([1.0, 1.0]), 2.0, 1, (0, 0, 64, 32),
                          np.array([0.0, 0.0, -1.0]), 1.0)
    scene = FlyingScene((_plane(20.0), sphere), photos)
    image, depth, points = render_flying_view(scene, RIG, 2, neutral, np.random.default_rng(0))
    row, col = int(round(RIG.cy)), int(round(RIG.cx))  # the ray through the sphere's centre, nearly
    assert depth[row, col] == pytest.approx(4.0, abs=0.01)
    assert depth[0, 0] == pytest.approx(20.0, abs=1e-3) and depth[-1, -1] == pytest.approx(20.0, abs=1e-3)
    sphere_pixels = depth < 10
    expected_radius_px = RIG.fx * 1.0 / np.sqrt(5.0**2 - 1.0)  # the silhouette of a sphere seen from 5 m
    assert np.sqrt(sphere_pixels.sum() / np.pi) == pytest.approx(expected_radius_px, rel=0.05)
    np.testing.assert_allclose(points[..., 2], depth, rtol=1e-5)
    assert image.dtype == np.uint8 and image.shape == (RIG.height, RIG.width, 3) and image.std() > 5


def test_the_right_view_is_the_left_one_shifted_by_the_disparity(photos, neutral) -> None:
    scene = FlyingScene((_plane(10.0),), photos)
    left, depth, _ = render_flying_view(scene, RIG, 2, neutral, np.random.default_rng(0))
    right, _, _ = render_flying_view(scene, RIG, 3, neutral, np.random.default_rng(0))
    disparity = RIG.fx * RIG.baseline / 10.0
    columns = np.arange(RIG.width, dtype=np.float32)[None].repeat(RIG.height, 0) - np.float32(disparity)
    rows = np.arange(RIG.height, dtype=np.float32)[:, None].repeat(RIG.width, 1)
    warped = cv2.remap(right, columns, rows, cv2.INTER_LINEAR)
    seen = slice(int(np.ceil(disparity)) + 2, None)
    difference = np.abs(warped[:, seen].astype(float) - left[:, seen].astype(float))
    assert np.median(difference) < 3 and np.allclose(depth, 10.0, atol=1e-3)


def test_random_scenes_reach_large_disparities_and_repeat_from_their_seed(photos) -> None:
    fb = RIG.fx * RIG.baseline
    largest = []
    for index in range(6):
        frame = render_frame(7, index, RIG, scenes="flying", photos=photos)
        disparity = fb / frame.depth_left[frame.depth_left > 0]
        assert disparity.min() > 1.5 and disparity.max() <= MAX_DISPARITY_PX * 1.3  # a slanted background: below 4 px at its far side
        largest.append(disparity.max())
    assert max(largest) > 60
    again = render_frame(7, 5, RIG, scenes="flying", photos=photos)
    assert np.array_equal(again.left, frame.left) and np.array_equal(again.points, frame.points)
    assert sample_flying_scene(np.random.default_rng(1), RIG, photos).objects[0].kind == 0  # a background plane


def test_lidar_points_lie_on_the_rendered_surfaces(photos) -> None:
    frame = render_frame(3, 0, Rig(width=621, height=188), LidarSpec(range_noise_m=0.0), scenes="flying", photos=photos)
    rig = Rig(width=621, height=188)
    calibration = StereoCalibration(focal_px=rig.fx, baseline_m=rig.baseline, K=rig.K,
                                    T_cam_lidar=rig.T_cam_velo(2))
    projected = project_points(frame.points, calibration, frame.depth_left.shape)
    depth = projected.depth
    rendered = frame.depth_left[projected.rows, projected.cols]
    close = np.abs(depth - rendered) < 0.02 * rendered
    assert len(depth) > 500 and close.mean() > 0.8  # the rest: see-through points and object edges


def test_flying_frames_need_photographs(photos, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="need photographs"):
        render_frame(0, 0, RIG, scenes="flying")
    result = run_cli("synth", str(tmp_path / "out"), "-n", "1", "--scenes", "flying")
    assert result.exit_code == 2 and "flying scenes need --photos" in result.output
    (tmp_path / "empty").mkdir()
    result = run_cli("synth", str(tmp_path / "out"), "-n", "1", "--scenes", "flying", "--photos", str(tmp_path / "empty"))
    assert result.exit_code == 2 and "no photographs" in result.output
    result = run_cli("synth", str(tmp_path / "out"), "-n", "1", "--photos", str(photos[0].parent))
    assert result.exit_code == 2


def test_synth_writes_flying_frames_that_prepare_reads(photos, tmp_path: Path) -> None:
    out = tmp_path / "flying"
    result = run_cli("synth", str(out), "-n", "2", "--size", "96x320", "--layout", "generic", "--scenes", "flying",
                     "--photos", str(photos[0].parent), "--jobs", "1", "--json")
    assert result.exit_code == 0, result.output
    assert json.loads(result.output)["scenes"] == "flying"
    prepared = run_cli("prepare", str(out), "--out", str(tmp_path / "prep"), "--json")
    assert prepared.exit_code == 0, prepared.output
    gt = read_map(next((out / "gt").iterdir()), "depth")
    assert gt.shape == (96, 320) and (gt > 0).all()


def test_mirrored_coordinates_fold_back_into_the_texture() -> None:
    np.testing.assert_allclose(_mirrored(np.array([0.25, 1.25, 2.25, -0.25])), [0.25, 0.75, 0.25, 0.25])
