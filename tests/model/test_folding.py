"""Batch norm folded into convolutions: the same function, no batch norm left, the original untouched."""

from __future__ import annotations

import gc
import weakref

import pytest
import torch
from torch import nn
from torch.nn.modules.batchnorm import _BatchNorm

from benchmarks.common.reference import REFERENCE_DIR
from sdgdepth_cli.model import DepthModel, SDGDepthNet, get_preset, load_model
from sdgdepth_cli.model.folding import fold_batch_norm
from sdgdepth_cli.model.layers import Conv3d, ConvBnAct, deconv_bn


def _randomise_statistics(module: nn.Module, seed: int = 0) -> nn.Module:
    """Batch norms with non-trivial running statistics and affine parameters (eval mode)."""
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for norm in (m for m in module.modules() if isinstance(m, _BatchNorm)):
            n = norm.num_features
            norm.running_mean.copy_(torch.randn(n, generator=g))
            norm.running_var.copy_(torch.rand(n, generator=g) + 0.5)
            norm.weight.copy_(torch.randn(n, generator=g))
            norm.bias.copy_(torch.randn(n, generator=g))
    return module.eval()


def _norms(module: nn.Module) -> list[str]:
    return [name for name, m in module.named_modules() if isinstance(m, _BatchNorm)]


@pytest.mark.parametrize("block, shape", [
    (nn.Sequential(Conv3d(4, 6, 3, 1, 1, bias=False), nn.BatchNorm3d(6)), (1, 4, 4, 6, 10)),
    (deconv_bn(4, 3), (1, 4, 2, 3, 5)),
    (nn.Sequential(nn.Conv2d(3, 5, 3, 2, 1, bias=True), nn.BatchNorm2d(5), nn.ReLU()), (2, 3, 8, 8)),
    (ConvBnAct(3, 4, 4, stride=2, pad=1, transposed=True), (1, 3, 5, 6)),
])
def test_each_convolution_kind_folds_to_the_same_function(block, shape):
    block = _randomise_statistics(block)
    x = torch.randn(*shape, generator=torch.Generator().manual_seed(1))
    folded = fold_batch_norm(block)
    assert not _norms(folded) and _norms(block)
    with torch.no_grad():
        assert torch.allclose(folded(x), block(x), rtol=1e-5, atol=1e-5)


def test_a_batch_norm_after_no_convolution_is_refused():
    with pytest.raises(ValueError, match="follow no known convolution"):
        fold_batch_norm(nn.Sequential(nn.ReLU(), nn.BatchNorm2d(3)))


def test_folding_leaves_the_trainable_network_and_its_state_dict_alone():
    network = SDGDepthNet(get_preset("lite"))
    before = {k: v.clone() for k, v in network.state_dict().items()}
    norms = _norms(network)
    model = DepthModel(network, "lite", torch.device("cpu"))
    assert _norms(model.network) == norms and len(norms) > 100
    assert not _norms(model.inference_network)
    after = network.state_dict()
    assert list(after) == list(before)
    assert all(torch.equal(after[k], v) for k, v in before.items())
    assert all(p.requires_grad for p in network.parameters())


def _fixture_inputs() -> tuple[torch.Tensor, ...]:
    import numpy as np

    case = np.load(REFERENCE_DIR / "case0_inputs.npz")
    image = lambda a: torch.from_numpy(a).permute(2, 0, 1)[None].float()  # noqa: E731
    return (image(case["left"]), image(case["right"]), torch.from_numpy(case["hint_disparity"])[None, None],
            torch.tensor([float(case["conversion_rate"])]))


@pytest.mark.slow
@pytest.mark.parametrize("preset", ["official", "lite", "guided"])
def test_folded_network_agrees_with_the_unfolded_one(preset, authors_state):
    """Every preset, with weights whose batch norms matter: the stand-in official weights, the
    bundled trained weights of the others. Agreement as the parity test asks of the reference."""
    model = load_model(authors_state if preset == "official" else None, preset=preset, device="cpu")
    assert not _norms(model.inference_network)
    inputs = _fixture_inputs()
    with torch.no_grad():
        folded = model.inference_network(*inputs)
        unfolded = model.network.eval()(*inputs)
    for key in ("depth", "disparity_half", "disparity_quarter", "disparity_eighth", "hint", "confidence"):
        diff = (getattr(folded, key) - getattr(unfolded, key)).abs()
        assert float((diff <= 1e-3).float().mean()) >= 0.999, key
        assert float(diff.max()) <= 1.0, key  # a whole-pixel sample may move by one on a few pixels


def test_predict_refolds_when_the_weights_change():
    model = load_model(None, preset="lite", device="cpu")
    args = _fixture_inputs()
    first = model.predict(*args)["depth"]
    with torch.no_grad():
        model.network.image_features.stem[0][1].bias.add_(1.0)
    second = model.predict(*args)["depth"]
    fresh = DepthModel(model.network, "lite", torch.device("cpu")).predict(*args)["depth"]
    assert not torch.equal(first, second)
    assert torch.equal(second, fresh)


def test_an_inference_only_model_keeps_the_folded_network_alone():
    network = SDGDepthNet(get_preset("lite"))
    _randomise_statistics(network)
    kept = DepthModel(network, "lite", torch.device("cpu"))
    alone = DepthModel(network, "lite", torch.device("cpu"), inference_only=True)
    args = _fixture_inputs()
    assert torch.equal(alone.predict(*args)["depth"], kept.predict(*args)["depth"])
    with pytest.raises(RuntimeError, match="inference_only"):
        alone.network  # noqa: B018
    gone = weakref.ref(network)
    del network, kept
    gc.collect()
    assert gone() is None, "the network with batch norms is still referenced"
    assert not any(isinstance(m, _BatchNorm) for m in alone.inference_network.modules())
