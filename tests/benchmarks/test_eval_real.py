"""benchmarks/eval_real.py: the real-photograph table, its hint patterns and its fetch of Aloe."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from benchmarks import eval_adapt, eval_real
from benchmarks.common import aloe
from benchmarks.common.harness import BenchmarkError
from sdgdepth_cli.io.maps import read_map
from sdgdepth_cli.methods.classical import METHODS
from tests.fixtures.frames import ramp_frame

ROOT = Path(__file__).resolve().parents[2]
EVAL_REAL = ("-m", "benchmarks.eval_real")


def _stand_in_aloe(folder: Path, height: int = 96, width: int = 160) -> Path:
    """Files named like Aloe's: a textured pair and a ground-truth disparity PNG (px, 0 = unknown)."""
    frame = ramp_frame(height, width, seed=3)
    folder.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(folder / "aloeL.jpg"), cv2.cvtColor(frame.left, cv2.COLOR_RGB2BGR))
    cv2.imwrite(str(folder / "aloeR.jpg"), cv2.cvtColor(frame.right, cv2.COLOR_RGB2BGR))
    disparity = np.rint(np.linspace(4, 12, height))[:, None].repeat(width, 1).astype(np.uint8)
    disparity[:, :8] = 0  # unknown, as Aloe's occlusions
    cv2.imwrite(str(folder / "aloeGT.png"), disparity)
    return folder


def test_scan_lines_are_curved_rows_of_about_four_percent_of_the_pixels():
    gt = np.full((1110, 1282), 5.0, np.float32)
    gt[:, :40] = 0  # no ground truth there: no hints either
    hints = aloe.scan_line_hint_depth(gt)
    assert 0.035 < (hints > 0).mean() < 0.045
    assert not hints[:, :40].any()
    assert set(np.unique(hints)) == {0.0, 5.0}
    rows_hit = np.flatnonzero((hints > 0).sum(axis=1) > 20)
    assert 40 <= len(np.split(rows_hit, np.flatnonzero(np.diff(rows_hit) > 3) + 1)) <= 48
    centre, edge = (hints[:, 630:652] > 0).argmax(axis=0).mean(), (hints[:, 1240:1262] > 0).argmax(axis=0).mean()
    assert edge < centre  # each row bows upwards towards the image sides
    np.testing.assert_array_equal(hints, aloe.scan_line_hint_depth(gt))  # seeded


def test_uniform_hints_take_five_percent_of_the_pixels_from_the_ground_truth():
    gt = np.random.default_rng(0).uniform(3, 14, (200, 300)).astype(np.float32)
    hints = aloe.hint_depth(gt, "uniform")
    assert (hints > 0).mean() == pytest.approx(0.05, abs=1e-3)
    np.testing.assert_array_equal(hints[hints > 0], gt[hints > 0])
    with pytest.raises(BenchmarkError, match="unknown hint pattern"):
        aloe.hint_depth(gt, "rings")


def test_the_dataset_folder_holds_depth_from_the_disparity_and_the_calibration(tmp_path):
    frames = _stand_in_aloe(tmp_path / "aloe")
    folder = aloe.write_dataset(tmp_path / "data", frames, "scan-lines")
    gt = read_map(folder / "gt" / "aloe.exr", "depth")
    disparity = cv2.imread(str(frames / "aloeGT.png"), cv2.IMREAD_UNCHANGED).astype(np.float32)
    known = disparity > 0
    np.testing.assert_allclose(gt[known], 3740.0 * 0.160 / disparity[known], rtol=1e-6)
    assert not gt[~known].any()
    hints = read_map(folder / "lidar" / "aloe.exr", "depth")
    assert hints.any() and np.all(np.isin(hints[hints > 0], gt[known]))
    assert json.loads((folder / "calib.json").read_text()) == {"fx": 3740.0, "baseline": 0.160}


def test_fetching_uses_the_cache_and_fails_in_one_line_without_apt(tmp_path, monkeypatch):
    frames = _stand_in_aloe(tmp_path / "cache")
    assert aloe.fetch_aloe(frames) == frames  # nothing to fetch
    monkeypatch.setenv("PATH", str(tmp_path / "no-tools"))
    with pytest.raises(BenchmarkError, match=r"^apt-get: not found \(pass --frames DIR"):
        aloe.fetch_aloe(tmp_path / "empty")


def test_the_table_compares_the_network_with_the_best_classical_method():
    row = lambda rmse, mae: {"rmse": rmse, "mae": mae, "irmse": 1.0, "imae": 0.5, "seconds_per_frame": 0.1}  # noqa: E731
    results = {"uniform": {"network": row(90, 45), "lidar-linear": row(100, 60), "stereo-guided": row(120, 50),
                           "knockout:no_prior": row(99, 45)}}
    table = eval_real.markdown_table(results)
    assert "best classical: RMSE -10.0 %, MAE -10.0 %" in table
    assert "network: RMSE +10.0 %, MAE +0.0 %" in table


