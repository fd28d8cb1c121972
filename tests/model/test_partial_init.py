"""Starting the guided preset from lite weights: every shared tensor is taken, the fusion is new."""

from __future__ import annotations

import pytest
import torch

from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.model import SDGDepthNet, get_preset
from sdgdepth_cli.model.checkpoints import load_state


def test_lite_weights_fill_everything_but_the_fusion() -> None:
    torch.manual_seed(0)
    lite = SDGDepthNet(get_preset("lite")).state_dict()
    guided = SDGDepthNet(get_preset("guided"))
    fresh = load_state(guided, lite, "lite.pt", allow_missing=True)
    assert fresh and all(key.startswith("fusion.") for key in fresh)
    for key, value in guided.state_dict().items():
        if key in lite:
            assert torch.equal(value, lite[key]), key


def test_missing_tensors_are_still_an_error_by_default_and_shapes_always() -> None:
    lite = SDGDepthNet(get_preset("lite")).state_dict()
    with pytest.raises(InputError, match="missing: fusion"):
        load_state(SDGDepthNet(get_preset("guided")), lite, "lite.pt")
    official = SDGDepthNet(get_preset("official")).state_dict()
    with pytest.raises(InputError, match="mis-shaped"):
        load_state(SDGDepthNet(get_preset("guided")), official, "official.pt", allow_missing=True)
