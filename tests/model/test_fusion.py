"""Prior fusion: the warp it judges by, and an untrained network returning the prior."""

from __future__ import annotations

from dataclasses import replace

import pytest
import torch

from sdgdepth_cli.model import DepthModel, SDGDepthNet, get_preset
from sdgdepth_cli.model.fusion import PriorFusion, hint_range, warp_to_left


def test_warp_to_left_undoes_a_horizontal_shift() -> None:
    left = torch.rand(1, 3, 8, 32) * 255
    right = torch.roll(left, -5, dims=-1)  # a point at x in the left view is at x - 5 in the right
    warped = warp_to_left(right, torch.full((1, 1, 8, 32), 5.0))
    assert torch.allclose(warped[..., 5:], left[..., 5:], atol=1e-3)
    assert not warped[..., :4].any()  # sampled outside the right image


def test_a_frame_without_hints_gets_stereo_not_the_empty_prior() -> None:
    torch.manual_seed(0)
    model = DepthModel(SDGDepthNet(get_preset("guided")), "guided", torch.device("cpu"))
    left = torch.rand(2, 3, 128, 256) * 255
    hints = torch.zeros(2, 1, 128, 256)
    hints[1, :, ::4, ::3] = 10.0  # the second frame has hints: its prior stays
    out = model.predict(left, torch.roll(left, -10, dims=-1), hints, torch.tensor([400.0, 400.0]))
    assert torch.equal(out["stereo_weight"][0], torch.ones_like(out["stereo_weight"][0]))
    assert torch.allclose(out["depth"][0], 400.0 / out["refined_disparity"][0].clamp(min=400.0 / 250.0), rtol=1e-4)
    assert float(out["depth"][0].max()) < 250.0  # not the empty prior read as infinitely far
    assert float(out["stereo_weight"][1].max()) < 0.5


def test_fusion_starts_at_the_priors_switching_with_depth() -> None:
    torch.manual_seed(0)
    fusion = PriorFusion(192, scale=4, width=4, bottleneck=8, initial_stereo_logit=-5.0,
                         switch_depth=20.0, switch_width=5.0).eval()
    left = torch.rand(1, 3, 128, 256) * 255
    fb = torch.tensor([400.0])
    near = torch.full((1, 1, 128, 256), 40.0)  # 10 m
    near[..., 128:] = 8.0  # 50 m on the right half
    priors = torch.cat((near, near * 0.9), dim=1)
    stereo = torch.full_like(near, 30.0)
    fused, prior, weight = fusion(left, left, priors, stereo, torch.ones_like(near), near, fb)
    share = torch.softmax(torch.tensor([0.0, -2.0, -5.0]), 0)  # at 10 m: (10 - 20) / 5
    far = torch.softmax(torch.tensor([0.0, 6.0, -5.0]), 0)  # at 50 m the depth average dominates
    assert torch.allclose(weight[..., :128], share[2]) and torch.allclose(weight[..., 128:], far[2])
    assert torch.allclose(prior[..., :128], (share[0] * 40 + share[1] * 36) / (share[0] + share[1]))
    assert torch.allclose(prior[..., 128:], (far[0] * 8 + far[1] * 7.2) / (far[0] + far[1]))
    assert torch.allclose(fused, prior * (1 - weight) + 30 * weight, atol=1e-4)


def test_guided_preset_predicts_the_prior_keys_and_a_dense_depth() -> None:
    torch.manual_seed(0)
    model = DepthModel(SDGDepthNet(get_preset("guided")), "guided", torch.device("cpu"))
    left = torch.rand(1, 3, 100, 150) * 255
    hint = torch.zeros(1, 1, 100, 150)
    hint[..., 50::4, ::3] = 20.0
    out = model.predict(left, torch.roll(left, -20, dims=-1), hint, 380.0)
    assert out["prior"].shape == (1, 100, 150) and out["stereo_weight"].shape == (1, 100, 150)
    assert torch.allclose(out["prior"], torch.tensor(20.0), atol=1e-3)
    assert float(out["stereo_weight"].max()) < 0.01
    assert bool(torch.isfinite(out["depth"]).all()) and bool((out["depth"] > 0).all())


def test_ddc_corrects_only_the_stereo_share_of_a_fused_disparity() -> None:
    from sdgdepth_cli.model.ddc import DisparityDepthConversion

    torch.manual_seed(0)
    ddc = DisparityDepthConversion(get_preset("guided")).eval()
    torch.nn.init.normal_(ddc.disparity_head.conv.weight, std=1.0)  # a residual far from zero
    left, right = torch.rand(1, 3, 128, 256) * 255, torch.rand(1, 3, 128, 256) * 255
    disparity, fb = torch.full((1, 1, 128, 256), 12.0), torch.tensor([380.0])
    share = torch.zeros(1, 1, 128, 256)
    share[..., 64:] = 1.0
    with torch.no_grad():
        full, _ = ddc(left, right, disparity, fb)
        shared, depth = ddc(left, right, disparity, fb, residual_share=share)
    assert float((full - disparity).abs().max()) > 1e-3
    assert torch.equal(shared[..., :64], disparity[..., :64])  # the prior's pixels are left exact
    assert torch.equal(shared[..., 64:], full[..., 64:])
    assert torch.allclose(depth, 380.0 / (shared + 1e-6))


