"""``sdgdepth score`` end to end on generated KITTI-named folders: every output file, exit codes,
manifests with calibration, and bad input."""

from __future__ import annotations

import csv
import dataclasses
import json
import os
from pathlib import Path

import cv2
import numpy as np
import pytest

from sdgdepth_cli.evaluation.metrics import DepthRange, score_arrays
from sdgdepth_cli.io.manifest import ManifestEntry, write_manifest
from sdgdepth_cli.io.maps import read_map, write_map
from sdgdepth_cli.io.output_paths import frame_output_path
from tests.fixtures.cli import run_cli, run_module

H, W = 24, 64
NAMES = [f"2011_09_26_drive_0002_sync_groundtruth_depth_{i:010d}_image_02" for i in (5, 6, 7, 8, 9)]


def _frame(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    scene = rng.uniform(3, 90, (H, W)).astype(np.float32)
    gt = np.where(rng.random((H, W)) < 0.3, scene, 0).astype(np.float32)
    pred = (scene * rng.uniform(0.9, 1.1, scene.shape)).astype(np.float32)
    pred[rng.random((H, W)) < 0.1] = 0  # holes for the devkit filling
    return pred, gt


@pytest.fixture()
def folders(tmp_path: Path) -> tuple[Path, Path]:
    """``val_selection_cropped/groundtruth_depth`` and a prediction folder with the same names."""
    rng = np.random.default_rng(0)
    gt_dir = tmp_path / "val_selection_cropped" / "groundtruth_depth"
    pred_dir = tmp_path / "predictions"
    for name in NAMES:
        pred, gt = _frame(rng)
        write_map(gt_dir / f"{name}.png", gt)
        write_map(pred_dir / f"{name}.png", pred)
    return pred_dir, gt_dir



def test_end_to_end_writes_every_output_file(folders, tmp_path):
    pred_dir, gt_dir = folders
    out = tmp_path / "report"
    result = run_cli("score", pred_dir, gt_dir, "--out", out, "--worst", "2", "--jobs", "2")
    assert result.exit_code == 0, result.output + result.stderr
    assert "RMSE" in result.output and "20-100 m" in result.output

    # the same numbers as the library on the maps as stored (PNG-quantised)
    arrays = [(read_map(pred_dir / f"{n}.png"), read_map(gt_dir / f"{n}.png")) for n in NAMES]
    expected = score_arrays(arrays, ranges=[DepthRange(0, 20), DepthRange(20, 100)])

    summary = json.loads((out / "summary.json").read_text())
    assert summary["frames"] == 5 and summary["frames_missing"] == 0
    for region in ("all", "0-20", "20-100"):
        for key in ("mae", "rmse", "imae", "irmse", "silog", "delta1"):
            assert summary["metrics"][region][key] == pytest.approx(expected.mean[region][key]), (region, key)
    assert "epe" not in summary["metrics"]["all"]  # no calibration given

    stats = (out / "stats_depth.txt").read_text().splitlines()
    assert len(stats) == 27 and stats[3].startswith("mean rmse: ")
    assert float(stats[3].split(": ")[1]) == pytest.approx(expected.mean["all"]["rmse"] / 1000, abs=1e-6)

    with open(out / "per_frame.csv") as handle:
        rows = list(csv.DictReader(handle))
    assert [r["id"] for r in rows] == NAMES
    assert np.mean([float(r["rmse"]) for r in rows]) == pytest.approx(expected.mean["all"]["rmse"])
    assert {"rmse[0-20]", "irmse[20-100]", "gt_pixels[0-20]"} <= set(rows[0])

    worst = [w["id"] for w in summary["worst_frames"]]
    assert len(worst) == 2 and summary["worst_frames"][0]["rmse_mm"] == pytest.approx(max(float(r["rmse"]) for r in rows))
    for frame_id in worst:
        image = cv2.imread(str(out / "errors" / f"{frame_id}.png"), cv2.IMREAD_UNCHANGED)
        assert image.shape == (H, W, 3) and image.any()
    plot = cv2.imread(str(out / "rmse_by_depth.png"))
    assert plot is not None and plot.ndim == 3
    assert len(summary["rmse_by_depth"]) > 5 and all(b["pixels"] > 0 for b in summary["rmse_by_depth"])

    report = (out / "report.md").read_text()
    assert "| RMSE | mm |" in report and f"(errors/{worst[0]}.png)" in report and "rmse_by_depth.png" in report
    assert not list(out.rglob(".*tmp*"))  # atomic writes left no temporaries


def test_json_output_and_fail_if_gates(folders):
    pred_dir, gt_dir = folders
    ok = run_cli("score", pred_dir, gt_dir, "--json", "--fail-if", "rmse>1e9", "--fail-if", "irmse@0-20>1e9")
    assert ok.exit_code == 0, ok.stderr
    summary = json.loads(ok.stdout)
    assert [g["failed"] for g in summary["fail_if"]] == [False, False]

    bad = run_cli("score", pred_dir, gt_dir, "--json", "--fail-if", "rmse>1", "--fail-if", "mae<0")
    assert bad.exit_code == 4  # a gate, never confused with bad input (1)
    assert json.loads(bad.stdout)["fail_if"][0]["failed"] is True
    assert "FAILED --fail-if rmse>1: rmse is" in bad.stderr and "mae<0" not in bad.stderr


def test_missing_prediction_exits_1_naming_the_file_unless_allowed(folders):
    pred_dir, gt_dir = folders
    (pred_dir / f"{NAMES[2]}.png").unlink()
    result = run_cli("score", pred_dir, gt_dir)
    assert result.exit_code == 1
    assert f"{NAMES[2]}.png" in result.stderr and "--allow-missing" in result.stderr

    allowed = run_cli("score", pred_dir, gt_dir, "--allow-missing", "--json")
    assert allowed.exit_code == 0
    summary = json.loads(allowed.stdout)
    assert summary["frames"] == 4 and summary["frames_missing"] == 1 and summary["missing_ids"] == [NAMES[2]]
    assert "1 frame(s) without prediction" in allowed.stderr


def test_size_mismatch_and_wrong_png_type_exit_1_naming_the_file(folders):
    pred_dir, gt_dir = folders
    write_map(pred_dir / f"{NAMES[1]}.png", np.ones((H, W - 1), np.float32))
    result = run_cli("score", pred_dir, gt_dir)
    assert result.exit_code == 1 and f"{NAMES[1]}.png" in result.stderr and "differs from ground truth" in result.stderr

    write_map(pred_dir / f"{NAMES[1]}.png", np.ones((H, W), np.float32))
    cv2.imwrite(str(pred_dir / f"{NAMES[3]}.png"), np.full((H, W), 7, np.uint8))
    result = run_cli("score", pred_dir, gt_dir)
    assert result.exit_code == 1 and f"{NAMES[3]}.png" in result.stderr and "16-bit" in result.stderr


def test_all_empty_prediction_exits_1(folders):
    pred_dir, gt_dir = folders
    write_map(pred_dir / f"{NAMES[0]}.png", np.zeros((H, W), np.float32))
    result = run_cli("score", pred_dir, gt_dir)
    assert result.exit_code == 1 and "no valid pixel" in result.stderr


def test_manifest_with_calibration_gives_epe_and_d1_and_mixed_formats(tmp_path):
    rng = np.random.default_rng(1)
    pred_dir, entries = tmp_path / "out", []
    for index, suffix in enumerate([".png", ".npy", ".exr"]):
        frame_id = f"2011_09_26_drive_0002_sync/{index + 5:010d}"
        pred, gt = _frame(rng)
        gt_path = tmp_path / "data" / "2011_09_26_drive_0002_sync" / "proj_depth" / "groundtruth" / "image_02" / f"{index + 5:010d}.png"
        write_map(gt_path, gt)
        write_map(frame_output_path(pred_dir, frame_id, suffix), pred)
        entries.append(ManifestEntry(id=frame_id, left=tmp_path / "l.png", right=tmp_path / "r.png",
                                     hint_depth=tmp_path / "h.png", hint_disparity=tmp_path / "d.png",
                                     focal_px=721.5377, baseline_m=0.5327, height=H, width=W, gt_depth=gt_path))
    entries.append(ManifestEntry(id="no_gt", left=tmp_path / "l.png", right=tmp_path / "r.png",
                                 hint_depth=tmp_path / "h.png", hint_disparity=tmp_path / "d.png",
                                 focal_px=721.5377, baseline_m=0.5327, height=H, width=W))
    manifest = tmp_path / "prepared" / "manifest.jsonl"
    write_manifest(manifest, entries)

    result = run_cli("score", pred_dir, "--manifest", manifest, "--json", "--fail-if", "d1>100")
    assert result.exit_code == 0, result.stderr
    summary = json.loads(result.stdout)
    assert summary["frames"] == 3 and summary["without_gt"] == 1
    assert "warning: 1 frame(s) of the manifest have no gt_depth and are not scored" in result.stderr
    assert summary["metrics"]["all"]["epe"] > 0 and 0 <= summary["metrics"]["all"]["d1"] <= 100
    # the manifest may also stand in place of GT
    positional = run_cli("score", pred_dir, manifest, "--json")
    assert positional.exit_code == 0 and json.loads(positional.stdout)["metrics"] == summary["metrics"]


def test_nested_folders_match_by_relative_path(tmp_path):
    rng = np.random.default_rng(2)
    for drive in ("drive_a", "drive_b"):
        pred, gt = _frame(rng)
        write_map(tmp_path / "gt" / drive / "0000000005.png", gt)
        write_map(tmp_path / "pred" / drive / "0000000005.npy", pred)
    result = run_cli("score", tmp_path / "pred", tmp_path / "gt", "--json", "--out", tmp_path / "rep", "--worst", "1")
    assert result.exit_code == 0, result.stderr
    summary = json.loads(result.stdout)
    assert summary["frames"] == 2
    assert (tmp_path / "rep" / "errors" / f"{summary['worst_frames'][0]['id'].replace('/', '__')}.png").is_file()


def test_bad_options_are_usage_errors(folders):
    pred_dir, gt_dir = folders
    for args, message in [(["--ranges", "20-10"], "lo < hi"), (["--fail-if", "speed>1"], "unknown metric"),
                          (["--fail-if", "rmse@0-5>1"], "not one of --ranges"),
                          (["--min-depth", "50", "--max-depth", "10"], "below --max-depth")]:
        result = run_cli("score", pred_dir, gt_dir, *args)
        assert result.exit_code == 2 and message in result.stderr, (args, result.stderr)
    assert run_cli("score", pred_dir).exit_code == 2  # neither GT nor --manifest


def test_real_process_exit_code_and_one_line_error(tmp_path):
    run = run_module("score", tmp_path, tmp_path / "nope")
    assert run.returncode == 1
    assert run.stderr.strip().splitlines()[-1] == f"Error: {tmp_path / 'nope'}: not a folder"


def test_paper_protocol_needs_calibration_and_reports_its_limits(folders):
    pred_dir, gt_dir = folders
    result = run_cli("score", pred_dir, gt_dir, "--protocol", "paper")
    assert result.exit_code == 2 and "needs calibration" in result.stderr
    paper = run_cli("score", pred_dir, gt_dir, "--protocol", "paper", "--focal-baseline", "387.6", "--json")
    devkit = run_cli("score", pred_dir, gt_dir, "--focal-baseline", "387.6", "--json")
    assert paper.exit_code == 0 and devkit.exit_code == 0, paper.stderr
    p, d = json.loads(paper.stdout), json.loads(devkit.stdout)
    assert p["protocol"] == "paper" and (p["min_depth_m"], p["max_depth_m"]) == (0.0, 100.0)
    assert p["gt_pixels"]["all"] < d["gt_pixels"]["all"]  # GT holes in the prediction are not scored
    assert p["metrics"]["all"]["rmse"] != pytest.approx(d["metrics"]["all"]["rmse"])


def test_unwritable_out_is_exit_1_not_a_gate_failure(folders, tmp_path):
    pred_dir, gt_dir = folders
    (tmp_path / "a_file").write_text("")
    result = run_cli("score", pred_dir, gt_dir, "--out", tmp_path / "a_file" / "report")
    assert result.exit_code == 1 and "a_file" in result.stderr


def test_a_fifo_among_the_predictions_is_named_not_skipped(tmp_path):
    import os

    depth = np.full((20, 30), 5.0, np.float32)
    for name in ("a", "b"):
        write_map(tmp_path / "pred" / f"{name}.exr", depth, "depth")
        write_map(tmp_path / "gt" / f"{name}.exr", depth, "depth")
    os.mkfifo(tmp_path / "pred" / "c.exr")
    write_map(tmp_path / "gt" / "c.exr", depth, "depth")
    result = run_cli("score", tmp_path / "pred", tmp_path / "gt", "--json")
    assert result.exit_code == 1
    assert result.stderr.strip() == f"Error: {tmp_path / 'pred' / 'c.exr'}: not a regular file but a FIFO; expected a file"


def test_frames_whose_ids_sanitise_alike_get_error_images_of_their_own(tmp_path):
    rng = np.random.default_rng(2)
    ids = ["a b", "a_b", "c/d", "c__d", "E", "e"]
    for frame_id in ids:
        pred, gt = _frame(rng)
        write_map(frame_output_path(tmp_path / "gt", frame_id, ".png"), gt)
        write_map(frame_output_path(tmp_path / "pred", frame_id, ".png"), pred)
    result = run_cli("score", tmp_path / "pred", tmp_path / "gt", "--out", tmp_path / "r")
    assert result.exit_code == 0, result.output + result.stderr
    links = dict(line[3:].split("](") for line in (tmp_path / "r" / "report.md").read_text().splitlines()
                 if line.startswith("- ["))
    links = {frame_id: link.split(")")[0] for frame_id, link in links.items()}
    assert sorted(links) == sorted(ids) and len({link.casefold() for link in links.values()}) == len(ids)
    assert sorted(p.relative_to(tmp_path / "r").as_posix() for p in (tmp_path / "r" / "errors").iterdir()) == sorted(links.values())
    assert links["a_b"] == "errors/a_b.png" and links["c__d"] == "errors/c__d.png"  # safe ids keep their names
    assert links["E"] != "errors/E.png" and links["e"] != "errors/e.png"  # one file on a case-insensitive system


@pytest.mark.parametrize("link", ["hard", "symbolic"])
def test_predictions_that_are_links_to_their_ground_truth_are_refused(folders, tmp_path, link):
    _, gt_dir = folders
    linked = tmp_path / "linked"
    linked.mkdir()
    for name in NAMES:
        (os.link if link == "hard" else os.symlink)(gt_dir / f"{name}.png", linked / f"{name}.png")
    entries = [ManifestEntry(id=name, left=tmp_path / "l.png", right=tmp_path / "r.png", hint_depth=tmp_path / "h.png",
                             hint_disparity=tmp_path / "d.png", focal_px=721.5377, baseline_m=0.5327, height=H,
                             width=W, gt_depth=gt_dir / f"{name}.png") for name in NAMES]
    write_manifest(tmp_path / "manifest.jsonl", entries)
    first = linked / f"{NAMES[0]}.png"
    for ground_truth in ([gt_dir], ["--manifest", tmp_path / "manifest.jsonl"]):
        result = run_cli("score", linked, *ground_truth, "--json")
        assert result.exit_code == 1 and result.stdout == ""
        assert result.stderr == (f"Error: {first}: is the ground truth {gt_dir / first.name} of frame {NAMES[0]!r} "
                                 "itself (a link to it), not a prediction\n")


@pytest.mark.parametrize("inside", ["gt", "gt/rep", "pred", "pred/rep"])
def test_reports_inside_a_folder_score_reads_are_refused(folders, inside):
    pred_dir, gt_dir = folders
    out = {"gt": gt_dir, "pred": pred_dir}[inside.split("/")[0]] / inside.partition("/")[2]
    result = run_cli("score", pred_dir, gt_dir, "--out", out)
    folder = gt_dir if inside.startswith("gt") else pred_dir
    kind = "ground-truth" if inside.startswith("gt") else "prediction"
    assert result.exit_code == 1 and result.stderr == (
        f"Error: {out}: lies inside the {kind} folder {folder}: the next score would read the reports as "
        "frames; write them to a folder outside it\n")
    assert not (out / "errors").exists() and not (out / "summary.json").exists()
    assert run_cli("score", pred_dir, gt_dir).exit_code == 0


def test_reports_inside_the_prediction_folder_of_a_manifest_are_refused(tmp_path):
    gt, pred = tmp_path / "gt.png", tmp_path / "pred" / "a.png"
    write_map(gt, np.full((H, W), 5.0, np.float32))
    write_map(pred, np.full((H, W), 5.0, np.float32))
    write_manifest(tmp_path / "manifest.jsonl", [ManifestEntry(
        id="a", left=tmp_path / "l.png", right=tmp_path / "r.png", hint_depth=tmp_path / "h.png",
        hint_disparity=tmp_path / "d.png", focal_px=721.5377, baseline_m=0.5327, height=H, width=W, gt_depth=gt)])
    result = run_cli("score", tmp_path / "pred", "--manifest", tmp_path / "manifest.jsonl", "--out", tmp_path / "pred")
    assert result.exit_code == 1 and "lies inside the prediction folder" in result.stderr
    assert run_cli("score", tmp_path / "pred", "--manifest", tmp_path / "manifest.jsonl", "--out", tmp_path).exit_code == 0


def test_a_masked_prediction_says_its_density_and_held_scores_only_what_it_holds(tmp_path):
    """Half of the prediction masked away: devkit fills it and says how much; held leaves it out."""
    rng = np.random.default_rng(3)
    gt_dir, pred_dir = tmp_path / "gt", tmp_path / "pred"
    scene = rng.uniform(5, 50, (H, W)).astype(np.float32)
    pred = scene.copy()
    pred[:, W // 2:] = 0  # the right half masked
    write_map(gt_dir / "a.png", scene)
    write_map(pred_dir / "a.png", pred)
    devkit = run_cli("score", pred_dir, gt_dir, "--json")
    summary = json.loads(devkit.stdout)
    assert devkit.exit_code == 0 and summary["prediction_density"] == pytest.approx(0.5)
    assert summary["gt_pixels_filled"] == pytest.approx(0.5) and summary["metrics"]["all"]["mae"] > 100
    held = run_cli("score", pred_dir, gt_dir, "--json", "--protocol", "held")
    kept = json.loads(held.stdout)
    assert kept["gt_pixels"]["all"] == H * W // 2 and kept["gt_pixels_filled"] == 0.0
    assert kept["metrics"]["all"]["mae"] < 5  # 16-bit PNG rounding only
    table = run_cli("score", pred_dir, gt_dir, "--out", tmp_path / "report")
    line = "Prediction density: 50.0 % of the pixels hold a value; 50.0 % of the scored GT pixels had none and were filled"
    assert line in table.stdout and line in (tmp_path / "report" / "report.md").read_text()


def test_the_protocol_choices_are_the_scorers():
    from sdgdepth_cli.cli.score import ScoreScope
    from sdgdepth_cli.evaluation.metrics import PROTOCOLS

    choice = next(f for f in dataclasses.fields(ScoreScope) if f.name == "protocol").metadata["click"]["type"]
    assert tuple(choice.choices) == PROTOCOLS