@pytest.mark.slow
def test_bad_options_fail_in_one_line(tmp_path):
    done = subprocess.run([sys.executable, *EVAL_REAL, "--work", str(tmp_path), "--frames", str(tmp_path),
                           "--patterns", "rings"], capture_output=True, text=True, cwd=ROOT)
    assert done.returncode == 1 and done.stderr.strip().count("\n") == 0
    assert "--patterns: unknown or empty rings" in done.stderr
    done = subprocess.run([sys.executable, *EVAL_REAL, "--work", str(tmp_path), "--frames", str(tmp_path)],
                          capture_output=True, text=True, cwd=ROOT)
    assert done.returncode == 1 and "missing aloeL.jpg, aloeR.jpg, aloeGT.png" in done.stderr


@pytest.mark.slow
def test_every_method_and_the_knockouts_run_through_the_cli(tmp_path):
    frames = _stand_in_aloe(tmp_path / "aloe")
    report = tmp_path / "report.json"
    done = subprocess.run([sys.executable, *EVAL_REAL, "--work", str(tmp_path / "work"), "--frames", str(frames),
                           "--patterns", "uniform", "--knockouts", "--out", str(report), "--results", str(tmp_path)],
                          capture_output=True, text=True, cwd=ROOT, timeout=900)
    assert done.returncode == 0, done.stderr
    rows = json.loads(report.read_text())["uniform"]
    knockouts = {"no_propagation", "no_confidence_modulation", "no_conversion", "fixed_window", "no_prior", "prior_only"}
    assert set(rows) == {"network", *METHODS, *(f"knockout:{name}" for name in knockouts)}
    assert all(np.isfinite(row["rmse"]) and row["rmse"] > 0 and row["seconds_per_frame"] > 0 for row in rows.values())
    assert rows["knockout:no_prior"]["rmse"] != rows["network"]["rmse"]
    assert "| uniform | network |" in done.stdout
    assert json.loads((tmp_path / "eval_real.json").read_text())["figures"] == json.loads(report.read_text())


@pytest.mark.slow
def test_the_real_aloe_pair_is_fetched_with_its_ground_truth(tmp_path):
    try:
        frames = aloe.fetch_aloe(tmp_path / "source")
    except BenchmarkError as exc:
        pytest.skip(f"opencv-doc cannot be fetched here: {exc}")
    gt = aloe.ground_truth_depth(frames / "aloeGT.png")
    assert gt.shape == (1110, 1282)
    assert cv2.imread(str(frames / "aloeL.jpg")).shape == (1110, 1282, 3)
    assert 2.8 < gt[gt > 0].min() < 2.9 and 13.8 < gt.max() < 14.0


EVAL_ADAPT = ("-m", "benchmarks.eval_adapt")


def test_eval_adapt_tabulates_before_and_after_and_needs_photographs_for_a_new_rig(tmp_path):
    table = eval_adapt.markdown_table({"aloe uniform": _adapt_row()})
    assert "| aloe uniform | 100 / 50 | 80 / 55 | -20.0 % / +10.0 % | 12 | 40 / 30 |" in table
    done = subprocess.run([sys.executable, *EVAL_ADAPT, "new-rig", "--work", str(tmp_path)],
                          capture_output=True, text=True, cwd=ROOT)
    assert done.returncode == 1 and "new-rig needs --photos DIR" in done.stderr


def _adapt_row() -> dict:
    return {"before": {"rmse": 100.0, "mae": 50.0}, "after": {"rmse": 80.0, "mae": 55.0}, "steps": 12,
           "hold_out_before": {"mae_mm": 40.0}, "hold_out_after": {"mae_mm": 30.0}}


@pytest.mark.slow
def test_eval_adapt_new_rig_runs_through_the_cli(tmp_path):
    photos = tmp_path / "photos"
    photos.mkdir()
    rng = np.random.default_rng(0)
    for name in ("a.jpg", "b.jpg"):
        cv2.imwrite(str(photos / name), cv2.resize(rng.integers(0, 256, (30, 40, 3)).astype(np.uint8), (400, 300)))
    done = subprocess.run([sys.executable, *EVAL_ADAPT, "new-rig", "--work", str(tmp_path / "work"), "--photos",
                           str(photos), "--frames", "2", "--held-out", "1", "--minutes", "0.05",
                           "--out", str(tmp_path / "r.json"), "--results", str(tmp_path)],
                          capture_output=True, text=True, cwd=ROOT, timeout=900)
    assert done.returncode == 0, done.stderr
    result = json.loads((tmp_path / "r.json").read_text())["new-rig"]
    assert result["steps"] >= 1 and result["before"]["rmse"] > 0 and result["after"]["rmse"] > 0
    hints = read_map(next((tmp_path / "work" / "train" / "data" / "lidar").glob("*.exr")), "depth")
    assert 0.05 < (hints > 0).mean() < 0.09  # 32 scan lines of 640 points on 384 rows, not the rendered scan