def test_guided_network_hands_its_stereo_weight_to_ddc(monkeypatch) -> None:
    torch.manual_seed(0)
    network = SDGDepthNet(get_preset("guided")).eval()
    seen = []
    real = network.conversion.forward
    monkeypatch.setattr(network.conversion, "forward", lambda *a: seen.append(a[-1]) or real(*a))
    hint = torch.zeros(1, 1, 128, 256)
    hint[..., ::4, ::3] = 10.0
    with torch.no_grad():
        out = network(torch.rand(1, 3, 128, 256) * 255, torch.rand(1, 3, 128, 256) * 255, hint, torch.tensor([380.0]))
    assert len(seen) == 1 and torch.equal(seen[0], out.stereo_weight)


def test_hint_range_spans_the_hints_of_the_square_window() -> None:
    hint = torch.zeros(1, 1, 9, 9)
    hint[0, 0, 2, 2], hint[0, 0, 6, 6] = 5.0, 30.0
    low, high = hint_range(hint, 2)
    assert low[0, 0, 4, 4] == 5.0 and high[0, 0, 4, 4] == 30.0  # both corners 2 px away
    assert low[0, 0, 0, 0] == high[0, 0, 0, 0] == 5.0  # only the first in reach
    assert low[0, 0, 0, 8] == high[0, 0, 0, 8] == 0.0  # none in reach
    assert low[0, 0, 8, 8] == high[0, 0, 8, 8] == 30.0


def test_stereo_outside_the_hints_range_falls_back_to_the_prior() -> None:
    torch.manual_seed(0)
    fusion = PriorFusion(192, scale=4, width=4, bottleneck=8, initial_stereo_logit=5.0,  # stereo favoured
                         switch_depth=20.0, switch_width=5.0, evidence=(4, 1.0)).eval()
    left = torch.rand(1, 3, 128, 128) * 255
    hint = torch.zeros(1, 1, 128, 128)
    hint[..., ::4, ::4] = 20.0
    hint[..., ::4, 64::4] = 40.0  # a near surface on the right half
    priors = torch.full((1, 2, 128, 128), 20.0)  # a prior that missed the near surface
    stereo = torch.full_like(hint, 40.0)  # right on the right half, 20 px off on the left one
    with torch.no_grad():
        fused, prior, weight = fusion(left, left, priors, stereo, torch.ones_like(hint), hint, torch.tensor([400.0]))
    assert float(weight[..., 70:].min()) > 0.98 and torch.allclose(fused[..., 70:], stereo[..., 70:], atol=0.3)
    assert float(weight[..., :56].max()) < 1e-6 and torch.allclose(fused[..., :56], prior[..., :56])
    ungated = PriorFusion(192, scale=4, width=4, bottleneck=8, initial_stereo_logit=5.0,
                          switch_depth=20.0, switch_width=5.0).eval()
    with torch.no_grad():
        _, _, weight = ungated(left, left, priors, stereo, torch.ones_like(hint), hint, torch.tensor([400.0]))
    assert float(weight[..., :56].min()) > 0.98


def test_the_gate_leaves_frames_without_hints_to_stereo() -> None:
    torch.manual_seed(0)
    config = replace(get_preset("guided"), fusion_evidence_radius=8)
    model = DepthModel(SDGDepthNet(config), "guided", torch.device("cpu"))
    left = torch.rand(1, 3, 128, 256) * 255
    out = model.predict(left, torch.roll(left, -10, dims=-1), torch.zeros(1, 1, 128, 256), 400.0)
    assert torch.equal(out["stereo_weight"], torch.ones_like(out["stereo_weight"]))


@pytest.mark.parametrize("field, value", [("fusion_evidence_radius", 0), ("fusion_evidence_tolerance", 0.0),
                                          ("fusion_evidence_tolerance", float("nan"))])
def test_gate_settings_are_checked(field: str, value: float) -> None:
    with pytest.raises(ValueError, match=field):
        replace(get_preset("guided"), **{field: value})


def test_the_prior_stays_a_blend_of_the_priors_where_stereo_takes_all_the_weight() -> None:
    torch.manual_seed(0)
    fusion = PriorFusion(192, scale=4, width=4, bottleneck=8, initial_stereo_logit=200.0,  # the priors' weights underflow
                         switch_depth=20.0, switch_width=5.0, evidence=(2, 1.0)).eval()
    left = torch.rand(1, 3, 128, 128) * 255
    hint = torch.zeros(1, 1, 128, 128)
    hint[..., ::16, ::16] = 20.0
    priors = torch.cat((torch.full_like(hint, 20.0), torch.full_like(hint, 18.0)), dim=1)
    stereo = torch.full_like(hint, 60.0)  # far from every hint: the gate gives it no weight
    with torch.no_grad():
        fused, prior, weight = fusion(left, left, priors, stereo, torch.ones_like(hint), hint, torch.tensor([400.0]))
    assert float(prior.min()) >= 18.0 and float(prior.max()) <= 20.0
    assert float(weight.max()) < 1e-6 and float(fused.min()) >= 18.0 and float(fused.max()) <= 20.0
