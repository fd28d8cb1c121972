"""prepare checks each frame's inputs on the hints as given: unit mistakes and swapped views are
warnings naming the frame and the likely cause, hints a PNG cannot hold are counted, --strict skips."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from tests.fixtures.cli import run_cli
from tests.fixtures.datasets import write_generic


def _points_in_millimetres(root):
    path = root / "lidar" / "frame_npy.npy"
    np.save(path, np.load(path) * 1000.0)


def _swap_views(root):
    (root / "left").rename(root / "was_left")
    (root / "right").rename(root / "left")
    (root / "was_left").rename(root / "right")


def _prepare(root, out, *extra):
    result = run_cli("prepare", root, "--out", out, "--json", *extra)
    return result, json.loads(result.stdout) if result.stdout.strip() else None


def test_a_consistent_rig_prepares_without_warnings(tmp_path):
    write_generic(tmp_path / "rig", kinds=("npy",))
    result, summary = _prepare(tmp_path / "rig", tmp_path / "out")
    assert result.exit_code == 0 and summary["frame_warnings"] == []


def test_points_in_millimetres_are_named_and_the_hints_left_out_counted(tmp_path):
    write_generic(tmp_path / "rig", kinds=("npy",))
    _points_in_millimetres(tmp_path / "rig")
    result, summary = _prepare(tmp_path / "rig", tmp_path / "out")
    assert result.exit_code == 0, result.output
    by_check = {w["check"]: w["message"] for w in summary["frame_warnings"]}
    assert {w["id"] for w in summary["frame_warnings"]} == {"frame_npy"}
    assert "likely LiDAR depth in millimetres where metres are expected" in by_check["hint scale"]
    left_out, given = re.match(r"(\d+) of (\d+) hints left out", by_check["hint range"]).groups()
    assert left_out == given != "0"  # every point is a thousand times too far for a PNG
    assert "likely LiDAR depth in millimetres or centimetres" in by_check["hint range"]
    text = run_cli("prepare", tmp_path / "rig", "--out", tmp_path / "again")
    assert "frame_npy: the hints' disparities are" in text.stdout and "frames with warnings" in text.stdout


@pytest.mark.parametrize("strict", [False, True])
def test_swapped_views_are_a_warning_and_strict_skips_the_frame(tmp_path, strict):
    write_generic(tmp_path / "rig", kinds=("npy",))
    _swap_views(tmp_path / "rig")
    result, summary = _prepare(tmp_path / "rig", tmp_path / "out", *(["--strict"] if strict else []))
    if strict:
        assert result.exit_code == 3 and summary["written"] == 0
        assert "inputs disagree (--strict): the left and right images look swapped" in summary["skipped"][0]["reason"]
    else:
        assert result.exit_code == 0 and summary["written"] == 1
        assert [w["check"] for w in summary["frame_warnings"]] == ["view order"]


def test_an_inverted_lidar_transform_is_named_not_prepared_without_a_word(tmp_path):
    write_generic(tmp_path / "rig", kinds=("bin",))
    calibration = json.loads((tmp_path / "rig" / "calib.json").read_text())
    calibration["T_cam_lidar"] = np.linalg.inv(np.array(calibration["T_cam_lidar"])).tolist()
    (tmp_path / "rig" / "calib.json").write_text(json.dumps(calibration))
    result, summary = _prepare(tmp_path / "rig", tmp_path / "out")
    assert result.exit_code == 0 and summary["hint_density"] == 0
    assert [(w["id"], w["check"]) for w in summary["frame_warnings"]] == [("frame_bin", "no hint")]
    assert "check T_cam_lidar (inverted" in summary["frame_warnings"][0]["message"]
