"""sdgdepth adapt: the self-supervised objective, no ground truth read, exact resume, refusals."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.core.observer import Silent
from sdgdepth_cli.io.manifest import read_manifest
from sdgdepth_cli.io.maps import write_map
from sdgdepth_cli.model.checkpoints import read_checkpoint, save_checkpoint
from sdgdepth_cli.model.network import SDGDepthNet
from sdgdepth_cli.training import adapt as adapt_module
from sdgdepth_cli.training import data as data_module
from sdgdepth_cli.training.adapt import AdaptOptions, adapt
from sdgdepth_cli.training.options import SelfSupervisedWeights
from sdgdepth_cli.training.self_supervised import (
    hide_hints,
    hint_error,
    photometric_error,
    visible_in_right,
)
from tests.fixtures.cli import run_cli
from tests.fixtures.tiny_preset import TINY_PRESET, tiny_config


@pytest.fixture
def tiny_weights(tmp_path: Path) -> Path:
    torch.manual_seed(0)
    path = tmp_path / "tiny.pt"
    save_checkpoint(path, SDGDepthNet(tiny_config()).state_dict(), tiny_config(), TINY_PRESET)
    return path


def _options(manifest: Path, out: Path, weights: Path, **kw) -> AdaptOptions:
    return AdaptOptions(**(dict(manifest=manifest, out=out, weights=weights, steps=4, crop=(128, 256), check_frames=2) | kw))


def test_hidden_hints_partition_the_hints() -> None:
    hint = np.zeros((40, 50), np.float32)
    hint[::2, ::3] = 7.0
    visible, hidden = hide_hints(hint, 0.25, np.random.default_rng(0))
    assert np.array_equal(visible + hidden, hint) and not np.any((visible > 0) & (hidden > 0))
    assert (hidden > 0).sum() / (hint > 0).sum() == pytest.approx(0.25, abs=0.08)


def test_the_photometric_error_is_least_at_the_true_disparity() -> None:
    torch.manual_seed(0)
    texture = torch.nn.functional.interpolate(torch.rand(1, 3, 16, 40) * 255, (64, 160), mode="bilinear")
    left, right = texture[..., :, 0:128], texture[..., :, 8:136]  # x_right = x_left - 8
    errors = {d: float(photometric_error(left, right, torch.full((1, 1, 64, 128), float(d)))) for d in (4, 8, 12)}
    assert errors[8] < 0.01 and errors[8] < errors[4] / 5 and errors[8] < errors[12] / 5


def test_pixels_leaving_the_right_image_or_hidden_by_a_nearer_one_are_masked() -> None:
    disparity = torch.full((1, 1, 1, 12), 2.0)
    disparity[..., 6:8] = 5.0  # a near object: background pixels just left of it are hidden in the right view
    visible = visible_in_right(disparity)[0, 0, 0].tolist()
    assert visible[:2] == [False, False]  # land left of the right image
    assert visible[3:6] == [False, False, False] and visible[6:] == [True] * 6


def test_the_hint_error_is_relative_so_near_and_far_count_alike() -> None:
    hidden = torch.zeros(1, 1, 2, 2)
    hidden[0, 0, 0, 0], hidden[0, 0, 1, 1] = 100.0, 2.0
    near = hidden.clone()
    near[0, 0, 0, 0] = 110.0  # 10 % off at the near hint
    far = hidden.clone()
    far[0, 0, 1, 1] = 2.2  # 10 % off at the far hint
    assert float(hint_error(hidden.clone(), hidden, 0.05)) == 0.0
    assert float(hint_error(near, hidden, 0.05)) == pytest.approx(float(hint_error(far, hidden, 0.05)), rel=0.01)


def test_weights_are_checked() -> None:
    with pytest.raises(ValueError, match="hidden share"):
        SelfSupervisedWeights(hold_out=1.0)
    with pytest.raises(ValueError, match="finite"):
        SelfSupervisedWeights(photometric=float("nan"))
    with pytest.raises(ValueError, match="learning rate"):
        AdaptOptions(Path("m"), Path("o"), lr=float("nan"))


@pytest.mark.slow
def test_adaptation_never_opens_ground_truth(manifest, tmp_path, tiny_weights, monkeypatch) -> None:
    entries = read_manifest(manifest)
    assert all(e.gt_depth for e in entries)
    ground_truth = {str(Path(e.gt_depth).resolve()) for e in entries}
    for path in ground_truth:
        Path(path).unlink()  # any attempt to read one now fails
    opened = []
    real = data_module.read_map

    def recording(path, *args, **kwargs):
        opened.append(str(Path(path).resolve()))
        return real(path, *args, **kwargs)

    monkeypatch.setattr(data_module, "read_map", recording)
    monkeypatch.setattr(adapt_module, "read_map", recording)
    report = adapt(_options(manifest, tmp_path / "out", tiny_weights))
    assert opened and not ground_truth & set(opened)
    assert report["steps"] == 4 and report["hold_out_before"]["hints"] > 0
    assert (tmp_path / "out" / "model.pt").is_file() and "Hold-out hint error" in (tmp_path / "out" / "report.md").read_text()
    assert read_checkpoint(tmp_path / "out" / "model.pt").preset == TINY_PRESET


@pytest.mark.slow
def test_a_killed_run_resumes_to_the_weights_of_an_uninterrupted_one(manifest, tmp_path, tiny_weights) -> None:
    adapt(_options(manifest, tmp_path / "whole", tiny_weights, steps=6))

    class Kill(Silent):
        steps = 0

        def advance(self, items=1, **status):
            self.steps += 1
            if self.steps == 4:
                raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        adapt(_options(manifest, tmp_path / "split", tiny_weights, steps=6), Kill())
    adapt(_options(manifest, tmp_path / "split", tiny_weights, steps=6))
    whole, split = (read_checkpoint(tmp_path / run / "model.pt").state for run in ("whole", "split"))
    assert all(torch.equal(whole[key], split[key]) for key in whole)
    history = [json.loads(line) for line in (tmp_path / "split" / "history.jsonl").read_text().splitlines()]
    assert [h["steps"] for h in history] == [2, 4, 6]


def test_frames_without_hints_are_refused_by_name(manifest, tmp_path, tiny_weights) -> None:
    entry = read_manifest(manifest)[1]
    write_map(entry.hint_disparity, np.zeros((entry.height, entry.width), np.float32), "disparity")
    with pytest.raises(InputError, match=f"frame {entry.id} has 0 LiDAR hints"):
        adapt(_options(manifest, tmp_path / "out", tiny_weights))


@pytest.mark.slow
def test_the_command_line_refuses_bad_numbers_and_reports_in_json(manifest, tmp_path, tiny_weights) -> None:
    for option, value in (("--lr", "nan"), ("--minutes", "0"), ("--minutes", "inf"), ("--steps", "0")):
        result = run_cli("adapt", str(manifest), "--out", str(tmp_path / "bad"), option, value)
        assert result.exit_code == 2, (option, value, result.output)
    result = run_cli("adapt", str(manifest), "--out", str(tmp_path / "out"), "--weights", str(tiny_weights),
                     "--steps", "2", "--crop", "128x256", "--json")
    assert result.exit_code == 0, result.output
    report = json.loads(result.stdout)
    assert report["steps"] == 2 and set(report["hold_out_after"]) >= {"mae_mm", "rmse_mm", "relative"}


@pytest.mark.slow
def test_a_rerun_with_other_settings_is_refused_not_resumed(manifest, tmp_path, tiny_weights) -> None:
    adapt(_options(manifest, tmp_path / "out", tiny_weights, steps=2))
    with pytest.raises(InputError, match="checkpoint was trained with lr 0.0001, this run asks for 0.001"):
        adapt(_options(manifest, tmp_path / "out", tiny_weights, steps=2, lr=1e-3))


def test_the_report_names_the_weights_beside_it_and_says_when_no_epoch_finished(tmp_path):
    from sdgdepth_cli.training.adapt import report_text

    error = {"mae_mm": 100.0, "rmse_mm": 200.0, "relative": 0.01, "hints": 50, "frames": 1}
    report = {"weights": str(tmp_path / "deep" / "out" / "model.pt"), "started_from": "guided.pt", "preset": "guided",
              "frames": 1, "steps": 7, "skipped": 0, "crop": [128, 256], "hold_out_before": error,
              "hold_out_after": error, "loss_curve": []}
    text = report_text(report)
    assert "`model.pt` beside this report" in text and str(tmp_path) not in text
    assert "no epoch finished (the run stopped after 7 steps" in text and not text.rstrip().endswith(":")
    report["loss_curve"] = [{"steps": 7, "loss": 0.5}]
    assert "- 7: 0.5000" in report_text(report)
