"""Deformable propagation by hand: the window's tap order, where learned offsets move taps, and the
self-correlation weights on features simple enough to follow."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest
import torch
from torch import nn

from sdgdepth_cli.model.config import get_preset, switched_off
from sdgdepth_cli.model.propagation import DeformablePropagation, window_offsets
from sdgdepth_cli.model.shapes import ShapeError


def _dp(learned: bool, radius: int = 1, scale: int = 1) -> DeformablePropagation:
    config = replace(get_preset("lite"), propagation_radius=radius, propagation_scale=scale)
    if not learned:
        config = switched_off(config, ["learned_offsets"])
    return DeformablePropagation(config, guide_channels=4).eval()


def test_window_offsets_vary_dx_slower():
    assert window_offsets(1).tolist() == [[-1, -1], [-1, 0], [-1, 1], [0, -1], [0, 0], [0, 1], [1, -1], [1, 0], [1, 1]]


def test_fixed_taps_come_out_row_by_row_around_each_pixel():
    positions = _dp(learned=False).tap_positions(torch.zeros(1, 2, 3, 4))
    assert positions.shape == (1, 9, 3, 4, 2)
    for tap in range(9):
        dy, dx = divmod(tap, 3)  # row by row: dy slower
        for y in range(3):
            for x in range(4):
                assert positions[0, tap, y, x].tolist() == [x + dx - 1, y + dy - 1], (tap, y, x)


def test_learned_offset_channels_move_their_own_tap_only():
    dp = _dp(learned=True)
    dp.offset_head = nn.Identity()  # the "features" are the offset logits themselves
    logits = torch.zeros(1, 18, 2, 2)  # sigmoid(0) - 0.5 = 0: no displacement
    logits[:, 2 * 7] = 100.0  # tap 7 of window_offsets, (dx, dy) = (1, 0): dx by +offset_range
    logits[:, 2 * 4 : 2 * 4 + 2] = 100.0  # the centre tap, (0, 0): stays on its pixel
    positions = dp.tap_positions(logits)
    moved = 1 * 3 + 2  # (dx, dy) = (1, 0) in row-by-row order
    for tap in range(9):
        dy, dx = divmod(tap, 3)
        shift = dp.offset_range if tap == moved else 0.0
        assert positions[0, tap, 1, 0].tolist() == [0 + dx - 1 + shift, 1 + dy - 1], tap


def test_uniform_features_average_the_hints_in_the_window():
    dp = _dp(learned=False)
    hint = torch.zeros(1, 1, 5, 5)
    hint[0, 0, 2, 2] = 9.0
    propagated, confidence = dp.propagate(torch.ones(1, 3, 5, 5), hint)
    # equal correlations: every tap weighs 1/9; one of the 9 taps around (1, 1) .. (3, 3) holds 9 px
    assert propagated[0, 0, 1:4, 1:4].flatten().tolist() == pytest.approx([1.0] * 9)
    assert confidence[0, 0, 1:4, 1:4].flatten().tolist() == pytest.approx([1 / 9] * 9)
    assert float(propagated[0, 0, 0, 0]) == 0.0 and float(confidence[0, 0, 0, 0]) == 0.0  # out of reach


def test_taps_are_weighted_by_the_softmax_of_their_correlation():
    dp = _dp(learned=False)
    features = torch.zeros(1, 1, 5, 5)
    features[0, 0, 2, 2] = 1.0  # only the hint's own pixel correlates with itself: logit 1 / sqrt(1)
    hint = torch.zeros(1, 1, 5, 5)
    hint[0, 0, 2, 2] = 9.0
    propagated, confidence = dp.propagate(features, hint)
    share = math.e / (math.e + 8)
    assert float(propagated[0, 0, 2, 2]) == pytest.approx(9.0 * share)
    assert float(confidence[0, 0, 2, 2]) == pytest.approx(share)
    assert float(propagated[0, 0, 1, 1]) == pytest.approx(1.0)  # its neighbours' logits are all 0


def test_propagated_hints_come_back_at_full_resolution_in_full_resolution_pixels():
    dp = _dp(learned=False, scale=2)
    hint = torch.full((1, 1, 8, 8), 4.0)  # 2 px at 1/2 resolution
    propagated, confidence = dp.propagate(torch.ones(1, 3, 4, 4), hint)
    assert propagated.shape == confidence.shape == (1, 1, 8, 8)
    assert torch.allclose(propagated, hint) and torch.allclose(confidence, torch.ones_like(hint))


def test_dp_names_a_bad_shape():
    dp = _dp(learned=False, scale=2)
    with pytest.raises(ShapeError, match=r"hint must be \(1, 1, 8, 8\), got \(1, 1, 8, 6\)"):
        dp.propagate(torch.ones(1, 3, 4, 4), torch.zeros(1, 1, 8, 6))
    with pytest.raises(ShapeError, match="left must be"):
        dp(torch.ones(1, 4, 4, 4), torch.zeros(1, 1, 8, 8), torch.zeros(1, 1, 8, 8))


def test_each_frame_of_a_batch_is_propagated_as_if_alone():
    torch.manual_seed(4)
    dp = _dp(learned=True, radius=2)
    features = torch.randn(3, get_preset("lite").unet_channels, 6, 9)
    hint = torch.rand(3, 1, 6, 9) * (torch.rand(3, 1, 6, 9) < 0.3)
    with torch.no_grad():
        batched = dp.propagate(features, hint)
        alone = [dp.propagate(features[i : i + 1], hint[i : i + 1]) for i in range(3)]
    for got, expected in zip(batched, (torch.cat(maps) for maps in zip(*alone))):
        torch.testing.assert_close(got, expected, rtol=1e-5, atol=1e-6)
