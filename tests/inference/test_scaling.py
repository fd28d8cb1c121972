"""Resampling for ``infer --scale``: hints keep the nearest surface, maps come back sharp and exact-size."""

from __future__ import annotations

import numpy as np
import pytest

from sdgdepth_cli.inference.scaling import (
    floor_scale,
    range_scale,
    resample_hint,
    resize_image,
    restore_map,
    restore_maps,
    scaled_size,
)

NEAR, FAR = 40.0, 10.0  # disparities [px] of a foreground and a background surface


def edge_hint(height: int, width: int, edge: int, density: float = 0.3, seed: int = 0) -> np.ndarray:
    """Sparse hints of a near surface left of column ``edge`` and a far one right of it."""
    rng = np.random.default_rng(seed)
    surface = np.where(np.arange(width)[None] < edge, NEAR, FAR).repeat(height, 0)
    return np.where(rng.random((height, width)) < density, surface, 0).astype(np.float32)


class TestResampleHint:
    @pytest.mark.parametrize("size", [(20, 31), (13, 17), (7, 9)])
    def test_at_a_depth_edge_every_value_is_one_surfaces_never_a_mix(self, size):
        hint = edge_hint(40, 61, edge=29)
        out = resample_hint(hint, size)
        ratio = size[1] / 61
        assert out.shape == size and out.dtype == np.float32
        assert set(np.unique(out)) <= {0.0, np.float32(NEAR * ratio), np.float32(FAR * ratio)}

    def test_the_nearest_surface_of_an_output_pixel_wins(self):
        hint = np.zeros((4, 4), np.float32)
        hint[0, 1], hint[1, 0] = FAR, NEAR  # one near and one far point in output pixel (0, 0)
        hint[3, 3] = FAR
        out = resample_hint(hint, (2, 2))
        np.testing.assert_array_equal(out, [[NEAR / 2, 0], [0, FAR / 2]])

    def test_points_land_in_the_pixel_holding_their_centre_and_none_are_invented(self):
        hint = edge_hint(50, 70, edge=35, density=0.02, seed=3)
        out = resample_hint(hint, (25, 35))
        rows, cols = np.nonzero(hint)
        assert np.count_nonzero(out) <= rows.size
        assert np.all(out[rows // 2, cols // 2] > 0)  # every hint kept a pixel of its own block

    def test_the_same_size_is_returned_unchanged_and_a_bad_shape_is_refused(self):
        hint = edge_hint(10, 12, edge=6)
        assert resample_hint(hint, (10, 12)) is hint
        with pytest.raises(ValueError, match=r"must be \(H, W\)"):
            resample_hint(hint[None], (5, 6))


class TestRoundTrip:
    @pytest.mark.parametrize("height, width", [(375, 1242), (1201, 1919), (37, 53), (5, 3)])
    @pytest.mark.parametrize("scale", [0.5, 0.33, 0.77])
    def test_odd_sizes_come_back_exactly(self, height, width, scale):
        small = scaled_size(height, width, scale)
        image = np.zeros((height, width, 3), np.uint8)
        assert resize_image(image, small).shape == (*small, 3)
        depth = np.zeros(small, np.float32)
        assert restore_map(depth, (height, width), disparity=False).shape == (height, width)

    def test_a_depth_edge_stays_sharp_and_in_place(self):
        height, width, edge = 75, 249, 120
        depth = np.where(np.arange(width)[None] < edge, 5.0, 50.0).repeat(height, 0).astype(np.float32)
        small = cv_nearest(depth, scaled_size(height, width, 0.5))
        back = restore_map(small, (height, width), disparity=False)
        assert set(np.unique(back)) == {5.0, 50.0}  # no depth between the two surfaces
        wrong = np.count_nonzero(back != depth, axis=1)
        assert np.all(wrong <= 1)  # the edge moves by at most one input pixel

    def test_disparities_scale_back_and_depth_and_confidence_do_not(self):
        maps = {"depth": np.full((2, 3), 7.0, np.float32), "refined_disparity": np.full((2, 3), 4.0, np.float32),
                "hint": np.full((2, 3), 2.0, np.float32), "confidence": np.full((2, 3), 0.5, np.float32)}
        back = restore_maps(maps, (4, 6))
        assert {name: float(values[0, 0]) for name, values in back.items()} == {
            "depth": 7.0, "refined_disparity": 8.0, "hint": 4.0, "confidence": 0.5}
        assert all(values.shape == (4, 6) for values in back.values())


def cv_nearest(values: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """A map at ``size`` sampled at the pixel centres (what the network would return, sharp)."""
    rows = ((2 * np.arange(size[0]) + 1) * values.shape[0]) // (2 * size[0])
    cols = ((2 * np.arange(size[1]) + 1) * values.shape[1]) // (2 * size[1])
    return values[rows][:, cols]


def test_scales_are_checked_and_floored_to_steps():
    with pytest.raises(ValueError, match="scale must be in"):
        scaled_size(10, 10, 1.5)
    assert floor_scale(0.629) == 0.62 and range_scale(300.0, 190.0) == 0.63 and range_scale(190.0, 190.0) == 1.0


@pytest.mark.parametrize("module", ["scaling", "memory", "plan"])
def test_the_examples_in_the_docstrings_hold(module):
    import doctest
    import importlib

    failed, tried = doctest.testmod(importlib.import_module(f"sdgdepth_cli.inference.{module}"))
    assert failed == 0 and (tried > 0 or module == "plan")
