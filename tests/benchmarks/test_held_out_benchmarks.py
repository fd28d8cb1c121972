"""The held-out evaluation scripts under benchmarks/ run on the bundled sample frames."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from tests.fixtures.cli import run_cli

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def sample_manifest(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("prepared")
    result = run_cli("prepare", str(ROOT / "sample_data" / "kitti"), "--layout", "kitti-completion",
                                       "--out", str(out), "--json")
    assert result.exit_code == 0, result.output
    return out / "manifest.jsonl"


def _run(script: str, *args: str) -> str:
    """The output of ``python -m benchmarks.<script> ARGS --threads 1``, run from the repository root."""
    done = subprocess.run([sys.executable, "-m", f"benchmarks.{script}", *args, "--threads", "1"],
                          capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert done.returncode == 0, done.stderr
    return done.stdout


@pytest.mark.slow
def test_prior_settings_scores_each_setting_against_linear(sample_manifest: Path) -> None:
    lines = [json.loads(line) for line in _run("eval_prior", "--manifest", str(sample_manifest), "--frames", "1",
                                               "--settings", "4:9:12,2:6:4,2:6:4:10").splitlines()]
    methods = [line["method"] for line in lines]
    assert methods == ["lidar_linear", "depth_average 4:9:12", "disparity_average 4:9:12",
                       "depth_average 2:6:4", "disparity_average 2:6:4",
                       "depth_average 2:6:4:10", "disparity_average 2:6:4:10"]
    assert all(line["frames"] == 1 and 0 < line["all"]["mae"] <= line["all"]["rmse"] for line in lines)
    assert len({line["all"]["rmse"] for line in lines}) == len(lines)  # the settings change the result


@pytest.mark.slow
def test_eval_synth_runs_a_variant_of_the_bundled_network(sample_manifest: Path, tmp_path: Path) -> None:
    def model_rmse(*extra: str) -> float:
        report = json.loads(_run("eval_synth", "--manifest", str(sample_manifest), "--no-baselines",
                                 "--results", str(tmp_path), *extra))
        assert json.loads((tmp_path / "eval_synth.json").read_text())["figures"] == report
        assert report["frames"] == 3 and set(report["methods"]) == {"model"}
        return report["methods"]["model"]["all"]["rmse"]

    clean = model_rmse()
    assert clean < model_rmse("--set", "max_depth=40.0")  # depth clamped at 40 m: worse
    assert model_rmse("--sensor-nuisances", "0") != clean  # the views went through the simulated camera


@pytest.mark.slow
def test_precision_drift_compares_bf16_with_fp32(sample_manifest: Path, tmp_path: Path) -> None:
    report = json.loads(_run("bench_precision", "--manifest", str(sample_manifest), "--precisions", "bf16",
                             "--results", str(tmp_path)))
    assert report["preset"] == "guided" and report["frames"] == 3
    assert set(report["median_s"]) == {"fp32", "bf16"}
    assert 0 < report["drift_mean"]["bf16"] <= report["drift_max"]["bf16"] < 1


@pytest.mark.slow
def test_precision_drift_resizes_frames_and_can_skip_timing(sample_manifest: Path, tmp_path: Path) -> None:
    one_frame = sample_manifest.with_name("first.jsonl")  # beside it: the manifest's paths are relative
    one_frame.write_text(sample_manifest.read_text().splitlines()[0] + "\n")
    report = json.loads(_run("bench_precision", "--manifest", str(one_frame), "--precisions", "bf16",
                             "--scale", "0.34", "--no-timing", "--results", str(tmp_path)))
    assert report["frames"] == 1 and report["sizes"] == [[128, 422]]  # round(375 * 0.34) x round(1242 * 0.34)
    assert "median_s" not in report
    assert 0 < report["drift_mean"]["bf16"] == report["drift_max"]["bf16"] < 1


@pytest.mark.slow
def test_precision_drift_refuses_a_scale_outside_0_to_1_in_one_line(sample_manifest: Path) -> None:
    done = subprocess.run([sys.executable, "-m", "benchmarks.bench_precision", "--manifest", str(sample_manifest),
                           "--scale", "1.5"], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert done.returncode == 2 and "--scale must be in (0, 1], got 1.5" in done.stderr.strip().splitlines()[-1]
