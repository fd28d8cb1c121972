"""``sdgdepth_cli.model`` as a face: each name it offers is its submodule's own object, imported on first use."""

from __future__ import annotations

import importlib

import pytest

import sdgdepth_cli.model as face


def test_every_offered_name_is_its_submodules_object():
    assert sorted(face.__all__) == sorted(face._HOMES)
    for name in face.__all__:
        home = importlib.import_module(f"sdgdepth_cli.model.{face._HOMES[name]}")
        assert getattr(face, name) is getattr(home, name), name


def test_other_names_are_missing_and_submodules_still_import():
    with pytest.raises(AttributeError, match="has no attribute 'no_such_name'"):
        face.no_such_name  # noqa: B018
    from sdgdepth_cli.model import cost_volume

    assert cost_volume.__name__ == "sdgdepth_cli.model.cost_volume"
