"""infer --mask-unsupported: no value where neither hints of the pixel's colour nor stereo support the depth."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sdgdepth_cli.inference.estimator import DepthEstimator
from sdgdepth_cli.inference.support import (
    MIN_REACH_PX,
    hints_of_the_colour,
    reach_radius,
    stereo_evidence,
    textured,
    unsupported_pixels,
)
from sdgdepth_cli.inference.uncertainty import hint_reach
from sdgdepth_cli.io.maps import read_map
from tests.fixtures.cli import run_cli
from tests.fixtures.frames import StereoFrame, ramp_frame, write_frames

SKY = np.array([150, 190, 235], np.uint8)


def sky_frame(height: int = 96, width: int = 160, sky_rows: int = 32) -> StereoFrame:
    """:func:`ramp_frame` below a flat sky of ``sky_rows`` rows that no hint reaches (its disparity 0)."""
    frame = ramp_frame(height, width, seed=4)
    left, right, hint = frame.left.copy(), frame.right.copy(), frame.hint_disparity.copy()
    left[:sky_rows], right[:sky_rows], hint[:sky_rows] = SKY, SKY, 0
    return StereoFrame(left, right, hint)


def _ramp_disparity(height: int, width: int) -> np.ndarray:
    return np.linspace(4.0, 12.0, height, dtype=np.float32)[:, None].repeat(width, 1)  # as ramp_frame's


def test_the_reach_follows_the_gaps_of_the_hint_pattern():
    lines = np.zeros((200, 100), np.float32)
    lines[100::20] = 5.0  # scan lines 20 px apart from row 100 down
    reach = hint_reach(lines)
    assert reach_radius(reach, lines) == pytest.approx(2 * np.median(reach[100:181]))
    assert 8 < reach_radius(reach, lines) < 20
    dense = np.full((50, 50), 5.0, np.float32)
    assert reach_radius(hint_reach(dense), dense) == MIN_REACH_PX
    assert reach_radius(hint_reach(np.zeros((5, 5), np.float32)), np.zeros((5, 5), np.float32)) == MIN_REACH_PX


def test_a_hint_vouches_only_for_pixels_of_its_colour():
    left = np.zeros((40, 40, 3), np.uint8)
    left[:, 20:] = 255  # black wall, white sky
    hints = np.zeros((40, 40), np.float32)
    hints[::2, 16:20] = 5.0  # hints on the wall, right at the border
    near = hints_of_the_colour(left, hints, 10.0)
    assert near[:, 8:20].all() and not near[:, 20:].any()
    assert not near[:, :4].any()  # beyond the reach


def test_texture_is_a_grey_level_spread_above_a_cameras_noise():
    rng = np.random.default_rng(0)
    flat = np.clip(128 + rng.normal(0, 1.0, (40, 40, 1)), 0, 255).astype(np.uint8).repeat(3, axis=2)
    rough = rng.integers(0, 256, (40, 40, 3), dtype=np.uint8)
    assert not textured(flat)[4:-4, 4:-4].any() and textured(rough)[4:-4, 4:-4].all()


def test_stereo_vouches_for_the_true_disparity_not_a_wrong_one():
    frame = ramp_frame(96, 160, seed=1)
    truth = _ramp_disparity(96, 160)
    inner = (slice(8, -8), slice(24, -8))
    assert stereo_evidence(frame.left, frame.right, truth)[inner].mean() > 0.9
    assert stereo_evidence(frame.left, frame.right, truth)[8:-8, 14:24].mean() > 0.9  # the matcher's first columns too
    assert stereo_evidence(frame.left, frame.right, truth + 3)[inner].mean() < 0.05
    assert not stereo_evidence(frame.left, frame.right, truth)[:, :4].any()  # the right camera does not see x < d
    assert not stereo_evidence(frame.left, frame.right, truth, max_disparity=3.0).any()  # beyond what was searched


def test_stereo_does_not_vouch_for_a_flat_noisy_sky_its_smoothing_fills():
    frame = ramp_frame(96, 160, seed=1)
    rng = np.random.default_rng(0)
    noisy_sky = lambda: np.clip(150 + rng.normal(0, 1, (40, 160, 1)), 0, 255).astype(np.uint8).repeat(3, axis=2)  # noqa: E731
    left, right = frame.left.copy(), frame.right.copy()
    left[:40], right[:40] = noisy_sky(), noisy_sky()
    # Without the texture test the matcher's smoothing agrees with the ground's disparity on ~15 % of the sky.
    assert not stereo_evidence(left, right, _ramp_disparity(96, 160))[:36].any()  # 4 rows from the ground


def test_stereo_does_not_vouch_for_the_strip_of_sky_a_foreground_edge_fattens():
    rng = np.random.default_rng(2)
    sky = np.clip(150 + rng.normal(0, 1, (64, 128, 1)), 0, 255).astype(np.uint8).repeat(3, axis=2)
    board = rng.integers(0, 256, (32, 40, 3), dtype=np.uint8)  # a textured board 10 px away in disparity
    left, right = sky.copy(), sky.copy()
    left[16:48, 60:100], right[16:48, 50:90] = board, board
    disparity = np.full((64, 128), 10.0, np.float32)  # the board's disparity, fattened into the sky around it
    evidence = stereo_evidence(left, right, disparity)
    assert evidence[22:42, 66:94].mean() > 0.9  # inside the board
    strip = np.zeros((64, 128), bool)
    strip[13:51, 57:103] = True
    strip[16:48, 60:100] = False  # 3 px of sky around the board (EDGE_MARGIN)
    assert not evidence[strip].any() and not evidence[:, :50].any()


def test_the_sky_is_unsupported_and_the_hinted_ground_is_not():
    frame = sky_frame()
    depth = 100.0 / np.where(frame.hint_disparity > 0, frame.hint_disparity, _ramp_disparity(96, 160))
    depth[:32] = 12.0  # the sky filled with a near depth, as an interpolation of the hints below it does
    unsupported = unsupported_pixels(depth, frame.left, frame.right, frame.hint_disparity, 100.0)
    assert unsupported[:20].all()  # beyond the reach of the ground's hints
    assert unsupported[20:32].all()  # in reach, but of another colour
    assert not unsupported[40:, 16:].any()  # left of x = d the right camera does not see the ground


def test_infer_mask_unsupported_blanks_every_map_there_and_says_how_much(tmp_path):
    manifest = write_frames(tmp_path / "data", [("0000", sky_frame())])
    args = ["infer", manifest, "--out", tmp_path / "out", "--format", "exr", "--method", "lidar-linear",
            "--save", "uncertainty,disparity", "--json"]
    plain = json.loads(run_cli(*args).stdout)
    masked = json.loads(run_cli(*args, "--mask-unsupported").stdout)
    assert plain["masked"] == {} and list(masked["redone"]) == ["0000"]  # another setting: the frame is redone
    depth = read_map(tmp_path / "out" / "0000.exr", "depth")
    assert (depth[:20] == 0).all() and (depth[40:, 16:] > 0).all()
    assert masked["masked"]["0000"] == pytest.approx(float((depth == 0).mean()))
    for extra, kind in (("uncertainty", "depth"), ("disparity", "disparity")):
        assert (read_map(tmp_path / "out" / extra / "0000.exr", kind)[depth == 0] == 0).all()
    text = run_cli(*args[:-1], "--mask-unsupported", "--overwrite")
    assert "of the pixels, no value in every map" in text.stdout


def test_the_estimator_masks_the_same_pixels():
    frame = sky_frame()
    estimator = DepthEstimator(method="lidar-linear")
    lidar = np.where(frame.hint_disparity > 0, 100.0 / np.maximum(frame.hint_disparity, 1e-6), 0).astype(np.float32)
    full = estimator.predict(frame.left, frame.right, lidar, 100.0, 1.0)
    masked = estimator.predict(frame.left, frame.right, lidar, 100.0, 1.0, mask_unsupported=True)
    unsupported = unsupported_pixels(full.depth, frame.left, frame.right, frame.hint_disparity, 100.0)
    assert unsupported[:20].all()
    np.testing.assert_array_equal(masked.depth == 0, unsupported)
    assert (masked.uncertainty[unsupported] == 0).all()
