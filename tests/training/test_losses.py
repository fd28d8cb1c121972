"""The objective, term by term, on tiny tensors with hand-computed values."""

from __future__ import annotations

import pytest
import torch

from sdgdepth_cli.training.losses import (
    LossWeights,
    masked_mse,
    masked_smooth_l1,
    sdg_depth_loss,
    stereo_head_weights,
    supervision_mask,
)


def test_head_weights_are_the_references():
    assert stereo_head_weights(True) == pytest.approx((0.25, 0.35, 0.5, 0.5, 0.7, 1.0, 1.0, 1.4, 2.0, 2.0))
    assert stereo_head_weights(False) == pytest.approx((0.25, 0.35, 0.5, 0.5, 0.7, 1.0, 1.0, 1.4, 2.0))


def test_mask_keeps_valid_pixels_inside_the_volume():
    gt = torch.tensor([0.0, 0.5, 191.9, 192.0, 300.0, -1.0])
    assert supervision_mask(gt, 192).tolist() == [False, True, True, False, False, False]


def test_smooth_l1_is_quadratic_below_one_and_linear_above():
    pred = torch.tensor([0.0, 0.5, 3.0, 100.0])
    target = torch.zeros(4)
    mask = torch.tensor([True, True, True, False])
    # (0 + 0.5 * 0.5^2 + (3 - 0.5)) / 3; the masked-out 100 does not count
    assert float(masked_smooth_l1(pred, target, mask)) == pytest.approx((0.125 + 2.5) / 3)
    assert float(masked_mse(pred, target, mask)) == pytest.approx((0.25 + 9.0) / 3)


def test_empty_mask_gives_zero_with_a_gradient_path():
    pred = torch.ones(3, requires_grad=True)
    loss = masked_smooth_l1(pred, torch.zeros(3), torch.zeros(3, dtype=torch.bool))
    assert float(loss.detach()) == 0.0
    loss.backward()
    assert pred.grad is not None and float(pred.grad.abs().sum()) == 0.0


def _outputs(gt: torch.Tensor, head_error: float, hint_error: float, depth: torch.Tensor) -> dict:
    return {"stereo_heads": [gt + head_error for _ in range(10)], "hint": gt + hint_error, "depth": depth}


def test_full_objective_by_hand():
    fb = torch.tensor([10.0])
    gt = torch.tensor([[[[2.0, 0.0], [2.0, 400.0]]]])  # two supervised pixels (2 px = 5 m)
    depth = torch.full_like(gt, 5.5)
    losses = sdg_depth_loss(_outputs(gt, 1.0, 2.0, depth), gt, fb, max_disparity=192)
    # every head is 1 px off: smooth-L1 0.5, weights sum to 9.7
    assert float(losses["stereo"]) == pytest.approx(0.5 * 9.7)
    # hint 2 px off: smooth-L1 1.5, a = 0.5
    assert float(losses["hint"]) == pytest.approx(0.75)
    # depth 0.5 m off: 0.7 * 0.125 + 0.7 * 0.25
    assert float(losses["depth"]) == pytest.approx(0.7 * 0.125 + 0.7 * 0.25)
    assert float(losses["total"]) == pytest.approx(4.85 + 0.75 + 0.2625)


def test_ablations_drop_the_terms_without_parameters():
    fb = torch.tensor([10.0])
    gt = torch.full((1, 1, 2, 2), 2.0)
    outputs = _outputs(gt, 0.0, 2.0, torch.full_like(gt, 5.0))
    outputs["stereo_heads"][-1] = gt + 1.0  # only the DDC head is wrong
    assert float(sdg_depth_loss(outputs, gt, fb, 192, with_propagation=False)["hint"]) == 0.0
    assert float(sdg_depth_loss(outputs, gt, fb, 192)["stereo"]) == pytest.approx(2.0 * 0.5)
    assert float(sdg_depth_loss(outputs, gt, fb, 192, with_conversion=False)["stereo"]) == 0.0


def test_custom_weights_scale_their_terms():
    fb = torch.tensor([10.0])
    gt = torch.full((1, 1, 1, 2), 2.0)
    outputs = _outputs(gt, 0.0, 2.0, torch.full_like(gt, 6.0))
    losses = sdg_depth_loss(outputs, gt, fb, 192, LossWeights(hint=1.0, depth_l1=0.0, depth_l2=2.0))
    assert float(losses["hint"]) == pytest.approx(1.5)
    assert float(losses["depth"]) == pytest.approx(2.0 * 1.0)


def test_wrong_number_of_heads_is_refused():
    gt = torch.full((1, 1, 1, 1), 2.0)
    outputs = _outputs(gt, 0.0, 0.0, gt)
    outputs["stereo_heads"] = outputs["stereo_heads"][:5]
    with pytest.raises(ValueError, match="5 disparity heads"):
        sdg_depth_loss(outputs, gt, torch.tensor([10.0]), 192)


REFERENCE_HEAD_WEIGHTS = (0.5 * 0.5, 0.5 * 0.7, 0.5 * 1.0, 1.0 * 0.5, 1.0 * 0.7, 1.0 * 1.0, 2.0 * 0.5, 2.0 * 0.7, 2.0 * 1.0, 2.0)
"""The authors' weights of the ten heads, coarse to fine, DDC last: scale x per-head weight."""


def test_stereo_term_is_the_reference_formula_on_a_fixed_input():
    g = torch.Generator().manual_seed(7)
    gt = torch.rand(2, 1, 6, 8, generator=g) * 200  # some beyond the 192 px volume
    gt[0, 0, 0] = 0.0  # and some without ground truth
    heads = [gt + torch.randn(gt.shape, generator=g) * (i + 1) for i in range(10)]
    outputs = {"stereo_heads": heads, "hint": gt, "depth": torch.ones_like(gt)}
    mask = (gt > 0) & (gt < 192)
    expected = sum(w * torch.nn.functional.smooth_l1_loss(h[mask], gt[mask], beta=1.0)
                   for w, h in zip(REFERENCE_HEAD_WEIGHTS, heads))
    assert torch.equal(sdg_depth_loss(outputs, gt, torch.tensor([10.0, 20.0]), 192)["stereo"], expected)
