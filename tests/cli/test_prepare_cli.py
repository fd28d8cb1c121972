"""``sdgdepth prepare`` through the command line: output, exit codes, errors, laziness."""

from __future__ import annotations

import json
import subprocess
import sys

import cv2
import numpy as np

from sdgdepth_cli.cli.exit_codes import ExitCode
from sdgdepth_cli.cli.options import LAYOUT_CHOICES
from sdgdepth_cli.cli.prepare import HINT_SAMPLING_CHOICES
from sdgdepth_cli.datasets import LAYOUTS
from sdgdepth_cli.datasets.record import HINT_SAMPLERS
from sdgdepth_cli.io.maps import read_map, write_map
from tests.fixtures.cli import run_cli, run_module
from tests.fixtures.datasets import DATE, write_generic, write_kitti_raw_drive, write_vkitti2


def test_json_summary_and_manifest(tmp_path):
    write_vkitti2(tmp_path / "vk", scenes=(("Scene02", "rain"),), frames=2)
    result = run_cli("prepare", tmp_path / "vk", "--out", tmp_path / "out", "--json", "--hint-density", "0.02", "--seed", "3")
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    assert summary["layout"] == "vkitti2" and summary["layout_detected"] is True
    assert summary["written"] == 2 and summary["skipped"] == []
    assert abs(summary["hint_density"] - 0.02) < 1e-4
    lines = [json.loads(line) for line in (tmp_path / "out" / "manifest.jsonl").read_text().splitlines()]
    assert set(lines[0]) == {"id", "left", "right", "hint_depth", "hint_disparity", "gt_depth", "focal_px",
                             "baseline_m", "height", "width", "principal_point"}
    assert lines[0]["hint_depth"] == "hints/Scene02/rain/00000_depth.png"
    assert lines[0]["hint_disparity"] == "hints/Scene02/rain/00000_disparity.png"
    assert lines[0]["gt_depth"] == "gt/Scene02/rain/00000_depth.exr"
    assert lines[0]["left"].endswith("Scene02/rain/frames/rgb/Camera_0/rgb_00000.jpg")


def test_summary_table_says_which_layout(tmp_path):
    write_kitti_raw_drive(tmp_path / "raw", 1, frames=1)
    result = run_cli("prepare", tmp_path / "raw", "--out", tmp_path / "out")
    assert result.exit_code == 0, result.output
    assert "kitti-raw (detected)" in result.stdout and "written" in result.stdout
    rerun = run_cli("prepare", tmp_path / "raw", "--out", tmp_path / "out", "--layout", "kitti-raw", "--json")
    assert json.loads(rerun.stdout)["reused"] == 1 and json.loads(rerun.stdout)["layout_detected"] is False


def test_skipped_frames_give_exit_status_3_and_are_listed(tmp_path):
    drive = write_kitti_raw_drive(tmp_path / "raw", 1, frames=2)
    (drive / "velodyne_points" / "data" / "0000000001.bin").write_bytes(b"\0" * 20)
    result = run_cli("prepare", tmp_path / "raw", "--out", tmp_path / "out")
    assert result.exit_code == ExitCode.SOME_FAILED == 3
    assert "skipped frames" in result.stdout and "not a multiple of 16" in result.stdout
    as_json = run_cli("prepare", tmp_path / "raw", "--out", tmp_path / "out", "--json")
    summary = json.loads(as_json.stdout)
    assert as_json.exit_code == 3 and summary["reused"] == 1
    assert summary["skipped"][0]["id"] == f"{DATE}_drive_0001_sync/0000000001"


def test_split_and_limit(tmp_path):
    write_kitti_raw_drive(tmp_path / "raw", 1, frames=3)
    write_kitti_raw_drive(tmp_path / "raw", 2, frames=3)
    result = run_cli("prepare", tmp_path / "raw", "--out", tmp_path / "out", "--split", f"{DATE}_drive_0002_sync", "--limit", "2", "--json")
    assert json.loads(result.stdout)["written"] == 2
    ids = [json.loads(line)["id"] for line in (tmp_path / "out" / "manifest.jsonl").read_text().splitlines()]
    assert ids == [f"{DATE}_drive_0002_sync/0000000000", f"{DATE}_drive_0002_sync/0000000001"]


