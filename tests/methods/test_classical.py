"""Baselines: nearest, linear, morphological, image-guided and stereo-guided hint interpolation, SGBM stereo."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from sdgdepth_cli.methods.classical import (
    WIDE_PRIOR,
    image_guided,
    lidar_linear,
    lidar_morphological,
    lidar_nearest,
    sgbm_depth,
    sgbm_disparity,
    sgbm_search_range,
    stereo_guided,
)
from sdgdepth_cli.model import DEFAULT_PRESET, get_preset
from sdgdepth_cli.model.prior import joint_bilateral_prior
from sdgdepth_cli.synth.frame import render_frame
from sdgdepth_cli.synth.rig import Rig


def _hints_of(dense: np.ndarray, step: int = 4) -> np.ndarray:
    hints = np.zeros_like(dense)
    hints[::step, ::step] = dense[::step, ::step]
    return hints


def test_nearest_copies_the_closest_hint() -> None:
    hints = np.zeros((5, 9), np.float32)
    hints[2, 1], hints[2, 7] = 10.0, 30.0
    out = lidar_nearest(hints)
    assert out[2, 1] == 10.0 and out[2, 7] == 30.0
    assert out[0, 0] == 10.0 and out[4, 8] == 30.0 and out[2, 3] == 10.0 and out[2, 5] == 30.0


def test_nearest_needs_a_hint() -> None:
    with pytest.raises(ValueError, match="no LiDAR hint"):
        lidar_nearest(np.zeros((4, 4), np.float32))


def test_linear_reproduces_a_plane_exactly_inside_the_hull() -> None:
    rows, cols = np.mgrid[0:60, 0:90].astype(np.float32)
    plane = 5.0 + 0.1 * cols + 0.3 * rows
    rng = np.random.default_rng(0)
    hints = np.where(rng.random(plane.shape) < 0.05, plane, 0).astype(np.float32)
    hints[[0, 0, -1, -1], [0, -1, 0, -1]] = plane[[0, 0, -1, -1], [0, -1, 0, -1]]  # hull = image
    out = lidar_linear(hints)
    assert np.allclose(out, plane, atol=1e-3)
    assert np.abs(lidar_nearest(hints) - plane).max() > 0.5  # nearest is visibly worse


def test_linear_keeps_hints_and_fills_outside_the_hull() -> None:
    hints = np.zeros((20, 20), np.float32)
    hints[5, 5], hints[5, 15], hints[15, 10] = 10.0, 20.0, 30.0
    out = lidar_linear(hints)
    assert out[5, 5] == 10.0 and out[5, 15] == 20.0 and out[15, 10] == 30.0
    assert out[0, 0] == 10.0 and np.all(out > 0)
    assert 10.0 < out[8, 10] < 30.0


@pytest.mark.parametrize("shape", [(1, 1), (1, 256), (128, 1), (2, 256), (20, 30)])
def test_linear_fills_hints_on_one_line_from_the_nearest_hint(shape) -> None:
    """Hints spanning no triangle (all on one row or column, as on every 1 px high or wide
    frame) have a hull without area: the whole frame takes the nearest hint."""
    hints = np.zeros(shape, np.float32)
    line = hints[shape[0] // 2] if shape[1] > 1 else hints[:, 0]
    line[::3] = np.linspace(5.0, 50.0, line[::3].size)
    np.testing.assert_array_equal(lidar_linear(hints), lidar_nearest(hints))


def test_sgbm_recovers_depth_of_a_rendered_frame() -> None:
    rig = Rig(width=620, height=188)
    frame = render_frame(1000, 0, rig)
    gt = frame.depth_left
    depth = sgbm_depth(frame.left, frame.right, rig.fx * rig.baseline, _hints_of(gt, 8), fill=False)
    both = (depth > 0) & (gt > 0) & (gt < 40)
    assert both.mean() > 0.3
    assert np.median(np.abs(depth[both] - gt[both]) / gt[both]) < 0.05
    dense = sgbm_depth(frame.left, frame.right, rig.fx * rig.baseline, _hints_of(gt, 8))
    assert (dense > 0).all()
    np.testing.assert_array_equal(dense[depth > 0], depth[depth > 0])  # filling touches the holes only


def test_sgbm_fills_its_holes_with_the_farther_neighbour() -> None:
    rng = np.random.default_rng(0)
    background, foreground = (rng.integers(0, 256, (64, 480, 3)).astype(np.uint8) for _ in range(2))
    x = np.arange(400)
    in_front_left, in_front_right = (x >= 250) & (x < 290), (x + 60 >= 250) & (x + 60 < 290)
    # A box at 60 px over a wall at 30 px: the left view sees wall at 220-249 that the box hides from the right one.
    left = np.where(in_front_left[None, :, None], foreground[:, x], background[:, x])
    right = np.where(in_front_right[None, :, None], foreground[:, x + 60], background[:, x + 30])
    fb = 300.0  # wall 10 m, box 5 m
    hints = np.full((64, 400), 10.0, np.float32)
    hints[:, 270] = 5.0
    raw = sgbm_depth(left, right, fb, hints, fill=False)
    occluded = raw[8:-8, 225:245]
    assert (occluded == 0).mean() > 0.5
    filled = sgbm_depth(left, right, fb, hints)[8:-8, 225:245]
    assert (filled > 0).all() and np.median(np.abs(filled - 10.0)) < 0.2  # the wall's depth, not the box's


def test_sgbm_searches_the_hinted_disparities_with_a_margin() -> None:
    fb = 3740.0 * 0.16
    low, count = sgbm_search_range(np.array([[fb / 211, 0.0, fb / 43]], np.float32), fb, 1282)
    assert low <= 43 * 0.75 and low + count >= 211 * 1.25 and count % 16 == 0
    assert sgbm_search_range(None, fb, 1282) == (0, 640)  # no hints: half the width
    assert sgbm_search_range(np.array([[fb / 10.0, fb / 1000.0]]), fb, 1282) == (7, 640)  # at most half the width
    assert sgbm_search_range(np.array([[fb / 211]]), fb, 200) == (103, 96)  # inside the image


def test_sgbm_beyond_the_old_fixed_range_finds_the_disparity() -> None:
    rng = np.random.default_rng(1)
    texture = rng.integers(0, 256, (80, 820, 3)).astype(np.uint8)
    left, right = texture[:, :600], texture[:, 220:820]  # 220 px, past the 192 of the old fixed range
    fb = 220.0 * 5.0
    depth = sgbm_depth(left, right, fb, np.full((80, 600), 5.0, np.float32), fill=False)
    matched = depth > 0
    assert matched[:, 300:].mean() > 0.8
    np.testing.assert_allclose(np.median(depth[matched]), 5.0, rtol=0.01)


@pytest.mark.parametrize("shape", [(1, 1), (7, 7), (1, 256), (128, 1), (9, 40), (64, 96)])
def test_sgbm_where_nothing_matches_gives_no_value_and_refuses_to_fill(shape) -> None:
    """Too small to match (all but the last), or textureless: no disparity, and no dense map
    made up from nothing."""
    image = np.zeros((*shape, 3), np.uint8)
    assert not sgbm_disparity(image, image, *sgbm_search_range(None, 100.0, shape[1])).any()
    assert not sgbm_depth(image, image, 100.0, np.full(shape, 2.0, np.float32), fill=False).any()
    with pytest.raises(ValueError, match="SGBM matched no pixel"):
        sgbm_depth(image, image, 100.0, np.full(shape, 2.0, np.float32))


class TestMorphological:
    def test_fills_every_pixel_and_keeps_a_flat_scan(self) -> None:
        hints = np.zeros((60, 80), np.float32)
        hints[20::4, ::3] = 12.0
        dense = lidar_morphological(hints)
        assert dense.shape == hints.shape and (dense > 0).all()
        np.testing.assert_allclose(dense, 12.0, atol=1e-3)

    def test_nearest_surface_wins_where_two_meet(self) -> None:
        hints = np.zeros((40, 40), np.float32)
        hints[10:30:2, 18] = 5.0  # a near pole
        hints[10:30:2, 20] = 40.0  # the wall behind it, two pixels away
        dense = lidar_morphological(hints)
        assert dense[20, 19] == pytest.approx(5.0, abs=0.5)  # the dilation keeps the nearer depth

    def test_needs_a_hint(self) -> None:
        with pytest.raises(ValueError, match="no LiDAR hint"):
            lidar_morphological(np.zeros((8, 8), np.float32))


class TestStereoGuided:
    def test_is_the_default_presets_whole_prior(self) -> None:
        rng = np.random.default_rng(5)
        left, right = rng.integers(0, 256, (2, 24, 40, 3), dtype=np.uint8)
        hints = np.where(rng.random((24, 40)) < 0.1, rng.uniform(5, 50, (24, 40)), 0).astype(np.float32)
        as_image = lambda rgb: torch.from_numpy(rgb.astype(np.float32)).permute(2, 0, 1)[None]  # noqa: E731
        depth = torch.from_numpy(hints)[None, None]
        disparity = torch.where(depth > 0, 400.0 / depth.clamp(min=1e-6), torch.zeros_like(depth))
        prior, _ = joint_bilateral_prior(depth, as_image(left), get_preset(DEFAULT_PRESET).prior, as_image(right), disparity)
        np.testing.assert_allclose(stereo_guided(hints, left, right, 400.0), prior[0, 0].numpy(), rtol=1e-6)
        assert not np.allclose(stereo_guided(hints, left, right, 400.0), image_guided(hints, left), rtol=1e-3)

    def test_keeps_the_hints_that_the_right_image_confirms(self) -> None:
        """Both surfaces of a depth edge share one texture's statistics: the left image cannot tell
        them apart, the right image at each hint's disparity can."""
        rng = np.random.default_rng(0)
        height, width, focal_baseline = 40, 120, 400.0
        grey = lambda: np.clip(128 + rng.normal(0, 30, (height, width, 1)), 0, 255).repeat(3, 2).astype(np.uint8)  # noqa: E731
        left, right = grey(), grey()
        disparity = np.where(np.arange(width) < 60, 20.0, 4.0)  # a near left half (20 m), a far right half (100 m)
        for x in np.argsort(disparity, kind="stable"):  # far columns first: the near surface occludes them
            if x - disparity[x] >= 0:
                right[:, int(x - disparity[x])] = left[:, x]
        depth = np.broadcast_to(focal_baseline / disparity, (height, width))
        hints = np.zeros((height, width), np.float32)
        hints[::3, ::3] = depth[::3, ::3]
        edge_error = lambda dense: float(np.abs(dense - depth)[:, 40:80].mean())  # noqa: E731
        checked = edge_error(stereo_guided(hints, left, right, focal_baseline))
        assert checked < 0.75 * edge_error(image_guided(hints, left))

    def test_needs_a_hint(self) -> None:
        with pytest.raises(ValueError, match="no LiDAR hint"):
            stereo_guided(np.zeros((8, 8), np.float32), np.zeros((8, 8, 3), np.uint8), np.zeros((8, 8, 3), np.uint8), 400.0)


