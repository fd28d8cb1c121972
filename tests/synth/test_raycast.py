"""Ray-primitive intersections against closed-form values, and grid culling against brute force."""

from __future__ import annotations

import numpy as np

from sdgdepth_cli.synth.camera import PinholeGrid
from sdgdepth_cli.synth.lidar import LidarSpec, SphericalGrid
from sdgdepth_cli.synth.raycast import MISS, cast, intersect_box, intersect_cylinder, intersect_ground, shadowed
from sdgdepth_cli.synth.rig import Rig
from sdgdepth_cli.synth.scene_sampling import sample_scene


def test_ground_plane_t_is_height_over_downward_component() -> None:
    d = np.array([[0.1, 0.2, 1.0], [0.0, -0.1, 1.0], [0.3, 0.0, 1.0]], np.float32)
    t = intersect_ground(np.zeros(3), d, 1.65)
    assert np.isclose(t[0], 1.65 / 0.2, rtol=1e-6)
    assert np.isinf(t[1]) and np.isinf(t[2])  # upward and horizontal rays never meet the ground


def test_axis_aligned_box_front_face_and_miss() -> None:
    centre, half = np.array([0.0, 0.0, 10.0]), np.array([1.0, 1.0, 2.0])
    d = np.array([[0.0, 0.0, 1.0], [0.05, -0.05, 1.0], [0.5, 0.0, 1.0], [0.0, 0.0, -1.0]], np.float32)
    t = intersect_box(np.zeros(3), d, centre, half, 0.0)
    assert np.allclose(t[:2], 8.0, atol=1e-5)  # front face z = 8
    assert np.isinf(t[2]) and np.isinf(t[3])


def test_yawed_box_matches_face_plane_intersection() -> None:
    yaw = 0.4
    centre, half = np.array([1.0, 0.0, 12.0]), np.array([2.0, 1.0, 3.0])
    # The face the camera sees: local -z face, world normal R_y(yaw) @ (0, 0, -1).
    normal = np.array([-np.sin(yaw), 0.0, -np.cos(yaw)])
    face_point = centre + half[2] * normal
    d = np.array([[0.05, 0.02, 1.0]], np.float32)
    t = intersect_box(np.zeros(3), d, centre, half, yaw)
    expected = np.dot(face_point, normal) / np.dot(d[0].astype(float), normal)
    assert np.isclose(t[0], expected, rtol=1e-5)


def test_cylinder_side_distance_and_height_limits() -> None:
    d = np.array([[0.0, 0.0, 1.0], [0.0, -0.5, 1.0], [0.0, 0.3, 1.0]], np.float32)
    t = intersect_cylinder(np.zeros(3), d, np.array([0.0, 20.0]), 0.5, -2.0, 1.65)
    assert np.isclose(t[0], 19.5, rtol=1e-6)
    assert np.isinf(t[1])  # passes above the top (y = -2 at t = 4 < 19.5)
    assert np.isinf(t[2])  # would meet the cylinder below the ground (y = 5.85 > 1.65)


class _FullGrid:
    """A ray grid that never culls: every primitive against every ray."""

    def __init__(self, grid) -> None:
        self.origin, self.directions = grid.origin, grid.directions

    def windows(self, corners):
        return [(slice(None), slice(None))]


def test_culled_casting_equals_brute_force_for_cameras_and_lidar() -> None:
    scene = sample_scene(np.random.default_rng(7))
    rig = Rig(width=320, height=120)
    for grid in (PinholeGrid(rig, 2), PinholeGrid(rig, 3), SphericalGrid(rig, LidarSpec(azimuth_step_deg=0.5))):
        fast, slow = cast(scene, grid, 500.0), cast(scene, _FullGrid(grid), 500.0)
        assert np.array_equal(fast.prim, slow.prim)
        assert np.array_equal(fast.t, slow.t)
        assert (fast.prim != MISS).mean() > 0.5


def test_object_behind_the_camera_is_not_seen(scene_of) -> None:
    scene = scene_of(boxes=[(np.array([0.0, 0.0, -5.0]), np.array([1.0, 1.0, 1.0]), 0.0)])
    hits = cast(scene, PinholeGrid(Rig(width=160, height=64), 2), 500.0)
    assert not np.any(hits.prim == scene.box_id(0))


def test_shadow_under_a_floating_box_with_the_sun_overhead(scene_of) -> None:
    box = (np.array([0.0, 0.0, 10.0]), np.array([1.0, 0.5, 1.0]), 0.0)  # floats 1.15 m up
    scene = scene_of(boxes=[box])
    ground = np.array([[0.0, 1.65, 10.0], [0.9, 1.65, 10.5], [1.2, 1.65, 10.0], [0.0, 1.65, 12.0]], np.float32)
    result = shadowed(scene, ground, np.zeros(4, np.int32), np.array([0.0, -1.0, 0.0]))
    assert result.tolist() == [True, True, False, False]


def test_shadow_binning_equals_testing_every_primitive() -> None:
    scene = sample_scene(np.random.default_rng(3))
    rig = Rig(width=320, height=120)
    grid = PinholeGrid(rig, 2)
    hits = cast(scene, grid, 500.0)
    hit = hits.prim != MISS
    points, prim = hits.points(grid)[hit], hits.prim[hit]
    fast = shadowed(scene, points, prim, scene.sun)
    slow = np.zeros_like(fast)
    sun = scene.sun.astype(np.float32)
    for b in range(scene.n_boxes):
        t = intersect_box(points, sun, scene.box_centre[b], scene.box_half[b], float(scene.box_yaw[b]))
        slow |= np.isfinite(t) & (prim != scene.box_id(b))
    for c in range(scene.n_cylinders):
        t = intersect_cylinder(points, sun, scene.cyl_centre_xz[c], float(scene.cyl_radius[c]),
                               float(scene.cyl_y_top[c]), float(scene.cyl_y_bottom[c]))
        slow |= np.isfinite(t) & (prim != scene.cylinder_id(c))
    assert np.array_equal(fast, slow)
    assert 0.01 < fast.mean() < 0.9
