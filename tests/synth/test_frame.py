"""Whole frames: determinism per seed, prefix property, semi-dense ground truth."""

from __future__ import annotations

import numpy as np

from sdgdepth_cli.synth.frame import render_frame
from sdgdepth_cli.synth.rig import Rig

RIG = Rig(width=160, height=64)
FIELDS = ("left", "right", "depth_left", "depth_right", "semidense_left", "semidense_right", "points")


def test_same_seed_and_index_give_identical_frames() -> None:
    a, b = render_frame(3, 2, RIG), render_frame(3, 2, RIG)
    for name in FIELDS:
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


def test_different_seeds_or_indices_give_different_scenes() -> None:
    a, b, c = render_frame(3, 0, RIG), render_frame(4, 0, RIG), render_frame(3, 1, RIG)
    assert not np.array_equal(a.depth_left, b.depth_left)
    assert not np.array_equal(a.depth_left, c.depth_left)


def test_views_differ_photometrically_and_geometrically() -> None:
    frame = render_frame(5, 0, RIG)
    assert not np.array_equal(frame.left, frame.right)
    assert not np.array_equal(frame.depth_left, frame.depth_right)


def test_semidense_ground_truth_is_a_subset_of_the_dense_depth() -> None:
    frame = render_frame(6, 0, Rig(width=320, height=120))
    gt, dense = frame.semidense_left, frame.depth_left
    valid = gt > 0
    assert np.array_equal(gt[valid], dense[valid])
    assert 0.1 < valid.mean() < 0.35
    top = int(0.25 * gt.shape[0])
    assert valid[:top].mean() < 0.02  # above the LiDAR's top beam there is no ground truth