class TestImageGuided:
    def test_depth_follows_the_image_across_an_edge(self) -> None:
        left = np.zeros((30, 60, 3), np.uint8)
        left[:, 30:] = 200
        hints = np.zeros((30, 60), np.float32)
        hints[::3, 27] = 8.0
        hints[::3, 33] = 30.0
        dense = image_guided(hints, left)
        assert (dense > 0).all()
        np.testing.assert_allclose(dense[:, 20:30], 8.0, atol=0.01)
        np.testing.assert_allclose(dense[:, 30:40], 30.0, atol=0.01)
        # Linear interpolation blurs the same edge.
        assert abs(float(lidar_linear(hints)[15, 29]) - 8.0) > 1

    def test_is_the_default_presets_prior_without_its_stereo_check(self) -> None:
        rng = np.random.default_rng(3)
        left = rng.integers(0, 256, (24, 40, 3), dtype=np.uint8)
        hints = np.where(rng.random((24, 40)) < 0.1, rng.uniform(5, 50, (24, 40)), 0).astype(np.float32)
        image = torch.from_numpy(left.astype(np.float32)).permute(2, 0, 1)[None]
        window = replace(get_preset(DEFAULT_PRESET).prior, photometric_scale=None)
        prior, _ = joint_bilateral_prior(torch.from_numpy(hints)[None, None], image, window)
        np.testing.assert_allclose(image_guided(hints, left), prior[0, 0].numpy(), rtol=1e-6)
        assert not np.allclose(image_guided(hints, left, WIDE_PRIOR), prior[0, 0].numpy(), rtol=1e-3)

    def test_needs_a_hint(self) -> None:
        with pytest.raises(ValueError, match="no LiDAR hint"):
            image_guided(np.zeros((8, 8), np.float32), np.zeros((8, 8, 3), np.uint8))
