"""ModelConfig checks the constraints its modules rely on, naming the field."""

from __future__ import annotations

from dataclasses import replace

import pytest

from sdgdepth_cli.model.config import PRESETS, PriorConfig, get_preset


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
