"""Shared fixtures for the CLI tests: the reference weights as an authors' checkpoint file."""

from __future__ import annotations

import pytest
import torch

from benchmarks.common.reference import authors_state_dict


@pytest.fixture(scope="session")
def authors_weights(tmp_path_factory):
    """The reference fixture's weights saved the way the authors save theirs."""
    path = tmp_path_factory.mktemp("weights") / "model_kitti.pth"
    torch.save({"model": authors_state_dict(), "optimizer": {}, "step": 0, "epoch": 0}, path)
    return path
