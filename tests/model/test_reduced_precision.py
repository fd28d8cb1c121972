"""Reduced precision where it breaks first: DP's coordinates (bf16) and correlations (fp16)."""

from __future__ import annotations

import pytest
import torch

from sdgdepth_cli.model.cost_volume import group_correlation


@pytest.fixture(scope="module")
def propagation(reference_model):
    """The official DP (stand-in weights) on a strip of a 1280 px wide frame: at 1/4, x reaches 319."""
    torch.manual_seed(0)
    module = reference_model.network.propagation
    features = torch.randn(1, 32, 8, 320)
    hint = torch.where(torch.rand(1, 1, 32, 1280) < 0.05, 20 + 40 * torch.rand(1, 1, 32, 1280), torch.zeros(1))
    return module, features, hint


def test_bf16_propagation_places_its_taps_as_fp32_does(propagation):
    module, features, hint = propagation
    with torch.no_grad():
        reference, _ = module.propagate(features, hint)
        with torch.autocast("cpu", dtype=torch.bfloat16):
            positions = module.tap_positions(features.bfloat16())
            low, _ = module.propagate(features.bfloat16(), hint)
    assert positions.dtype == torch.float32
    error = (low.float() - reference).abs()
    print(f"bf16 DP hint error: mean {error.mean():.4f} px, max {error.max():.3f} px")
    assert error.mean() < 0.05 and torch.isfinite(low).all()


def test_fp16_propagation_of_large_features_stays_finite(propagation):
    module, features, hint = propagation
    large = features * 100  # correlations near 3e5 x sqrt(C), past fp16's 65504
    with torch.no_grad():
        reference, ref_confidence = module.propagate(large, hint)
        with torch.autocast("cpu", dtype=torch.float16):
            low, confidence = module.propagate(large.half(), hint)
    assert torch.isfinite(low).all() and torch.isfinite(confidence).all()
    assert (low.float() - reference).abs().mean() < 0.5


def test_fp16_group_correlation_overflows_no_product():
    left = torch.zeros(1, 8, 2, 3, dtype=torch.float16)
    left[:, 0], left[:, 4] = 400.0, -300.0  # products 1.6e5 and 9e4 overflow fp16; their means do not
    right = left.clone()
    out = group_correlation(left, right, groups=2)
    assert out.dtype == torch.float16
    assert torch.equal(out, group_correlation(left.float(), right.float(), groups=2).half())
    assert out[0, :, 0, 0].tolist() == [40000.0, 22496.0]  # 22500 rounded to fp16
