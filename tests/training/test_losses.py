"""The objective, term by term, on tiny tensors with hand-computed values."""

from __future__ import annotations

import dataclasses
import math

import pytest
import torch

from sdgdepth_cli.model.outputs import Head, NetworkOutput, SupervisedHead
from sdgdepth_cli.training.losses import (
    SELECTION_MARGIN_CAP,
    STEREO_HEAD_WEIGHTS,
    masked_mse,
    masked_smooth_l1,
    sdg_depth_loss,
    selection_loss,
    supervision_mask,
)
from sdgdepth_cli.training.options import LossWeights

REFERENCE_HEAD_WEIGHTS = (0.5 * 0.5, 0.5 * 0.7, 0.5 * 1.0, 1.0 * 0.5, 1.0 * 0.7, 1.0 * 1.0, 2.0 * 0.5, 2.0 * 0.7, 2.0 * 1.0, 2.0)
"""The authors' weights of the ten heads, coarse to fine, DDC last: scale x per-head weight."""


def test_head_weights_are_the_references():
    assert list(STEREO_HEAD_WEIGHTS) == list(Head)  # every head has a weight
    assert [STEREO_HEAD_WEIGHTS[h] for h in Head] == list(REFERENCE_HEAD_WEIGHTS)
    assert REFERENCE_HEAD_WEIGHTS == pytest.approx((0.25, 0.35, 0.5, 0.5, 0.7, 1.0, 1.0, 1.4, 2.0, 2.0))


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


def _outputs(gt: torch.Tensor, heads: dict[Head, torch.Tensor], hint: torch.Tensor, depth: torch.Tensor) -> NetworkOutput:
    """Training-mode outputs whose only meaningful fields are the ones the loss reads."""
    return NetworkOutput(depth, gt, gt, gt, gt, hint, torch.ones_like(gt),
                         heads=tuple(SupervisedHead(h, d) for h, d in heads.items()))


def _uniform(gt: torch.Tensor, head_error: float, hint_error: float, depth: torch.Tensor,
             heads: tuple[Head, ...] = tuple(Head)) -> NetworkOutput:
    return _outputs(gt, {h: gt + head_error for h in heads}, gt + hint_error, depth)


def test_full_objective_by_hand():
    fb = torch.tensor([10.0])
    gt = torch.tensor([[[[2.0, 0.0], [2.0, 400.0]]]])  # two supervised pixels (2 px = 5 m)
    depth = torch.full_like(gt, 5.5)
    losses = sdg_depth_loss(_uniform(gt, 1.0, 2.0, depth), gt, fb, max_disparity=192)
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
    heads = {h: gt.clone() for h in Head} | {Head.REFINED: gt + 1.0}  # only the DDC head is wrong
    outputs = _outputs(gt, heads, gt + 2.0, torch.full_like(gt, 5.0))
    assert float(sdg_depth_loss(outputs, gt, fb, 192, with_propagation=False)["hint"]) == 0.0
    assert float(sdg_depth_loss(outputs, gt, fb, 192)["stereo"]) == pytest.approx(2.0 * 0.5)
    del heads[Head.REFINED]  # what the network returns without DDC
    assert float(sdg_depth_loss(_outputs(gt, heads, gt, gt), gt, fb, 192)["stereo"]) == 0.0


def test_custom_weights_scale_their_terms():
    fb = torch.tensor([10.0])
    gt = torch.full((1, 1, 1, 2), 2.0)
    outputs = _uniform(gt, 0.0, 2.0, torch.full_like(gt, 6.0))
    losses = sdg_depth_loss(outputs, gt, fb, 192, LossWeights(hint=1.0, depth_l1=0.0, depth_l2=2.0))
    assert float(losses["hint"]) == pytest.approx(1.5)
    assert float(losses["depth"]) == pytest.approx(2.0 * 1.0)


def test_outputs_without_heads_are_refused():
    gt = torch.full((1, 1, 1, 1), 2.0)
    with pytest.raises(ValueError, match="no supervised disparity heads"):
        sdg_depth_loss(_uniform(gt, 0.0, 0.0, gt, heads=()), gt, torch.tensor([10.0]), 192)


def _fixed_heads() -> tuple[torch.Tensor, dict[Head, torch.Tensor]]:
    g = torch.Generator().manual_seed(7)
    gt = torch.rand(2, 1, 6, 8, generator=g) * 200  # some beyond the 192 px volume
    gt[0, 0, 0] = 0.0  # and some without ground truth
    return gt, {h: gt + torch.randn(gt.shape, generator=g) * (i + 1) for i, h in enumerate(Head)}


