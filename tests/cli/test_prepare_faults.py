"""``prepare`` under faults: other inputs into the same folder, a full disk, clashing ids, bad rigs."""

from __future__ import annotations

import json
import os
import shutil

import numpy as np
import pytest

from sdgdepth_cli.io.manifest import read_manifest
from sdgdepth_cli.io.maps import read_map
from tests.fixtures.cli import run_cli
from tests.fixtures.datasets import write_generic
from tests.fixtures.disk import fill


def test_other_inputs_with_the_same_ids_are_redone_not_reused(tmp_path):
    write_generic(tmp_path / "a", kinds=("png", "bin"))
    shutil.copytree(tmp_path / "a", tmp_path / "b")
    assert run_cli("prepare", tmp_path / "a", "--out", tmp_path / "out", "--json").exit_code == 0
    result = run_cli("prepare", tmp_path / "b", "--out", tmp_path / "out", "--json")
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    assert (summary["written"], summary["reused"]) == (2, 0)
    assert {r["id"] for r in summary["redone"]} == {"frame_png", "frame_bin"}
    assert "made from other inputs (record differs)" in summary["redone"][0]["reason"]
    assert all(str(tmp_path / "b") in str(e.left) for e in read_manifest(tmp_path / "out" / "manifest.jsonl"))
    again = json.loads(run_cli("prepare", tmp_path / "b", "--out", tmp_path / "out", "--json").stdout)
    assert (again["written"], again["reused"], again["redone"]) == (0, 2, [])


def test_counts_add_up_when_a_frame_to_redo_fails(tmp_path):
    write_generic(tmp_path / "a", kinds=("png", "bin", "npy"))
    assert run_cli("prepare", tmp_path / "a", "--out", tmp_path / "out").exit_code == 0
    (tmp_path / "a" / "left" / "frame_bin.png").write_bytes(b"no longer an image")
    (tmp_path / "a" / "lidar" / "frame_npy.npy").unlink()
    np.save(tmp_path / "a" / "lidar" / "frame_npy.npy", np.zeros((5, 3)))  # other inputs: redone
    result = run_cli("prepare", tmp_path / "a", "--out", tmp_path / "out", "--json")
    assert result.exit_code == 3, result.output
    summary = json.loads(result.stdout)
    assert (summary["written"], summary["reused"], len(summary["skipped"])) == (1, 1, 1)
    assert [r["id"] for r in summary["redone"]] == ["frame_npy"]
    assert summary["written"] + summary["reused"] + len(summary["skipped"]) == summary["frames"]


def test_changed_calibration_redoes_the_frames(tmp_path):
    write_generic(tmp_path / "a", kinds=("png",))
    run_cli("prepare", tmp_path / "a", "--out", tmp_path / "out")
    calib = json.loads((tmp_path / "a" / "calib.json").read_text())
    calib["baseline"] = 0.31
    (tmp_path / "a" / "calib.json").write_text(json.dumps(calib))
    summary = json.loads(run_cli("prepare", tmp_path / "a", "--out", tmp_path / "out", "--json").stdout)
    assert summary["redone"] == [{"id": "frame_png", "reason": "made from other inputs (calibration differs)"}]
    assert read_manifest(tmp_path / "out" / "manifest.jsonl")[0].baseline_m == 0.31


def test_implausible_calibration_skips_the_frame_naming_the_range(tmp_path):
    write_generic(tmp_path / "a", kinds=("png",))
    for fx, problem in ((True, "'fx' must be a finite number, got True"),
                        (1e308, "focal length 1e+308 px is outside the plausible range 1 to 100000 px")):
        (tmp_path / "a" / "calib.json").write_text(json.dumps({"fx": fx, "baseline": 0.3}))
        result = run_cli("prepare", tmp_path / "a", "--out", tmp_path / f"out{fx}", "--json")
        assert result.exit_code == 3 and "Traceback" not in result.output
        assert problem in json.loads(result.stdout)["skipped"][0]["reason"]


def test_a_full_disk_is_a_skipped_frame_not_a_traceback_or_a_truncated_hint(tmp_path, tiny_disk):
    write_generic(tmp_path / "a", kinds=("png", "bin", "npy"))
    fill(tiny_disk, leave=6000)
    result = run_cli("prepare", tmp_path / "a", "--out", tiny_disk / "out", "--json")
    assert result.exit_code in (1, 3) and "Traceback" not in result.output, result.output
    assert "No space left on device" in result.output
    for hint in (tiny_disk / "out").rglob("*.png"):
        read_map(hint)  # whole, or not there at all
    assert not list(tiny_disk.rglob(".*.tmp*"))
    (tiny_disk / "filler").unlink()
    rerun = run_cli("prepare", tmp_path / "a", "--out", tiny_disk / "out", "--json")
    assert rerun.exit_code == 0, rerun.output
    summary = json.loads(rerun.stdout)
    assert summary["written"] + summary["reused"] == 3 and summary["skipped"] == []


def test_an_output_that_would_overwrite_an_input_is_refused(tmp_path):
    write_generic(tmp_path / "a", kinds=("png",))
    hint = tmp_path / "a" / "hints" / "frame_png_depth.png"
    hint.parent.mkdir()
    shutil.move(tmp_path / "a" / "lidar" / "frame_png.png", hint)
    (tmp_path / "a" / "lidar").rmdir()
    (tmp_path / "a" / "lidar").symlink_to(hint.parent)
    (tmp_path / "a" / "lidar" / "frame_png.png").symlink_to(hint)
    result = run_cli("prepare", tmp_path / "a", "--out", tmp_path / "a", "--json")
    assert result.exit_code == 3, result.output
    assert "would overwrite one of its inputs" in json.loads(result.stdout)["skipped"][0]["reason"]


@pytest.mark.parametrize("kind", ["FIFO", "folder"])
def test_a_fifo_or_folder_in_a_generic_dataset_fails_its_frame_naming_it(tmp_path, kind):
    """A FIFO or a folder named as a left image or as ground truth used to vanish from the
    listing: the frame was dropped, or kept without its ground truth, without a word."""
    write_generic(tmp_path / "a", kinds=("png", "bin", "npy"))
    left_odd = tmp_path / "a" / "left" / "frame_png.png"
    gt_odd = tmp_path / "a" / "gt" / "frame_bin.png"
    for odd in (left_odd, gt_odd):
        odd.unlink()
        os.mkfifo(odd) if kind == "FIFO" else odd.mkdir()
    result = run_cli("prepare", tmp_path / "a", "--out", tmp_path / "out", "--json")
    assert result.exit_code == 3, result.output
    summary = json.loads(result.stdout)
    reasons = {s["id"]: s["reason"] for s in summary["skipped"]}
    assert reasons == {"frame_png": f"{left_odd}: not a regular file but a {kind}; expected a left image",
                       "frame_bin": f"{gt_odd}: not a regular file but a {kind}; expected a ground-truth map"}
    assert [e.id for e in read_manifest(tmp_path / "out" / "manifest.jsonl")] == ["frame_npy"]
