"""``sdgdepth infer --method``: the classical baselines through the same command and outputs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from sdgdepth_cli.baselines import (
    METHODS,
    BaselinePredictor,
    image_guided,
    lidar_linear,
    lidar_morphological,
    stereo_guided,
)
from sdgdepth_cli.io.images import read_rgb
from sdgdepth_cli.io.maps import read_map
from sdgdepth_cli.manifest import read_manifest
from tests.fixtures.cli import run_cli

SAMPLE = Path(__file__).resolve().parents[2] / "sample_data" / "kitti"


@pytest.mark.parametrize("method, function", [("image-guided", lambda h, e: image_guided(h, read_rgb(e.left))),
                                              ("stereo-guided", lambda h, e: stereo_guided(h, read_rgb(e.left),
                                                                                          read_rgb(e.right), e.focal_baseline)),
                                              ("lidar-morphological", lambda h, e: lidar_morphological(h))])
def test_infer_writes_the_baselines_depth(tmp_path: Path, method: str, function) -> None:
    out = tmp_path / method
    args = ["infer", str(SAMPLE), "--layout", "kitti-completion", "--out", str(out), "--method", method,
            "--save", "disparity", "--json"]
    result = run_cli(*args)
    assert result.exit_code == 0, result.output
    assert json.loads(result.stdout)["written"] == 3
    entry = read_manifest(out / "prepared" / "manifest.jsonl")[0]
    expected = function(read_map(entry.hint_depth, "depth"), entry)
    written = read_map(next(out.glob(f"**/{Path(entry.id).name}.png")), "depth")
    # The network's interface carries disparity hints (1/256 px steps in the prepared PNG), so the
    # depths the method saw differ from the depth PNG's by up to about 0.1 % at 80 m.
    np.testing.assert_allclose(written, expected, rtol=2e-3, atol=1 / 256)
    assert any((out / "disparity").rglob("*.png"))


def test_baseline_predictor_returns_the_network_keys_in_consistent_units() -> None:
    predictor = BaselinePredictor("lidar-nearest")
    hint = torch.zeros(2, 1, 20, 30)
    hint[0, 0, 5, 5], hint[1, 0, 10, 20] = 19.0, 38.0
    images = torch.rand(2, 3, 20, 30) * 255
    out = predictor.predict(images, images, hint, torch.tensor([380.0, 380.0]))
    assert set(out) == {"depth", "refined_disparity", "hint", "confidence"}
    assert torch.allclose(out["depth"][0], torch.tensor(20.0)) and torch.allclose(out["depth"][1], torch.tensor(10.0))
    assert torch.allclose(out["refined_disparity"][1], torch.tensor(38.0))


def test_every_method_is_offered_and_an_unknown_one_is_refused() -> None:
    help_text = run_cli("infer", "--help").output
    for name in METHODS:
        assert name in help_text
    with pytest.raises(ValueError, match="unknown method"):
        BaselinePredictor("bilinear")


def test_a_rerun_with_another_method_redoes_the_frames(tmp_path: Path) -> None:
    out = tmp_path / "out"
    args = ["infer", str(SAMPLE), "--layout", "kitti-completion", "--out", str(out), "--json", "--method"]
    first = run_cli(*args, "lidar-nearest")
    assert first.exit_code == 0, first.output
    again = run_cli(*args, "lidar-nearest")
    assert json.loads(again.stdout)["written"] == 0
    other = run_cli(*args, "lidar-linear")
    summary = json.loads(other.stdout)
    assert summary["written"] == 3 and len(summary["redone"]) == 3
    entry = read_manifest(out / "prepared" / "manifest.jsonl")[0]
    written = read_map(next(out.glob(f"**/{Path(entry.id).name}.png")), "depth")
    np.testing.assert_allclose(written, lidar_linear(read_map(entry.hint_depth, "depth")), rtol=2e-3, atol=1 / 256)
