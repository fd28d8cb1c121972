"""``sdgdepth infer --method``: the classical baselines through the same command and outputs."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from sdgdepth_cli.cli.exit_codes import ExitCode
from sdgdepth_cli.io.images import read_rgb
from sdgdepth_cli.io.manifest import read_manifest
from sdgdepth_cli.io.maps import read_map
from sdgdepth_cli.methods.classical import (
    METHODS,
    BaselinePredictor,
    image_guided,
    lidar_linear,
    lidar_morphological,
    lidar_nearest,
    stereo_guided,
)
from tests.fixtures.cli import run_cli
from tests.fixtures.frames import ramp_frame, write_frames, write_ramp_frames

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


@pytest.mark.slow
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


def _frame_tensors(height: int, width: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Left, right ``(1, 3, H, W)`` of a :func:`ramp_frame` and its true disparity as a hint at
    every pixel ``(1, 1, H, W)``."""
    frame = ramp_frame(height, width, seed=5)
    image = lambda rgb: torch.from_numpy(rgb.astype(np.float32)).permute(2, 0, 1)[None]  # noqa: E731
    disparity = np.linspace(4.0, 12.0, height, dtype=np.float32)[:, None].repeat(width, 1)
    return image(frame.left), image(frame.right), torch.from_numpy(disparity)[None, None]


@pytest.mark.parametrize("name", list(METHODS))
def test_every_method_runs_from_its_minimum_size_and_refuses_smaller_frames(name: str) -> None:
    min_height, min_width = METHODS[name].min_size
    predictor = BaselinePredictor(name)
    depth = predictor.predict(*_frame_tensors(min_height, min_width), 100.0)["depth"]
    assert depth.shape == (1, min_height, min_width) and bool((depth > 0).all())
    for height, width in ((min_height - 1, min_width), (min_height, min_width - 1)):
        if height and width:
            with pytest.raises(ValueError, match=f"frame is {height}x{width} px .* below the "
                                                 f"{min_height}x{min_width} minimum: "):
                predictor.predict(*_frame_tensors(height, width), 100.0)


def _write_one_row_hint_frames(root: Path, sizes: list[tuple[int, int]]) -> Path:
    """:func:`ramp_frame` s whose hints all lie on their middle row; returns the manifest."""
    frames = []
    for i, (height, width) in enumerate(sizes):
        frame = ramp_frame(height, width, seed=i)
        hint = np.zeros((height, width), np.float32)
        hint[height // 2, ::4] = np.linspace(4.0, 12.0, height)[height // 2]
        frames.append((f"{height}x{width}", replace(frame, hint_disparity=hint)))
    return write_frames(root, frames)


def test_linear_fills_each_frame_whose_hints_span_no_triangle_from_the_nearest_hint(tmp_path: Path) -> None:
    manifest = _write_one_row_hint_frames(tmp_path / "data", [(40, 60), (2, 256)])
    result = run_cli("infer", manifest, "--out", tmp_path / "out", "--method", "lidar-linear", "--json")
    assert result.exit_code == 0, result.output
    assert json.loads(result.stdout)["written"] == 2
    for entry in read_manifest(manifest):
        written = read_map(next((tmp_path / "out").glob(f"**/{entry.id}.png")), "depth")
        np.testing.assert_allclose(written, lidar_nearest(read_map(entry.hint_depth, "depth")), rtol=2e-3)


def test_sgbm_fails_each_frame_below_its_minimum_size_naming_both(tmp_path: Path) -> None:
    manifest = write_ramp_frames(tmp_path / "data", [(7, 7), (2, 256), (16, 24), (64, 96)], prefix="")
    result = run_cli("infer", manifest, "--out", tmp_path / "out", "--method", "sgbm", "--json")
    assert result.exit_code == ExitCode.SOME_FAILED, result.output
    summary = json.loads(result.stdout)
    assert summary["written"] == 1
    reasons = {failure["id"]: failure["reason"] for failure in summary["failures"]}
    assert set(reasons) == {"0000", "0001", "0002"}
    for frame_id, size in zip(sorted(reasons), ("7x7", "2x256", "16x24")):
        assert reasons[frame_id].startswith(f"sgbm failed: frame is {size} px (HxW), below the 10x32 minimum: ")
        assert "\n" not in reasons[frame_id]
