"""The README's first command: infer on the bundled sample_data with the bundled weights, then score."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
from click.testing import CliRunner

from sdgdepth_cli.baselines import sgbm_depth
from sdgdepth_cli.cli.main import main
from sdgdepth_cli.io.images import read_rgb
from sdgdepth_cli.io.maps import read_map
from sdgdepth_cli.manifest import read_manifest
from sdgdepth_cli.metrics import score_arrays

SAMPLE = Path(__file__).resolve().parents[1] / "sample_data" / "kitti"


def test_sample_data_runs_end_to_end_with_the_bundled_weights(tmp_path):
    runner = CliRunner()
    out = tmp_path / "sample"
    result = runner.invoke(main, ["infer", str(SAMPLE), "--layout", "kitti-completion", "--out", str(out), "--json"])
    assert result.exit_code == 0, result.output
    depth_maps = sorted(out.glob("2011_09_26_drive_0007_sync/*.png"))
    assert len(depth_maps) == 3
    for path in depth_maps:
        codes = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        assert codes.dtype == np.uint16 and codes.shape == (375, 1242)
        assert (codes > 0).mean() > 0.9
    scored = runner.invoke(main, ["score", str(out), "--manifest", str(out / "prepared" / "manifest.jsonl"), "--json"])
    assert scored.exit_code == 0, scored.output
    summary = json.loads(scored.stdout)
    assert summary["frames"] == 3 and summary["frames_missing"] == 0
    # The bundled weights (README "Training"): MAE 999 mm, RMSE 3576 mm when bundled, and better
    # than stereo matching alone on the same frames (OpenCV SGBM: 5957 / 27436 mm).
    overall = summary["metrics"]["all"]
    assert 0 < overall["mae"] < 1500 and 0 < overall["rmse"] < 4500
    entries = read_manifest(out / "prepared" / "manifest.jsonl")
    sgbm = score_arrays([(sgbm_depth(read_rgb(e.left), read_rgb(e.right), e.focal_baseline), read_map(e.gt_depth, "depth"))
                         for e in entries]).mean["all"]
    assert overall["mae"] < sgbm["mae"] and overall["rmse"] < sgbm["rmse"]
