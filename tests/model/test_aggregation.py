"""The uncertainty-driven search by hand: soft-argmax moments, the search range, whole-pixel samples."""

from __future__ import annotations

import math

import pytest
import torch

from sdgdepth_cli.model.aggregation import disparity_moments, search_range, upsample_range, whole_pixel_samples


def _cell(*values: float) -> torch.Tensor:
    return torch.tensor(values).view(1, -1, 1, 1)


def test_moments_of_a_two_point_distribution():
    mean, std = disparity_moments(_cell(0.25, 0.75), _cell(2.0, 6.0))
    assert float(mean) == 5.0  # 0.25 * 2 + 0.75 * 6
    assert float(std) == pytest.approx(math.sqrt(0.25 * 9 + 0.75 * 1))


def test_search_range_widens_symmetrically_then_clamps():
    def ranges(low: float, high: float) -> list[float]:
        lo, hi = search_range(_cell(low), _cell(high), min_width=4, limit=10)
        return [float(lo), float(hi)]

    assert ranges(5.0, 6.0) == [3.5, 7.5]  # 1 px wide: widened by 1.5 px on each side
    assert ranges(2.0, 9.0) == [2.0, 9.0]  # wide enough already
    assert ranges(1.0, 2.0) == [0.0, 3.5]  # clamped at 0 ...
    assert ranges(8.0, 9.0) == [6.5, 10.0]  # ... and at the limit


def test_samples_are_whole_pixels_inside_and_at_the_range_bounds():
    samples = whole_pixel_samples(_cell(0.0), _cell(6.0), count=5)
    assert samples.flatten().tolist() == [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    # step 0.5: inner 3.0, 3.5, 4.0 truncated to 3, 3, 4; floor(2.5) and ceil(4.5) at the ends
    assert whole_pixel_samples(_cell(2.5), _cell(4.5), count=3).flatten().tolist() == [2.0, 3.0, 3.0, 4.0, 5.0]


def test_range_upsampling_doubles_disparities_and_interpolates_aligned_corners():
    assert upsample_range(torch.tensor([[[[1.0, 3.0]]]]), (1, 3)).flatten().tolist() == [2.0, 4.0, 6.0]
