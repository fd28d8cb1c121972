"""Simulated sensor nuisances: hint patterns and camera effects, reproducible from the seed."""

from __future__ import annotations

import numpy as np

from sdgdepth_cli.datasets.simulated_lidar import uniform_hints
from sdgdepth_cli.training.augment import Frame
from sdgdepth_cli.training.sensor import SensorConfig, sensor_nuisances, shift_vertically


def _frame() -> Frame:
    rng = np.random.default_rng(3)
    image = rng.integers(0, 256, (64, 96, 3), dtype=np.uint8)
    gt = np.where(rng.random((64, 96)) < 0.7, rng.uniform(2, 90, (64, 96)), 0).astype(np.float32)
    hint = np.where(np.arange(64)[:, None] % 4 == 0, gt, 0).astype(np.float32)
    return Frame(image, np.roll(image, -3, axis=1), hint, gt)


def test_uniform_hints_take_the_density_of_the_image_from_ground_truth() -> None:
    frame = _frame()
    hints = uniform_hints(frame.gt_disparity, 0.05, np.random.default_rng(0))
    assert abs((hints > 0).mean() - 0.05) < 0.015
    kept = hints > 0
    np.testing.assert_array_equal(hints[kept], frame.gt_disparity[kept])


def test_nuisances_are_reproducible_and_change_both_views() -> None:
    frame = _frame()
    a = sensor_nuisances(frame, np.random.default_rng(7))
    b = sensor_nuisances(frame, np.random.default_rng(7))
    np.testing.assert_array_equal(a.left, b.left)
    np.testing.assert_array_equal(a.right, b.right)
    assert a.left.dtype == np.uint8 and a.left.shape == frame.left.shape
    assert np.abs(a.left.astype(int) - frame.left).mean() > 1 and np.abs(a.right.astype(int) - frame.right).mean() > 1
    np.testing.assert_array_equal(a.gt_disparity, frame.gt_disparity)


def test_both_hint_patterns_occur() -> None:
    frame = _frame()
    config = SensorConfig(uniform_hint_prob=0.5)
    patterns = {bool(np.array_equal(sensor_nuisances(frame, np.random.default_rng(s), config).hint, frame.hint))
                for s in range(12)}
    assert patterns == {True, False}


def test_shift_vertically_moves_rows_by_subpixels() -> None:
    image = np.zeros((10, 4), np.float32)
    image[5] = 100
    shifted = shift_vertically(image, 0.25)
    assert shifted[5, 0] == 75 and shifted[6, 0] == 25
