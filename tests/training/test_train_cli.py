"""``sdgdepth train`` through the CLI: a real run of the lite preset, and bad input."""

from __future__ import annotations

import json
from dataclasses import fields

import pytest

from sdgdepth_cli.model import load_model
from sdgdepth_cli.model.ablation import Ablation
from sdgdepth_cli.model.config import get_preset, switched_off
from sdgdepth_cli.training import loop
from tests.fixtures.cli import run_cli
from tests.fixtures.frames import write_plane_frames


@pytest.mark.slow
def test_trains_lite_and_writes_loadable_weights(manifest, tmp_path):
    out = tmp_path / "run"
    args = ["train", "--data", str(manifest), "--out", str(out), "--preset", "lite", "--epochs", "1",
            "--batch-size", "2", "--crop", "128x256", "--json", "--device", "cpu"]
    result = run_cli(*args)
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    assert summary["epochs"] == 1 and summary["steps"] == 1 and summary["skipped"] == 0
    assert load_model(out / "model.pt", device="cpu").preset == "lite"
    again = run_cli(*args[:-2] + ["--resume", "--epochs", "1", "--json"])
    assert again.exit_code == 0 and json.loads(again.stdout)["steps"] == 1  # nothing left to do


def test_bad_input_is_one_line(manifest, tmp_path):
    missing = run_cli("train", "--data", str(tmp_path / "nope.jsonl"), "--out", str(tmp_path / "o"))
    assert missing.exit_code != 0 and "nope.jsonl: manifest not found" in missing.output
    assert "Traceback" not in missing.output
    crop = run_cli("train", "--data", str(manifest), "--out", str(tmp_path / "o"), "--crop", "100x256")
    assert crop.exit_code == 2 and "height 100 and width 256 must both be multiples of 128" in crop.output
    bad = run_cli("train", "--data", str(manifest), "--out", str(tmp_path / "o"), "--milestones", "5,3")
    assert bad.exit_code == 2 and "increasing" in bad.output
    shape = run_cli("train", "--data", str(manifest), "--out", str(tmp_path / "o"), "--crop", "big")
    assert shape.exit_code == 2 and "HEIGHTxWIDTH" in shape.output
    huge = run_cli("train", "--data", str(manifest), "--out", str(tmp_path / "huge"), "--batch-size", "100000",
                   "--crop", "128x256", "--device", "cpu")
    assert huge.exit_code == 1 and "batch size 100000 is larger than the 2 training frames: use at most --batch-size 4" in huge.output
    assert len(huge.output.strip().splitlines()) == 1 and not (tmp_path / "huge").exists()


def test_a_crop_too_small_for_batch_norm_at_batch_size_1_is_one_line_naming_what_works(manifest, tmp_path):
    result = run_cli("train", "--data", str(manifest), "--out", str(tmp_path / "o"), "--epochs", "1",
                     "--crop", "128x128", "--batch-size", "1", "--device", "cpu")
    assert result.exit_code == 1 and "Traceback" not in result.output
    assert "use --crop 128x256 (or 256x128) or larger, or --batch-size 2" in result.output
    assert len(result.output.strip().splitlines()) == 1 and not (tmp_path / "o").exists()


def test_train_only_names_modules_and_refuses_unknown_ones_in_one_line(monkeypatch, manifest, tmp_path):
    options = _options_of(monkeypatch, manifest, tmp_path, "--train-only", "fusion, conversion,fusion")
    assert options.train_only == ("fusion", "conversion")
    assert _options_of(monkeypatch, manifest, tmp_path / "all").train_only == ()
    monkeypatch.undo()
    bad = run_cli("train", "--data", str(manifest), "--out", str(tmp_path / "bad"), "--preset", "lite",
                  "--train-only", "fusion", "--epochs", "1", "--crop", "128x256", "--device", "cpu")
    assert bad.exit_code != 0 and "Traceback" not in bad.output
    assert "no module fusion in this network (its modules: image_features," in bad.output
    assert len(bad.output.strip().splitlines()) == 1 and not (tmp_path / "bad").exists()
    assert "--train-only" in run_cli("train", "--help").output


@pytest.mark.slow
def test_several_manifests_train_together(manifest, tmp_path):
    other = write_plane_frames(tmp_path / "more", count=2, seed=1)
    args = ["train", "--data", str(manifest), "--data", str(other), "--out", str(tmp_path / "run"), "--preset", "lite",
            "--epochs", "1", "--batch-size", "2", "--crop", "128x256", "--json", "--device", "cpu"]
    result = run_cli(*args)
    assert result.exit_code == 0, result.output
    assert json.loads(result.stdout)["steps"] == 2  # 2 + 2 frames in batches of 2


