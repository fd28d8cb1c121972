"""The README's first command: infer on the bundled sample_data with the bundled weights, then score."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from sdgdepth_cli.baselines import image_guided, lidar_linear, sgbm_depth
from sdgdepth_cli.evaluation.metrics import score_arrays
from sdgdepth_cli.io.images import read_rgb
from sdgdepth_cli.io.maps import read_map
from sdgdepth_cli.manifest import read_manifest
from tests.fixtures.cli import run_cli

SAMPLE = Path(__file__).resolve().parents[1] / "sample_data" / "kitti"


def test_sample_data_runs_end_to_end_with_the_bundled_weights(tmp_path):
    out = tmp_path / "sample"
    result = run_cli("infer", str(SAMPLE), "--layout", "kitti-completion", "--out", str(out), "--json")
    assert result.exit_code == 0, result.output
    depth_maps = sorted(out.glob("2011_09_26_drive_0007_sync/*.png"))
    assert len(depth_maps) == 3
    for path in depth_maps:
        codes = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        assert codes.dtype == np.uint16 and codes.shape == (375, 1242)
        assert (codes > 0).mean() > 0.9
    scored = run_cli("score", str(out), "--manifest", str(out / "prepared" / "manifest.jsonl"), "--json")
    assert scored.exit_code == 0, scored.output
    summary = json.loads(scored.stdout)
    assert summary["frames"] == 3 and summary["frames_missing"] == 0
    # The bundled guided weights (README "Training"): RMSE below every baseline's on these frames,
    # and at least 20 % below LiDAR linear interpolation; MAE far below stereo alone.
    overall = summary["metrics"]["all"]
    assert 0 < overall["mae"] < 600 and 0 < overall["rmse"] < 2200
    entries = read_manifest(out / "prepared" / "manifest.jsonl")
    truth = [read_map(e.gt_depth, "depth") for e in entries]
    hints = [read_map(e.hint_depth, "depth") for e in entries]
    baselines = {
        "sgbm": [sgbm_depth(read_rgb(e.left), read_rgb(e.right), e.focal_baseline, h) for h, e in zip(hints, entries)],
        "linear": [lidar_linear(h) for h in hints],
        "image_guided": [image_guided(h, read_rgb(e.left)) for h, e in zip(hints, entries)],
    }
    scores = {name: score_arrays(zip(maps, truth)).mean["all"] for name, maps in baselines.items()}
    assert overall["mae"] < scores["sgbm"]["mae"]
    assert all(overall["rmse"] < score["rmse"] for score in scores.values()), scores
    assert overall["rmse"] < 0.8 * scores["linear"]["rmse"]
