"""The README's commands: infer on the bundled sample_data with the bundled weights, then score; the own-rig example."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from sdgdepth_cli.evaluation.metrics import score_arrays
from sdgdepth_cli.io.images import read_rgb
from sdgdepth_cli.io.manifest import read_manifest
from sdgdepth_cli.io.maps import read_map
from sdgdepth_cli.methods.classical import image_guided, lidar_linear, sgbm_depth
from tests.fixtures.cli import run_cli

SAMPLE = Path(__file__).resolve().parents[2] / "sample_data" / "kitti"


@pytest.mark.slow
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
    # The bundled guided weights (docs/guide/training.md): RMSE below every baseline's on these frames,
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


@pytest.mark.slow
def test_the_own_rig_example_runs_as_written(tmp_path, monkeypatch):
    """The README's "Your own rig" commands, word for word, in a fresh folder."""
    import re
    import shlex

    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text(encoding="utf-8")
    section = readme.split("\n## Your own rig\n", 1)[1].split("\n## ", 1)[0]
    block = re.findall(r"```bash\n(.*?)```", section, flags=re.DOTALL)[0]
    commands = [shlex.split(line) for line in block.splitlines() if not line.startswith("#")]
    assert [c[:2] for c in commands] == [["sdgdepth", "synth"], *[["sdgdepth", "infer"], ["sdgdepth", "score"]] * 2]
    monkeypatch.chdir(tmp_path)
    outputs = []
    for command in commands:
        result = run_cli(*command[1:])
        assert result.exit_code == 0, (command, result.output)
        outputs.append(result.output)
    for folder in ("preview", "uncertainty", "points"):
        assert len(list((tmp_path / "runs" / "depth" / "my_rig" / folder).iterdir())) == 4
    assert "have neither LiDAR points in reach nor a stereo match" in outputs[1]  # the dense run says how much
    assert "masked" in outputs[3] and "Prediction density:" in outputs[4]  # the masked run, scored where it holds
    assert sorted(p.name for p in tmp_path.iterdir()) == ["runs"]
