"""The network's typed outputs and its shape checks at every entry point."""

from __future__ import annotations

import pytest
import torch

from sdgdepth_cli.model import SDGDepthNet, get_preset
from sdgdepth_cli.model.ddc import DisparityDepthConversion
from sdgdepth_cli.model.outputs import Head, NetworkOutput, SupervisedHead
from sdgdepth_cli.model.shapes import ShapeError


def _inputs(batch: int = 1, height: int = 128, width: int = 128) -> tuple[torch.Tensor, ...]:
    left = torch.rand(batch, 3, height, width) * 255
    hint = torch.zeros(batch, 1, height, width)
    return left, left.roll(-2, dims=-1), hint, torch.full((batch,), 380.0)


@pytest.fixture(scope="module")
def lite() -> SDGDepthNet:
    torch.manual_seed(0)
    return SDGDepthNet(get_preset("lite")).eval()


def test_shape_errors_are_value_errors():
    assert issubclass(ShapeError, ValueError)


@pytest.mark.parametrize("bad, message", [
    (lambda left, right, hint, fb: (left[:, :2], right, hint, fb), r"left must be \(\*, 3, \*, \*\), got \(1, 2, 128, 128\)"),
    (lambda left, right, hint, fb: (left, right[..., :64], hint, fb), r"right must be \(1, 3, 128, 128\), got \(1, 3, 128, 64\)"),
    (lambda left, right, hint, fb: (left, right, hint.expand(1, 2, 128, 128), fb), r"hint must be \(1, 1, 128, 128\)"),
    (lambda left, right, hint, fb: (left, right, hint, fb.view(1, 1)), r"focal_baseline must be \(1,\), got \(1, 1\)"),
    (lambda left, right, hint, fb: _inputs(1, 128, 192), r"multiples of 128, got \(1, 3, 128, 192\)"),
])
def test_forward_names_the_bad_input(lite, bad, message):
    with pytest.raises(ShapeError, match=message):
        lite(*bad(*_inputs()))


def test_ddc_names_a_bad_disparity():
    ddc = DisparityDepthConversion(get_preset("lite")).eval()
    left, right, _, fb = _inputs(1, 32, 32)
    with pytest.raises(ShapeError, match=r"disparity must be \(1, 1, 32, 32\), got \(1, 2, 32, 32\)"):
        ddc(left, right, torch.zeros(1, 2, 32, 32), fb)


def test_eval_outputs_are_full_resolution_maps_without_training_heads(lite):
    with torch.no_grad():
        out = lite(*_inputs())
    assert isinstance(out, NetworkOutput) and out.heads == ()
    assert out.prior is None and out.stereo_weight is None  # lite has no dense prior
    for name in ("depth", "disparity_full", "disparity_half", "disparity_quarter", "disparity_eighth", "hint", "confidence"):
        assert getattr(out, name).shape == (1, 1, 128, 128), name


def test_float_converts_every_map_and_head():
    half = torch.ones(1, 1, 2, 2, dtype=torch.bfloat16)
    out = NetworkOutput(half, half, half, half, half, half, half, heads=(SupervisedHead(Head.HALF, half),)).float()
    assert out.depth.dtype == out.confidence.dtype == out.heads[0].disparity.dtype == torch.float32
    assert out.heads[0].head is Head.HALF and out.prior is None