def test_user_mistakes_are_one_line_errors(tmp_path):
    write_generic(tmp_path / "rig", kinds=("png",))
    result = run_cli("prepare", tmp_path / "rig", "--out", tmp_path / "out", "--split", "train")
    assert result.exit_code == 1
    assert result.output.strip() == "Error: unknown split 'train' for layout generic (use all)"
    (tmp_path / "empty").mkdir()
    result = run_cli("prepare", tmp_path / "empty", "--out", tmp_path / "out")
    assert result.exit_code == 1 and "no known dataset layout here" in result.output
    assert "Traceback" not in result.output
    result = run_cli("prepare", tmp_path / "rig", "--out", tmp_path / "out", "--hint-density", "0")
    assert result.exit_code == 2 and "--hint-density" in result.output


def test_layout_choices_match_the_registry():
    assert LAYOUT_CHOICES == ("auto", *LAYOUTS)
    assert HINT_SAMPLING_CHOICES == tuple(HINT_SAMPLERS)


def test_authors_hint_sampling_through_the_cli(tmp_path):
    write_vkitti2(tmp_path / "vk", scenes=(("Scene02", "rain"),), frames=1)
    for sampling in HINT_SAMPLING_CHOICES:
        result = run_cli("prepare", tmp_path / "vk", "--out", tmp_path / sampling, "--json", "--hint-sampling", sampling, "--seed", "3")
        assert result.exit_code == 0, result.output
    hints = [read_map(tmp_path / s / "hints/Scene02/rain/00000_depth.png") > 0 for s in HINT_SAMPLING_CHOICES]
    assert abs(int(hints[0].sum()) - int(hints[1].sum())) <= 1 and not np.array_equal(*hints)  # round vs floor
    assert run_cli("prepare", tmp_path / "vk", "--out", tmp_path / "x", "--hint-sampling", "paper").exit_code == 2


def test_cli_import_stays_light_and_module_entry_point_works():
    code = "import sys, sdgdepth_cli.cli.main; print(any(m.startswith('sdgdepth_cli.datasets') or m == 'torch' for m in sys.modules))"
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip() == "False"
    result = run_module("prepare", "--help")
    assert result.returncode == 0 and "--raw-root" in result.stdout


def test_frames_with_ordinary_names_are_prepared_and_an_unusable_one_fails_alone(tmp_path):
    root = tmp_path / "rig"
    stems = ["good", "a b", "café", "x#1", "it's", "c:d", "e,f", ".hidden"]
    for sub in ("left", "right", "lidar"):
        (root / sub).mkdir(parents=True)
    image = np.random.default_rng(0).integers(0, 256, (64, 128, 3)).astype(np.uint8)
    hint = np.zeros((64, 128), np.float32)
    hint[::4, ::4] = 10.0
    for stem in stems:
        cv2.imwrite(str(root / "left" / f"{stem}.png"), image)
        cv2.imwrite(str(root / "right" / f"{stem}.png"), image)
        write_map(root / "lidar" / f"{stem}.png", hint)
    (root / "calib.json").write_text(json.dumps({"fx": 100.0, "baseline": 0.5}))
    result = run_cli("prepare", str(root), "--out", str(tmp_path / "out"), "--json")
    assert result.exit_code == 3, result.output
    summary = json.loads(result.stdout)
    assert summary["written"] == len(stems) - 1
    manifest = [json.loads(line)["id"] for line in (tmp_path / "out" / "manifest.jsonl").read_text().splitlines()]
    assert sorted(manifest) == sorted(stems[:-1])
    assert [s["id"] for s in summary["skipped"]] == [".hidden"] and "starts with a dot" in summary["skipped"][0]["reason"]
    infer = run_cli("infer", str(tmp_path / "out" / "manifest.jsonl"), "--out", str(tmp_path / "depth"),
                    "--method", "lidar-nearest", "--json")
    assert infer.exit_code == 0, infer.output
    assert sorted(p.stem for p in (tmp_path / "depth").glob("*.png")) == sorted(stems[:-1])


def test_a_skipped_frame_id_with_a_control_character_is_printed_escaped(tmp_path):
    from tests.fixtures.datasets import write_generic

    write_generic(tmp_path / "rig", kinds=("png",))
    for folder in ("left", "right", "lidar", "gt"):
        (tmp_path / "rig" / folder / "frame_png.png").rename(tmp_path / "rig" / folder / "a\tb.png")
    result = run_cli("prepare", tmp_path / "rig", "--out", tmp_path / "out")
    assert result.exit_code == 3
    assert "\t" not in result.stdout and "'a\\tb'" in result.stdout