def _options_of(monkeypatch, manifest, tmp_path, *flags: str) -> loop.TrainOptions:
    """The options ``train`` hands the training loop for these command-line flags."""
    seen = []

    def record(options, observer=None):
        seen.append(options)
        return {"out": str(options.out), "epochs": 0, "steps": 0, "skipped": 0}

    monkeypatch.setattr(loop, "train", record)
    args = ["train", "--data", str(manifest), "--out", str(tmp_path / "run"), "--preset", "lite", "--json", *flags]
    result = run_cli(*args)
    assert result.exit_code == 0, result.output
    return seen[0]


@pytest.mark.parametrize("switch", fields(Ablation), ids=lambda f: f.name)
def test_each_switch_has_a_flag_that_turns_it_off(monkeypatch, manifest, tmp_path, switch):
    options = _options_of(monkeypatch, manifest, tmp_path, f"--{switch.metadata['flag']}")
    assert options.config == switched_off(get_preset("lite"), [switch.name]) and options.preset == "lite"
    help_text = " ".join(run_cli("train", "--help").output.split())
    assert f"--{switch.metadata['flag']} {switch.metadata['help']}" in help_text


def test_without_flags_every_component_is_on_and_flags_combine(monkeypatch, manifest, tmp_path):
    assert _options_of(monkeypatch, manifest, tmp_path).config == get_preset("lite")
    both = _options_of(monkeypatch, manifest, tmp_path, "--no-propagation", "--fixed-window")
    assert both.config.ablation.off == ("use_propagation", "learned_offsets")


def test_real_scene_draws_reach_the_run_and_an_unknown_pattern_is_one_line(monkeypatch, manifest, tmp_path):
    options = _options_of(monkeypatch, manifest, tmp_path, "--repeat", "5", "--hints-from-gt", "lines, uniform",
                          "--vertical-flip")
    assert (options.repeat, options.hint_patterns, options.vertical_flip) == (5, ("lines", "uniform"), True)
    plain = _options_of(monkeypatch, manifest, tmp_path / "plain")
    assert (plain.repeat, plain.hint_patterns, plain.vertical_flip) == (1, (), False)
    monkeypatch.undo()
    bad = run_cli("train", "--data", str(manifest), "--out", str(tmp_path / "bad"), "--hints-from-gt", "rings")
    assert bad.exit_code == 2 and "unknown hint pattern 'rings' (use uniform, lines)" in bad.output


def test_the_literal_hint_patterns_match_the_simulator():
    from sdgdepth_cli.cli.options import HINT_PATTERNS
    from sdgdepth_cli.datasets.simulated_lidar import HINT_PATTERNS as SIMULATED

    assert HINT_PATTERNS == SIMULATED


def test_the_stereo_gate_is_the_presets_unless_set_and_bad_radii_are_refused(monkeypatch, manifest, tmp_path):
    gate = lambda *flags: _options_of(monkeypatch, manifest, tmp_path / str(len(flags)), "--preset", "guided",  # noqa: E731
                                      *flags).config.fusion_evidence_radius
    assert gate() == get_preset("guided").fusion_evidence_radius == 2
    assert gate("--stereo-gate", "off") is None and gate("--stereo-gate", "5", "--json") == 5
    monkeypatch.undo()
    bad = run_cli("train", "--data", str(manifest), "--out", str(tmp_path / "bad"), "--stereo-gate", "0")
    assert bad.exit_code == 2 and "expected a radius in pixels (1 or more) or off, got '0'" in bad.output


def test_the_selection_loss_reaches_a_guided_run_and_is_refused_without_a_fusion(monkeypatch, manifest, tmp_path):
    options = _options_of(monkeypatch, manifest, tmp_path, "--preset", "guided", "--selection-loss", "0.5")
    assert options.loss_weights.selection == 0.5
    assert _options_of(monkeypatch, manifest, tmp_path / "plain").loss_weights.selection == 0.0
    monkeypatch.undo()
    bad = run_cli("train", "--data", str(manifest), "--out", str(tmp_path / "bad"), "--preset", "lite",
                  "--selection-loss", "1")
    assert bad.exit_code == 2 and "needs a preset with a prior fusion (guided), not lite" in bad.output
    assert not (tmp_path / "bad").exists()
    negative = run_cli("train", "--data", str(manifest), "--out", str(tmp_path / "neg"), "--preset", "guided",
                       "--selection-loss", "-1")
    assert negative.exit_code == 2 and "--selection-loss" in negative.output and not (tmp_path / "neg").exists()


def test_a_guided_run_with_the_selection_loss_logs_its_term(manifest, tmp_path):
    out = tmp_path / "run"
    result = run_cli("train", "--data", str(manifest), "--out", str(out), "--preset", "guided", "--epochs", "1",
                     "--batch-size", "2", "--crop", "128x256", "--selection-loss", "1", "--json", "--device", "cpu")
    assert result.exit_code == 0, result.output
    record = json.loads((out / "history.jsonl").read_text().splitlines()[-1])
    assert record["loss_selection"] is not None and record["loss_selection"] >= 0
