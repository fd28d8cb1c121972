"""Rendered views: depth equals the analytic ray-primitive intersection, and both views agree
with the disparity focal x baseline / depth predicts."""

from __future__ import annotations

import numpy as np

from sdgdepth_cli.synth.camera import MAX_DEPTH_M, render_view
from sdgdepth_cli.synth.rig import CAMERA_HEIGHT_M, Rig

RIG = Rig(width=160, height=64)


def _pixel_ray(rig: Rig, row: int, col: int) -> np.ndarray:
    return np.array([(col - rig.cx) / rig.fx, (row - rig.cy) / rig.fx, 1.0])


def test_ground_and_sky_pixels(scene_of, neutral) -> None:
    view = render_view(scene_of(), RIG, 2, neutral, np.random.default_rng(0))
    for row in range(RIG.height):
        below = row - RIG.cy
        expected = CAMERA_HEIGHT_M * RIG.fx / below if below > 0 else 0.0
        if expected > MAX_DEPTH_M:
            expected = 0.0
        assert np.allclose(view.depth[row], expected, rtol=1e-5), row


def test_box_and_pole_depth_equal_closed_form(scene_of, neutral) -> None:
    yaw = 0.3
    centre, half = np.array([-1.0, 0.0, 15.0]), np.array([2.0, 1.5, 1.0])
    pole = (3.0, 9.0, 0.25, 6.0)
    scene = scene_of(boxes=[(centre, half, yaw)], cylinders=[pole])
    view = render_view(scene, RIG, 2, neutral, np.random.default_rng(0))
    origin = RIG.camera_centre(2)
    normal = np.array([-np.sin(yaw), 0.0, -np.cos(yaw)])  # the box face turned to the camera
    box_pixels = np.argwhere(view.hits.prim == scene.box_id(0))
    pole_pixels = np.argwhere(view.hits.prim == scene.cylinder_id(0))
    assert len(box_pixels) > 100 and len(pole_pixels) > 20
    checked = 0
    for row, col in box_pixels[::7]:
        d = _pixel_ray(RIG, row, col)
        t = np.dot(centre + half[2] * normal - origin, normal) / np.dot(d, normal)
        hit_local = origin + t * d - centre
        # Only pixels that see that face (not the side face) have this closed form.
        c, s = np.cos(yaw), np.sin(yaw)
        lx = c * hit_local[0] - s * hit_local[2]
        if abs(lx) < half[0] - 0.05 and abs(hit_local[1]) < half[1]:
            assert np.isclose(view.depth[row, col], t, rtol=1e-5)
            checked += 1
    assert checked > 20
    x, z, r, _ = pole
    for row, col in pole_pixels[::3]:
        d = _pixel_ray(RIG, row, col)
        o = origin - np.array([x, 0.0, z])
        a, b, cc = d[0] ** 2 + d[2] ** 2, 2 * (o[0] * d[0] + o[2] * d[2]), o[0] ** 2 + o[2] ** 2 - r * r
        t = (-b - np.sqrt(b * b - 4 * a * cc)) / (2 * a)
        assert np.isclose(view.depth[row, col], t, rtol=1e-5)


def test_point_seen_by_both_views_is_at_predicted_disparity(scene_of, neutral) -> None:
    disparity = 6  # whole pixels, so both views sample exactly the same surface points
    depth = RIG.fx * RIG.baseline / disparity
    wall = (np.array([0.0, -0.5, depth + 0.5]), np.array([30.0, 3.0, 0.5]), 0.0)
    scene = scene_of(boxes=[wall], contrast=0.5)
    left = render_view(scene, RIG, 2, neutral, np.random.default_rng(0))
    right = render_view(scene, RIG, 3, neutral, np.random.default_rng(0))
    rows = slice(0, 40)
    assert np.allclose(left.depth[rows], depth, rtol=1e-5)
    # Left pixel (r, c) and right pixel (r, c - disparity) see the same point of the wall.
    a = left.image[rows, disparity:].astype(int)
    b = right.image[rows, :-disparity].astype(int)
    assert np.abs(a - b).max() <= 1
    assert a.std() > 5  # the wall is textured, so the comparison is meaningful
    # And a shift by one pixel more does not match as well.
    c = right.image[rows, : -disparity - 1].astype(int)
    assert np.abs(a[:, 1:] - c).mean() > 3 * max(np.abs(a - b).mean(), 0.1)
