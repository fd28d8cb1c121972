"""The Gaussian modulations by hand: 1 - m + m * a * exp(-(h - d)^2 / (2 w^2)) at a few cells."""

from __future__ import annotations

import math

import pytest
import torch

from sdgdepth_cli.model.modulation import confidence_weights, raw_hint_weights, subsample_hint

CANDIDATES = torch.tensor([2.0, 3.0, 5.0]).view(1, 3, 1, 1)


def test_raw_hints_scale_their_pixel_by_the_gain_and_leave_the_others():
    hint = torch.tensor([[[[3.0, 0.0]]]])  # a hint of 3 px, then no hint
    weights = raw_hint_weights(CANDIDATES, hint, gain=10.0, width=2.0)
    assert weights.shape == (1, 3, 1, 2)
    # m = 1: 10 * exp(-(3 - d)^2 / (2 * 2^2)) for d = 2, 3, 5
    assert weights[0, :, 0, 0].tolist() == pytest.approx([10 * math.exp(-1 / 8), 10.0, 10 * math.exp(-4 / 8)])
    assert weights[0, :, 0, 1].tolist() == [1.0, 1.0, 1.0]  # m = 0


def test_confidence_gates_and_scales_the_propagated_hints():
    hint = torch.tensor([[[[3.0, 3.0, 3.0]]]])
    confidence = torch.tensor([[[[0.5, 0.4, 0.1]]]])  # above, at and below rho = 0.4
    weights = confidence_weights(CANDIDATES, hint, confidence, gain=2.0, width=8.0, threshold=0.4)
    # m = 1, a = 0.5 * 2: exp(-(3 - d)^2 / 128)
    assert weights[0, :, 0, 0].tolist() == pytest.approx([math.exp(-1 / 128), 1.0, math.exp(-4 / 128)])
    assert weights[0, :, 0, 1].tolist() == [1.0, 1.0, 1.0]  # not above the threshold
    assert weights[0, :, 0, 2].tolist() == [1.0, 1.0, 1.0]


def test_hints_are_point_sampled_and_rescaled_to_the_coarse_grid():
    hint = torch.arange(16.0).view(1, 1, 4, 4)
    assert subsample_hint(hint, 2).flatten().tolist() == [0.0, 1.0, 4.0, 5.0]  # pixels 0, 2, 8, 10, halved
    assert subsample_hint(hint, 2, rescale=False).flatten().tolist() == [0.0, 2.0, 8.0, 10.0]
