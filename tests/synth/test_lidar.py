"""LiDAR scans: points projected with the written calibration land on the rendered surfaces."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sdgdepth_cli.synth.frame import render_frame
from sdgdepth_cli.synth.lidar import BEAM_ELEVATIONS_DEG, LidarSpec, SphericalGrid
from sdgdepth_cli.synth.rig import Rig
from sdgdepth_cli.synth.writers import (
    frame_outputs,
    sparse_lidar_depth,
    write_calibration,
    write_frame,
    written_calibration,
)

RIG = Rig(width=320, height=120)
EXACT = LidarSpec(range_noise_m=0.0)


def read_kitti_calib(path: Path) -> dict[str, np.ndarray]:
    """``key: numbers`` lines of a KITTI calibration file (non-numeric values skipped)."""
    values = {}
    for line in path.read_text().splitlines():
        key, _, rest = line.partition(":")
        try:
            values[key] = np.array([float(x) for x in rest.split()])
        except ValueError:
            continue
    return values


def test_beam_pattern_is_hdl64_like() -> None:
    assert len(BEAM_ELEVATIONS_DEG) == 64
    assert np.isclose(BEAM_ELEVATIONS_DEG.max(), 2.0) and np.isclose(BEAM_ELEVATIONS_DEG.min(), -24.9)
    grid = SphericalGrid(RIG, EXACT)
    assert grid.directions.shape == (64, 2118, 3)
    assert np.allclose(np.linalg.norm(grid.directions, axis=-1), 1.0, atol=1e-6)


def test_points_land_on_rendered_surfaces_apart_from_occlusion_artefacts(tmp_path: Path) -> None:
    frame = render_frame(11, 0, RIG, EXACT)
    write_calibration(tmp_path, "kitti-raw", RIG)
    write_frame(tmp_path, "kitti-raw", frame, RIG)
    points = np.fromfile(frame_outputs(tmp_path, "kitti-raw", 11, 0)["lidar"], "<f4").reshape(-1, 4)
    assert np.array_equal(points, frame.points)
    assert 80_000 < len(points) < 140_000
    assert np.all((points[:, 3] >= 0) & (points[:, 3] <= 1))

    cam = read_kitti_calib(tmp_path / "2011_09_26" / "calib_cam_to_cam.txt")
    velo = read_kitti_calib(tmp_path / "2011_09_26" / "calib_velo_to_cam.txt")
    P2 = cam["P_rect_02"].reshape(3, 4)
    R0 = np.eye(4)
    R0[:3, :3] = cam["R_rect_00"].reshape(3, 3)
    Tv = np.eye(4)
    Tv[:3, :3], Tv[:3, 3] = velo["R"].reshape(3, 3), velo["T"]
    xyz1 = np.c_[points[:, :3].astype(float), np.ones(len(points))]
    img = xyz1 @ (P2 @ R0 @ Tv).T
    front = img[:, 2] > 1.0
    u = np.rint(img[front, 0] / img[front, 2]).astype(int)
    v = np.rint(img[front, 1] / img[front, 2]).astype(int)
    z = img[front, 2]
    inside = (u >= 1) & (u < RIG.width - 1) & (v >= 1) & (v < RIG.height - 1)
    u, v, z = u[inside], v[inside], z[inside]
    assert len(z) > 1500

    depth = frame.depth_left
    stack = np.stack([depth[v + dv, u + du] for dv in (-1, 0, 1) for du in (-1, 0, 1)])
    near = np.where(stack > 0, stack, np.inf).min(axis=0)
    far = stack.max(axis=0)
    on_surface = (z >= near * 0.995) & (z <= far * 1.005)
    assert on_surface.mean() > 0.97
    # The rest are KITTI's LiDAR-camera offset artefact: the LiDAR, 0.27 m behind and 0.08 m
    # above the camera, sees past foreground edges, so those points lie *behind* what the camera
    # sees at their pixel. Only a few points may lie in front: those on poles thinner than a
    # pixel, which the camera's pixel-centre rays step over.
    behind = ~on_surface & (z > near)
    in_front = ~on_surface & ~behind
    print(f"on surface {on_surface.mean():.4f}, behind {behind.mean():.4f}, in front {in_front.mean():.4f}")
    assert behind.sum() > 0
    assert in_front.mean() < 0.005


def test_projected_scan_lies_on_the_rendered_depth(tmp_path: Path) -> None:
    frame = render_frame(12, 0, RIG, EXACT)
    write_calibration(tmp_path, "kitti-completion", RIG)
    sparse = sparse_lidar_depth(frame.points, written_calibration(tmp_path), (RIG.height, RIG.width))
    assert (sparse > 0).mean() > 0.02
    valid = sparse > 0
    close = np.isclose(sparse[valid], frame.depth_left[valid], rtol=0.03)
    assert close.mean() > 0.9
