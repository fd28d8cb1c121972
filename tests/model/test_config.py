"""ModelConfig checks the constraints its modules rely on, naming the field."""

from __future__ import annotations

from dataclasses import fields, replace

import pytest

from sdgdepth_cli.model.ablation import ABLATION_SWITCHES, Ablation
from sdgdepth_cli.model.config import (
    PRESETS,
    ModelConfig,
    PriorConfig,
    config_from_dict,
    config_to_dict,
    get_preset,
    switched_off,
)


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_every_preset_is_valid(name: str) -> None:
    assert replace(get_preset(name)) == get_preset(name)


@pytest.mark.parametrize("change, message", [
    ({"samples_s2": 4}, "samples_s2 \\+ 2 must be a multiple of 4"),
    ({"num_groups": 3}, "must be even"),
    ({"gwc_channels": (4, 8, 9, 8, 8)}, "gwc_channels\\[2\\] = 9 must divide by 4"),
    ({"max_disparity": 200}, "multiple of 32"),
    ({"size_multiple": 64}, "multiple of 128"),
])
def test_an_inconsistent_config_is_refused(change: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        replace(get_preset("lite"), **change)


def test_prior_constants_must_be_positive() -> None:
    with pytest.raises(ValueError, match="positive"):
        PriorConfig(radius=0)


@pytest.mark.parametrize("name", sorted(PRESETS))
@pytest.mark.parametrize("off", [(), *((switch,) for switch in ABLATION_SWITCHES)])
def test_a_config_round_trips_through_plain_data(name: str, off: tuple[str, ...]) -> None:
    config = switched_off(replace(get_preset(name), prior=PriorConfig(radius=3), max_disparity=96), off)
    data = config_to_dict(config)
    assert all(isinstance(v, (int, float, bool, str, list, dict, type(None))) for v in data.values())
    assert data["prior"]["radius"] == 3 and data["ablation"] == {s: s not in off for s in ABLATION_SWITCHES}
    back = config_from_dict(data)
    assert back == config and back.encoder_channels == config.encoder_channels
    assert isinstance(back.encoder_channels, tuple) and back.ablation.off == off


def test_a_config_without_newer_fields_takes_their_defaults() -> None:
    data = config_to_dict(get_preset("official"))
    del data["size_multiple"], data["ablation"]
    assert config_from_dict(data) == get_preset("official")
    with pytest.raises(ValueError, match="unknown config field\\(s\\): wings"):
        config_from_dict({"wings": 2})


def test_presets_have_every_component_and_switches_name_known_ones() -> None:
    assert all(get_preset(name).ablation == Ablation() for name in PRESETS)
    assert [f.name for f in fields(Ablation)] == list(ABLATION_SWITCHES)
    assert all(isinstance(getattr(Ablation(), name), bool) for name in ABLATION_SWITCHES)
    assert switched_off(ModelConfig(), ABLATION_SWITCHES).ablation.off == ABLATION_SWITCHES
    with pytest.raises(ValueError, match="unknown ablation switch\\(es\\): use_wings"):
        switched_off(ModelConfig(), ["use_wings"])
