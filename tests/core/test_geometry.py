"""depth <-> disparity with a rectified pair's focal x baseline."""

from __future__ import annotations

import numpy as np
import pytest

from sdgdepth_cli.core.geometry import depth_to_disparity, disparity_to_depth

KITTI_FB = 721.5377 * 0.5327254


def test_depth_to_disparity_follows_focal_baseline_over_depth():
    depth = np.array([[10.0, 0.0], [KITTI_FB, 2.0]], dtype=np.float32)
    disparity = depth_to_disparity(depth, KITTI_FB)
    assert disparity.dtype == np.float32
    np.testing.assert_allclose(disparity, [[KITTI_FB / 10, 0], [1.0, KITTI_FB / 2]], rtol=1e-6)


def test_round_trip_keeps_values_and_no_value():
    rng = np.random.default_rng(1)
    depth = rng.uniform(1, 80, (5, 6)).astype(np.float32)
    depth[rng.random(depth.shape) < 0.5] = 0
    back = disparity_to_depth(depth_to_disparity(depth, KITTI_FB), KITTI_FB)
    np.testing.assert_allclose(back, depth, rtol=1e-6)
    np.testing.assert_array_equal(back == 0, depth == 0)


def test_invalid_inputs_become_no_value():
    values = np.array([np.nan, np.inf, -3.0, 0.0], dtype=np.float32)
    assert depth_to_disparity(values, 100.0).tolist() == [0, 0, 0, 0]
    assert disparity_to_depth(values, 100.0).tolist() == [0, 0, 0, 0]


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan")])
def test_focal_baseline_must_be_positive(bad):
    with pytest.raises(ValueError, match="focal x baseline"):
        depth_to_disparity(np.ones((2, 2)), bad)
