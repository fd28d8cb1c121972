"""The real-scene benchmarks: scene folders from repository checkouts, leave-one-scene-out
training and the per-scene table, on small Middlebury-form scenes the suite writes."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from benchmarks import eval_real_scenes
from benchmarks.common import real_scenes
from sdgdepth_cli.model import bundled_weights
from tests.fixtures.middlebury import write_scene_numbered
from tools import middlebury_scenes

ROOT = Path(__file__).resolve().parents[2]
CALIB = "cam0=[935 0 191.5; 0 935 127.5; 0 0 1]\nbaseline=160\ndisp_scale=2\n"
SHAPE = (256, 384)


def _run(script: str, *args: object) -> subprocess.CompletedProcess:
    """``python -m MODULE ARGS`` from the repository root; ``script`` is a benchmark or ``tools.NAME``."""
    module = script if script.startswith("tools.") else f"benchmarks.{script}"
    return subprocess.run([sys.executable, "-m", module, *map(str, args)], cwd=ROOT,
                          capture_output=True, text=True, timeout=900)


def _scenes(root: Path) -> Path:
    for seed, name in enumerate(("alpha", "beta")):
        write_scene_numbered(root / name, scale=2, calib=CALIB, shape=SHAPE, seed=seed)
    return root


def _prepared_scenes(tmp_path: Path) -> Path:
    """The two scenes of :func:`_scenes` prepared into ``tmp_path/prep`` as a user prepares them."""
    scenes = _scenes(tmp_path / "scenes")
    prepared = subprocess.run([sys.executable, "-m", "sdgdepth_cli", "prepare", str(scenes), "--layout", "middlebury",
                               "--out", str(tmp_path / "prep"), "--json"], capture_output=True, text=True, cwd=ROOT)
    assert prepared.returncode == 0, prepared.stderr
    return tmp_path / "prep"


def test_standing_is_the_geometric_mean_and_the_worst_ratio_to_the_best_classical_method() -> None:
    rows = lambda net, best, other: {"network": {"rmse": net, "mae": net}, "sgbm": {"rmse": best, "mae": best},  # noqa: E731
                                     "lidar-linear": {"rmse": other, "mae": other}}
    standing = eval_real_scenes.standing({"a": rows(90, 100, 120), "b": rows(110, 100, 100)})
    assert standing["rmse_geometric_mean"] == pytest.approx(math.sqrt(0.9 * 1.1))
    assert standing["mae_worst"] == pytest.approx(1.1)


def test_the_oracle_takes_the_nearer_candidate_per_pixel() -> None:
    truth = np.array([[1.0, 2.0, 0.0]])
    chosen = real_scenes.oracle(np.array([[1.1, 3.0, 5.0]]), np.array([[1.5, 2.1, 4.0]]), truth)
    np.testing.assert_allclose(chosen, [[1.1, 2.1, 5.0]])


def test_scene_folders_are_written_from_checkouts_and_their_pairing_checked(tmp_path) -> None:
    for scene in middlebury_scenes.SCENES:
        folder = tmp_path / scene.repository / scene.folder
        write_scene_numbered(folder, scale=int(scene.scale), names=(scene.left, scene.right, scene.truth))
    done = _run("tools.middlebury_scenes", "--acv", tmp_path / "acv", "--sgm", tmp_path / "sgm", "--out", tmp_path / "out",
                "--check")
    assert done.returncode == 0, done.stderr
    lines = [json.loads(line) for line in done.stdout.splitlines()]
    assert [line["scene"] for line in lines] == [scene.name for scene in middlebury_scenes.SCENES]
    for line in lines:
        errors = line["warp_error"]
        assert errors["x1"] < errors["x0.5"] and errors["x1"] < errors["x2"]
    assert "disp_scale=16" in (tmp_path / "out" / "tsukuba" / "calib.txt").read_text()
    missing = _run("tools.middlebury_scenes", "--acv", tmp_path / "nope", "--sgm", tmp_path / "sgm", "--out", tmp_path / "o")
    assert missing.returncode == 1 and "the acv checkout?" in missing.stderr and "Traceback" not in missing.stderr


@pytest.mark.slow
def test_the_table_scores_each_scene_with_its_held_out_weights(tmp_path) -> None:
    scenes = _scenes(tmp_path / "scenes")
    held_out = tmp_path / "held_out"
    held_out.mkdir()
    shutil.copyfile(bundled_weights("guided"), held_out / "alpha.pt")
    args = ["--scenes", scenes, "--work", tmp_path / "work", "--patterns", "uniform",
            "--methods", "network,stereo-guided,sgbm", "--results", tmp_path / "results"]
    missing = _run("eval_real_scenes", *args, "--held-out-weights", held_out)
    assert missing.returncode == 1 and "beta.pt: no held-out checkpoint for scene 'beta'" in missing.stderr
    shutil.copyfile(bundled_weights("guided"), held_out / "beta.pt")
    done = _run("eval_real_scenes", *args, "--held-out-weights", held_out, "--out", tmp_path / "report.json")
    assert done.returncode == 0, done.stderr
    figures = json.loads((tmp_path / "report.json").read_text())
    assert figures["held_out"] and set(figures["scenes"]["uniform"]) == {"alpha", "beta"}
    for rows in figures["scenes"]["uniform"].values():
        assert set(rows) == {"network", "stereo-guided", "sgbm", "oracle"}
        assert rows["oracle"]["rmse"] <= min(rows["stereo-guided"]["rmse"], rows["sgbm"]["rmse"]) + 1e-6
    assert figures["standing"]["uniform"]["rmse_geometric_mean"] > 0
    assert "| uniform | alpha |" in done.stdout
    assert (tmp_path / "work" / "uniform" / "network" / "beta" / "beta.png").is_file()  # its own run


@pytest.mark.slow
def test_leave_one_scene_out_training_writes_a_checkpoint_per_fold_and_resumes(tmp_path) -> None:
    _prepared_scenes(tmp_path)
    args = ["--manifest", tmp_path / "prep" / "manifest.jsonl", "--out", tmp_path / "train", "--folds", "alpha",
            "--repeat", "2", "--threads", "1"]
    done = _run("tools.train_real", *args)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "train" / "held_out" / "alpha.pt").is_file()
    trained_on = [json.loads(line)["id"] for line in (tmp_path / "train" / "folds" / "alpha" / "train.jsonl").open()]
    assert trained_on == ["beta"]
    again = _run("tools.train_real", *args)
    assert again.returncode == 0 and again.stdout == ""  # the fold is there: nothing to do
    unknown = _run("tools.train_real", *args[:4], "--folds", "gamma")
    assert unknown.returncode == 1 and "no scene 'gamma'" in unknown.stderr
    stage2 = [*args[:2], "--out", tmp_path / "stage2", *args[4:], "--continue-from", tmp_path / "train",
              "--train-only", "fusion", "--selection-loss", "1"]
    continued = _run("tools.train_real", *stage2)
    assert continued.returncode == 0, continued.stderr
    run = tmp_path / "stage2" / "folds" / "alpha" / "run"
    assert json.loads((run / "history.jsonl").read_text().splitlines()[-1])["loss_selection"] is not None
    no_start = _run("tools.train_real", *stage2[:3], tmp_path / "stage3", *stage2[4:8], "--folds", "beta", "--continue-from",
                    tmp_path / "train")
    assert no_start.returncode == 1 and "beta.pt" in no_start.stderr and "no starting weights" in no_start.stderr


@pytest.mark.slow
def test_the_stereo_branch_prior_and_fusion_are_scored_per_scene(tmp_path) -> None:
    _prepared_scenes(tmp_path)
    done = _run("eval_stereo_branch", "--manifest", tmp_path / "prep" / "manifest.jsonl", "--out", tmp_path / "r.json",
                "--results", tmp_path)
    assert done.returncode == 0, done.stderr
    figures = json.loads((tmp_path / "r.json").read_text())["guided.pt"]
    assert set(figures) == {"alpha", "beta"}
    for rows in figures.values():
        assert rows["oracle"]["epe"] <= min(rows["stereo"]["epe"], rows["prior"]["epe"]) + 1e-6
        assert 0 <= rows["stereo_weight"] <= 1 and rows["prior"]["epe"] < 1.0  # 5 % exact hints on planes
    hidden = _run("eval_stereo_branch", "--manifest", tmp_path / "prep" / "manifest.jsonl", "--hide", "0.3",
                  "--out", tmp_path / "h.json", "--results", tmp_path)
    assert hidden.returncode == 0, hidden.stderr
    for rows in json.loads((tmp_path / "h.json").read_text())["guided.pt"].values():
        assert set(rows["hidden_hint_disagreement"]) == {"stereo", "prior"}
        assert rows["hidden_hint_disagreement"]["prior"] >= 0
    too_many = _run("eval_stereo_branch", "--manifest", tmp_path / "prep" / "manifest.jsonl", "--hide", "1")
    assert too_many.returncode == 2 and "--hide must lie in [0, 1), got 1" in too_many.stderr
    missing = _run("eval_stereo_branch", "--manifest", tmp_path / "prep" / "manifest.jsonl", "--held-out-weights",
                   tmp_path / "none", "--results", tmp_path)
    assert missing.returncode == 1 and "alpha.pt: not found (network held-out, scene 'alpha')" in missing.stderr


def test_hidden_hints_are_a_seeded_share_of_the_hints_and_ranks_correlate():
    import torch

    from benchmarks.eval_stereo_branch import hidden_hints, rank_correlation

    hint = torch.zeros(1, 40, 50)
    hint[0, ::2, ::2] = 5.0
    chosen = hidden_hints(hint, 0.3)
    assert bool((hint[0][chosen] > 0).all()) and 0.2 < chosen.sum() / (hint > 0).sum() < 0.4
    assert torch.equal(chosen, hidden_hints(hint, 0.3)) and not hidden_hints(hint, 0.0).any()
    assert rank_correlation([0.3, 0.5, 0.4], [1.0, 3.0, 2.0]) == 1.0
    assert rank_correlation([0.3, 0.5, 0.4], [3.0, 1.0, 2.0]) == -1.0

