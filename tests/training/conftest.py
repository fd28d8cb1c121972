"""Fixtures: generated frames, single-threaded torch for stable speed."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from tests.fixtures.frames import write_plane_frames


@pytest.fixture
def manifest(tmp_path: Path) -> Path:
    return write_plane_frames(tmp_path / "data")


@pytest.fixture(autouse=True)
def one_thread():
    """Small tensors run faster (and steadier on a shared machine) on one thread."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
