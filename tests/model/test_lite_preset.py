"""The CPU-sized ``lite`` preset: a valid network of the same components, much smaller."""

from __future__ import annotations

import torch

from sdgdepth_cli.model import DepthModel, SDGDepthNet, get_preset


def test_lite_is_the_official_architecture_narrowed():
    lite, official = get_preset("lite"), get_preset("official")
    assert lite.max_disparity == official.max_disparity and lite.size_multiple == official.size_multiple
    assert not lite.ablation.off  # every component
    assert all(c % lite.num_groups == 0 for c in lite.gwc_channels[1:]) and lite.gwc_channels[0] % (lite.num_groups // 2) == 0
    assert (lite.samples_s3 + 2) % 4 == 0 and (lite.samples_s2 + 2) % 4 == 0
    params = lambda cfg: sum(p.numel() for p in SDGDepthNet(cfg).parameters())  # noqa: E731
    assert params(lite) * 20 < params(official)


def test_lite_predicts_depth_for_an_odd_sized_frame():
    torch.manual_seed(0)
    model = DepthModel(SDGDepthNet(get_preset("lite")), "lite", torch.device("cpu"))
    left = torch.rand(1, 3, 130, 250) * 255
    hint = torch.zeros(1, 1, 130, 250)
    hint[0, 0, ::4, ::3] = 12.0
    out = model.predict(left, torch.roll(left, -12, -1), hint, 380.0)
    assert out["depth"].shape == (1, 130, 250) and torch.isfinite(out["depth"]).all()
    assert float(out["depth"].min()) >= 0 and float(out["depth"].max()) <= 100
