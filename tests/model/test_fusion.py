"""Prior fusion: the warp it judges by, and an untrained network returning the prior."""

from __future__ import annotations

import torch

from sdgdepth_cli.model import DepthModel, SDGDepthNet, get_preset
from sdgdepth_cli.model.fusion import PriorFusion, warp_to_left


def test_warp_to_left_undoes_a_horizontal_shift() -> None:
    left = torch.rand(1, 3, 8, 32) * 255
    right = torch.roll(left, -5, dims=-1)  # a point at x in the left view is at x - 5 in the right
    warped = warp_to_left(right, torch.full((1, 1, 8, 32), 5.0))
    assert torch.allclose(warped[..., 5:], left[..., 5:], atol=1e-3)
    assert not warped[..., :4].any()  # sampled outside the right image


def test_fusion_starts_at_the_prior_and_moves_with_its_weight() -> None:
    torch.manual_seed(0)
    fusion = PriorFusion(192, scale=4, width=4, bottleneck=8, initial_logit=-4.0).eval()
    left = torch.rand(1, 3, 128, 256) * 255
    prior, stereo = torch.full((1, 1, 128, 256), 10.0), torch.full((1, 1, 128, 256), 30.0)
    fused, weight = fusion(left, left, prior, stereo, torch.ones_like(prior))
    assert torch.allclose(weight, torch.sigmoid(torch.tensor(-4.0)))
    assert torch.allclose(fused, prior + weight * 20)
    torch.nn.init.constant_(fusion.weight_head.bias, 4.0)
    fused, _ = fusion(left, left, prior, stereo, torch.ones_like(prior))
    assert float(fused.detach().mean()) > 29


def test_guided_preset_predicts_the_prior_keys_and_a_dense_depth() -> None:
    torch.manual_seed(0)
    model = DepthModel(SDGDepthNet(get_preset("guided")), "guided", torch.device("cpu"))
    left = torch.rand(1, 3, 100, 150) * 255
    hint = torch.zeros(1, 1, 100, 150)
    hint[..., 50::4, ::3] = 20.0
    out = model.predict(left, torch.roll(left, -20, dims=-1), hint, 380.0)
    assert out["prior"].shape == (1, 100, 150) and out["stereo_weight"].shape == (1, 100, 150)
    assert torch.allclose(out["prior"], torch.tensor(20.0), atol=1e-3)
    assert bool(torch.isfinite(out["depth"]).all()) and bool((out["depth"] > 0).all())
