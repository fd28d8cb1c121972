"""LiDAR simulated from dense ground truth: density, unknown pixels, seeding, scan-line shape."""

from __future__ import annotations

import numpy as np
import pytest

from sdgdepth_cli.datasets.simulated_lidar import lines_for_density, scan_line_hints, simulated_hints, uniform_hints


def _truth() -> np.ndarray:
    truth = np.linspace(1, 20, 200 * 300, dtype=np.float32).reshape(200, 300)
    truth[:50] = 0          # unknown rows
    truth[60:70, :] = np.inf  # unknown too (a PFM's inf)
    return truth


@pytest.mark.parametrize("pattern", ["uniform", "lines"])
def test_hints_cover_the_density_and_never_unknown_ground_truth(pattern) -> None:
    truth = _truth()
    hints = simulated_hints(truth, pattern, 0.05, np.random.default_rng(0))
    kept = hints > 0
    assert np.all(np.isfinite(hints)) and not kept[:50].any() and not kept[60:70].any()
    np.testing.assert_array_equal(hints[kept], truth[kept])
    expected = 0.05 if pattern == "uniform" else 0.05 * (np.isfinite(truth) & (truth > 0)).mean()  # lines lose unknown rows
    assert abs(kept.mean() - expected) < 0.01
    np.testing.assert_array_equal(hints, simulated_hints(truth, pattern, 0.05, np.random.default_rng(0)))
    assert not np.array_equal(hints, simulated_hints(truth, pattern, 0.05, np.random.default_rng(1)))


def test_scan_lines_hold_at_most_one_point_per_column_and_line_and_lose_the_dropout() -> None:
    truth = np.full((120, 400), 5.0, np.float32)
    hints = scan_line_hints(truth, 12, np.random.default_rng(3), dropout=0.1)
    per_column = (hints > 0).sum(axis=0)
    assert per_column.max() <= 12 and abs(per_column.mean() - 12 * 0.9) < 0.6
    assert lines_for_density(0.05, 120) == 7 and lines_for_density(1e-6, 120) == 1


def test_unknown_pattern_is_refused() -> None:
    with pytest.raises(ValueError, match="unknown hint pattern 'rings'"):
        simulated_hints(_truth(), "rings", 0.05, np.random.default_rng(0))
    assert uniform_hints(np.zeros((4, 4), np.float32), 0.5, np.random.default_rng(0)).sum() == 0
