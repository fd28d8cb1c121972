"""Shared fixtures: the network with the reference stand-in weights."""

from __future__ import annotations

import pytest
import torch

from benchmarks.common.reference import authors_state_dict
from sdgdepth_cli.model import DepthModel, load_model


@pytest.fixture(scope="session")
def authors_state() -> dict[str, torch.Tensor]:
    return authors_state_dict()


@pytest.fixture(scope="session")
def reference_model(authors_state) -> DepthModel:
    return load_model(authors_state, preset="official", device="cpu")
