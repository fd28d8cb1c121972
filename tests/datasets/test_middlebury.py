"""``prepare --layout middlebury``: both year forms, depth through the calibration, simulated hints."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.datasets import detect_layout, open_layout
from sdgdepth_cli.datasets.options import LayoutOptions
from sdgdepth_cli.datasets.prepare import shift_left
from sdgdepth_cli.datasets.simulated_lidar import lines_for_density
from sdgdepth_cli.io.calibration import read_middlebury_calib
from sdgdepth_cli.io.images import read_rgb
from sdgdepth_cli.io.manifest import read_manifest
from sdgdepth_cli.io.maps import read_map
from tests.fixtures.cli import run_cli
from tests.fixtures.middlebury import BASELINE_MM, DOFFS_PX, FOCAL_PX, write_scene_2014, write_scene_numbered

FOCAL_BASELINE = FOCAL_PX * BASELINE_MM / 1000


def _prepare(source, out, *options) -> dict:
    result = run_cli("prepare", source, "--layout", "middlebury", "--out", out, "--json", *options)
    assert result.exit_code in (0, 3), result.output
    return json.loads(result.stdout)


def test_the_2014_form_gives_depth_through_calib_txt_and_shifts_the_right_view_by_doffs(tmp_path) -> None:
    disparity = write_scene_2014(tmp_path / "scenes" / "Plane")
    summary = _prepare(tmp_path / "scenes", tmp_path / "out")
    assert summary["layout"] == "middlebury" and not summary["skipped"]
    entry, = read_manifest(tmp_path / "out" / "manifest.jsonl")
    assert entry.id == "Plane" and entry.focal_px == FOCAL_PX and entry.baseline_m == pytest.approx(0.16)
    gt = read_map(entry.gt_depth, "depth")
    known = np.isfinite(disparity)
    np.testing.assert_allclose(gt[known], FOCAL_BASELINE / (disparity[known] + DOFFS_PX), rtol=1e-6)
    assert np.all(gt[~known] == 0)
    # the prepared right view is the original moved left by doffs: disparity = f B / depth again
    original = read_rgb(tmp_path / "scenes" / "Plane" / "im1.png")
    shifted = read_rgb(entry.right)
    np.testing.assert_array_equal(shifted[:, :-2], original[:, 2:])
    assert np.all(shifted[:, -2:] == 0)


def test_hints_are_drawn_from_known_ground_truth_only_and_follow_the_seed(tmp_path) -> None:
    write_scene_2014(tmp_path / "scenes" / "Plane")
    for pattern in ("uniform", "lines"):
        first = _prepare(tmp_path / "scenes", tmp_path / pattern, "--hints", pattern, "--hint-density", "0.2")
        entry, = read_manifest(tmp_path / pattern / "manifest.jsonl")
        hints, gt = read_map(entry.hint_depth, "depth"), read_map(entry.gt_depth, "depth")
        assert np.all(gt[hints > 0] > 0) and np.count_nonzero(hints[:4, :6]) == 0
        np.testing.assert_allclose(hints[hints > 0], gt[hints > 0], rtol=2e-3)  # a PNG's 1/256 m steps
        assert 0.1 < first["hint_density"] < 0.3
        again = _prepare(tmp_path / "scenes", tmp_path / f"{pattern}_seed1", "--hints", pattern, "--hint-density",
                         "0.2", "--seed", "1")
        assert again["hint_density"] > 0
        other = read_map(read_manifest(tmp_path / f"{pattern}_seed1" / "manifest.jsonl")[0].hint_depth, "depth")
        assert not np.array_equal(other > 0, hints > 0)
    lines = read_map(read_manifest(tmp_path / "lines" / "manifest.jsonl")[0].hint_depth, "depth") > 0
    uniform = read_map(read_manifest(tmp_path / "uniform" / "manifest.jsonl")[0].hint_depth, "depth") > 0
    # scan lines: at most one point per column and line, on few rows; uniform hints spread over most rows
    assert lines.sum(axis=0).max() <= lines_for_density(0.2, lines.shape[0]) and np.count_nonzero(lines.any(axis=1)) < np.count_nonzero(uniform.any(axis=1))


def test_older_scenes_need_focal_baseline_and_scale_from_the_command_line_or_their_calib_txt(tmp_path) -> None:
    disparity = write_scene_numbered(tmp_path / "scenes" / "Cloth", scale=2)
    summary = _prepare(tmp_path / "scenes", tmp_path / "missing")
    reason, = [s["reason"] for s in summary["skipped"]]
    assert "--focal" in reason and "--baseline" in reason and str(tmp_path / "scenes" / "Cloth") in reason
    summary = _prepare(tmp_path / "scenes", tmp_path / "no_scale", "--focal", 1870, "--baseline", 0.16)
    assert "--gt-scale" in summary["skipped"][0]["reason"] and "disp1.png" in summary["skipped"][0]["reason"]
    _prepare(tmp_path / "scenes", tmp_path / "out", "--focal", 1870, "--baseline", 0.16, "--gt-scale", 2)
    entry, = read_manifest(tmp_path / "out" / "manifest.jsonl")
    assert entry.left.name == "view1.png" and entry.right.name == "view5.png"  # used in place: no doffs
    gt = read_map(entry.gt_depth, "depth")
    known = disparity > 0
    np.testing.assert_allclose(gt[known], 1870 * 0.16 / disparity[known], rtol=1e-6)
    assert np.all(gt[~known] == 0)


def test_a_scenes_calib_txt_wins_over_the_command_line_and_gives_the_scale(tmp_path) -> None:
    calib = "cam0=[500 0 31.5; 0 500 23.5; 0 0 1]\nbaseline=100\ndisp_scale=4\n"
    disparity = write_scene_numbered(tmp_path / "scenes" / "tsukuba", scale=4, names=("im3.png", "im4.png", "disp3.pgm"),
                                     calib=calib)
    _prepare(tmp_path / "scenes", tmp_path / "out", "--focal", 1870, "--baseline", 0.16, "--gt-scale", 2)
    entry, = read_manifest(tmp_path / "out" / "manifest.jsonl")
    assert (entry.focal_px, entry.baseline_m) == (500, pytest.approx(0.1))
    assert entry.left.name == "im3.png" and entry.right.name == "im4.png"
    known = disparity > 0
    np.testing.assert_allclose(read_map(entry.gt_depth, "depth")[known], 50 / disparity[known], rtol=1e-6)


def test_left_is_the_lowest_view_with_ground_truth_and_right_the_highest_other(tmp_path) -> None:
    folder = tmp_path / "cones"
    write_scene_numbered(folder, scale=4, names=("im2.png", "im6.png", "disp2.png"))
    cv2.imwrite(str(folder / "disp6.png"), np.zeros((4, 4), np.uint8))
    cv2.imwrite(str(folder / "im4.png"), np.zeros((4, 4, 3), np.uint8))
    frame, = open_layout(folder, "middlebury", LayoutOptions(focal_px=935, baseline_m=0.16, disparity_scale=4)).frames
    assert (frame.left.name, frame.right.name, frame.gt.path.name) == ("im2.png", "im6.png", "disp2.png")
    assert frame.id == "cones"  # SOURCE is the scene itself


def test_detected_and_selected_by_scene_and_unknown_scenes_named(tmp_path) -> None:
    write_scene_2014(tmp_path / "2014" / "Plane")
    write_scene_2014(tmp_path / "2014" / "Other")
    assert detect_layout(tmp_path) == "middlebury"
    opened = open_layout(tmp_path, "auto", LayoutOptions(splits=("2014/Plane",)))
    assert opened.detected and [f.id for f in opened.frames] == ["2014/Plane"]
    with pytest.raises(InputError, match="no Middlebury scene 'nosuch'.*2014/Other"):
        open_layout(tmp_path, "middlebury", LayoutOptions(splits=("nosuch",)))


def test_a_broken_calib_txt_skips_its_scene_alone_naming_the_file_and_key(tmp_path) -> None:
    write_scene_2014(tmp_path / "Good")
    write_scene_2014(tmp_path / "Bad")
    (tmp_path / "Bad" / "calib.txt").write_text("cam0=[100 0 31.5; 0 100]\nbaseline=160\n")
    summary = _prepare(tmp_path, tmp_path / "out")
    assert summary["written"] == 1
    skipped, = summary["skipped"]
    assert skipped["id"] == "Bad" and str(tmp_path / "Bad" / "calib.txt") in skipped["reason"] and "cam0" in skipped["reason"]
    assert "\n" not in skipped["reason"]


def test_calib_txt_reader_keys_units_and_errors(tmp_path) -> None:
    path = tmp_path / "calib.txt"
    path.write_text("cam0=[3997.684 0 1176.728; 0 3997.684 1011.728; 0 0 1]\ndoffs=131.111\nbaseline=193.001\nvmin=31\n")
    calib = read_middlebury_calib(path)
    assert calib.focal_px == pytest.approx(3997.684) and calib.baseline_m == pytest.approx(0.193001)
    assert calib.doffs_px == pytest.approx(131.111) and calib.disparity_scale is None and calib.K[0, 2] == pytest.approx(1176.728)
    for text, problem in (("baseline=abc\n", "'baseline' must be a number"), ("doffs=nan\n", "'doffs' must be finite"),
                          ("disp_scale=0\n", "'disp_scale' must be positive")):
        path.write_text(text)
        with pytest.raises(InputError, match=problem):
            read_middlebury_calib(path)


def test_shift_left_moves_by_sub_pixels() -> None:
    ramp = np.tile(np.arange(16, dtype=np.float32) * 10, (3, 1))
    np.testing.assert_allclose(shift_left(ramp, 2.5)[:, :10], ramp[:, :10] + 25, atol=1e-3)
