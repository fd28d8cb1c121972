"""Baselines on scenes whose answer is known."""

from __future__ import annotations

import numpy as np

from sdgdepth_cli.baselines import lidar_linear_interpolation, sgbm_depth


def test_interpolation_is_exact_on_a_plane_and_zero_outside_the_hull():
    depth = np.zeros((20, 30), np.float32)
    ys, xs = np.mgrid[2:18:3, 2:28:4]
    depth[ys, xs] = 5.0 + 0.1 * xs + 0.2 * ys
    out = lidar_linear_interpolation(depth)
    inside = out > 0
    gy, gx = np.mgrid[0:20, 0:30]
    assert np.allclose(out[inside], (5.0 + 0.1 * gx + 0.2 * gy)[inside], atol=1e-4)
    assert out[0, 0] == 0 and inside[10, 15]
    assert not lidar_linear_interpolation(np.zeros((4, 4), np.float32)).any()


def test_sgbm_recovers_a_constant_disparity():
    rng = np.random.default_rng(0)
    texture = cv2_blur(rng.integers(0, 256, (96, 296, 3)).astype(np.uint8))
    left, right = texture[:, 40:280], texture[:, 48:288]  # disparity 8 px
    depth = sgbm_depth(left, right, focal_baseline=80.0, max_disparity=32)
    centre = depth[20:-20, 60:-20]
    assert np.median(centre[centre > 0]) == np.float32(10.0)
    assert (centre > 0).mean() > 0.9


def cv2_blur(image: np.ndarray) -> np.ndarray:
    import cv2

    return cv2.GaussianBlur(image, (3, 3), 0)
