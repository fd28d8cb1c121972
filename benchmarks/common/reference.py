"""Rebuild the deterministic stand-in for the authors' published weights (see reference/README.md).

Every tensor follows a rule keyed by its name, so the 36.6 M parameters are regenerated here
instead of being stored in the repository.
"""

from __future__ import annotations

import json
import zlib
from functools import lru_cache
from pathlib import Path

import numpy as np
import torch

REFERENCE_DIR = Path(__file__).resolve().parents[2] / "tests" / "model" / "reference"
"""The fixture of the authors' forward pass (tests/model/reference/README.md): data the parity tests
and the model benchmarks both read."""


@lru_cache(maxsize=1)
def _rows() -> tuple[dict, ...]:
    return tuple(json.loads((REFERENCE_DIR / "official_state_dict.json").read_text())["tensors"])


def authors_state_dict() -> dict[str, torch.Tensor]:
    """The stand-in state dict, with the published key names and order."""
    state = {}
    for row in _rows():
        key, shape = row["key"], tuple(row["shape"])
        if row["kind"] == "const":
            state[key] = torch.full(shape, row["value"], dtype=getattr(torch, row["dtype"]))
            continue
        z = np.random.default_rng(zlib.crc32(key.encode("utf-8"))).standard_normal(size=shape)
        if row["kind"] == "abs_normal":
            z = np.abs(z)
        state[key] = torch.from_numpy((row["mean"] + row["std"] * z).astype(np.float32))
    return state


def checksums() -> dict[str, tuple[float, float]]:
    """The recorded float64 (sum, sum of squares) of every tensor."""
    return {row["key"]: (row["sum"], row["sumsq"]) for row in _rows() if row["kind"] != "const"}