def test_stereo_term_is_the_reference_formula_on_a_fixed_input():
    gt, heads = _fixed_heads()
    mask = (gt > 0) & (gt < 192)
    expected = sum(w * torch.nn.functional.smooth_l1_loss(h[mask], gt[mask], beta=1.0)
                   for w, h in zip(REFERENCE_HEAD_WEIGHTS, heads.values()))
    outputs = _outputs(gt, heads, gt, torch.ones_like(gt))
    assert torch.equal(sdg_depth_loss(outputs, gt, torch.tensor([10.0, 20.0]), 192)["stereo"], expected)


def test_the_heads_order_does_not_weight_them():
    gt, heads = _fixed_heads()
    fb = torch.tensor([10.0, 20.0])
    forward = sdg_depth_loss(_outputs(gt, heads, gt, gt), gt, fb, 192)["stereo"]
    backward = sdg_depth_loss(_outputs(gt, dict(reversed(heads.items())), gt, gt), gt, fb, 192)["stereo"]
    torch.testing.assert_close(backward, forward, rtol=1e-6, atol=0)


def test_selection_term_by_hand():
    """Stereo nearer on pixel 0 (errors 0 vs 3: weight 3), the prior on pixel 1 (5 vs 1: 4), a tie
    on pixel 2 (no weight) and no ground truth on pixel 3: BCE of the weights 0.8, 0.3 against 1, 0."""
    gt = torch.tensor([[[[10.0, 10.0, 10.0, 0.0]]]])
    stereo = torch.tensor([[[[10.0, 15.0, 12.0, 4.0]]]])
    prior = torch.tensor([[[[13.0, 11.0, 8.0, 9.0]]]])
    weight = torch.tensor([[[[0.8, 0.3, 0.5, 0.9]]]], requires_grad=True)
    loss = selection_loss(weight, stereo, prior, gt, supervision_mask(gt, 192))
    expected = (3 * -math.log(0.8) + 4 * -math.log(0.7)) / 7
    assert float(loss.detach()) == pytest.approx(expected)
    loss.backward()
    assert float(weight.grad[0, 0, 0, 0]) < 0 < float(weight.grad[0, 0, 0, 1])  # towards stereo, towards the prior
    assert float(weight.grad[0, 0, 0, 2]) == 0.0 == float(weight.grad[0, 0, 0, 3])


def test_selection_term_caps_a_pixel_s_weight():
    gt = torch.tensor([[[[10.0, 10.0]]]])
    stereo = torch.tensor([[[[10.0, 10.0]]]])
    prior = torch.tensor([[[[50.0, 12.0]]]])  # 40 px off counts as SELECTION_MARGIN_CAP, 2 px off as 2
    weight = torch.tensor([[[[0.5, 0.9]]]])
    expected = (SELECTION_MARGIN_CAP * -math.log(0.5) + 2 * -math.log(0.9)) / (SELECTION_MARGIN_CAP + 2)
    assert float(selection_loss(weight, stereo, prior, gt, gt > 0)) == pytest.approx(expected)


def test_selection_term_joins_the_objective_only_when_asked():
    fb = torch.tensor([10.0])
    gt = torch.full((1, 1, 1, 2), 2.0)
    outputs = _uniform(gt, 0.0, 0.0, torch.full_like(gt, 5.0))
    assert "selection" not in sdg_depth_loss(outputs, gt, fb, 192)
    with pytest.raises(ValueError, match="prior fusion"):
        sdg_depth_loss(outputs, gt, fb, 192, LossWeights(selection=1.0))
    fused = dataclasses.replace(outputs, disparity_half=gt + 1.0, prior=gt, stereo_weight=torch.full_like(gt, 0.5))
    losses = sdg_depth_loss(fused, gt, fb, 192, LossWeights(selection=2.0))
    assert float(losses["selection"]) == pytest.approx(2.0 * -math.log(0.5))
    assert float(losses["total"]) == pytest.approx(float(losses["stereo"] + losses["hint"] + losses["depth"]
                                                        + losses["selection"]))


def test_loss_weights_refuse_negative_or_non_finite_values():
    with pytest.raises(ValueError, match="finite and non-negative"):
        LossWeights(selection=-1.0)
    with pytest.raises(ValueError, match="finite and non-negative"):
        LossWeights(hint=float("nan"))
