"""Report writers: the devkit's stats_depth.txt layout and error-image colours, CSV, Markdown."""

from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np

from sdgdepth_cli.evaluation.metrics import DepthRange, frame_metrics, summarise
from sdgdepth_cli.evaluation.reports import LOG_COLORS, error_image, per_frame_csv, report_names, stats_depth_text
from sdgdepth_cli.evaluation.scoring import FramePair, ScoreRun

DEVKIT_NAMES = ["mae", "rmse", "inverse mae", "inverse rmse", "log mae", "log rmse",
                "scale invariant log", "abs relative", "squared relative"]


def _run() -> ScoreRun:
    gt = np.array([[1.0, 2.0, 4.0]], dtype=np.float32)
    frames = [frame_metrics(np.full((1, 3), 2.0, np.float32), gt, ranges=[DepthRange(0, 3)]),
              frame_metrics(gt.copy(), gt, ranges=[DepthRange(0, 3)])]
    pairs = [FramePair("a", Path("gt/a.png"), Path("pred/a.png")), FramePair("b", Path("gt/b.png"), Path("pred/b.png"))]
    return ScoreRun(pairs, summarise(frames))


def test_stats_depth_txt_has_the_devkit_layout_names_order_and_units():
    lines = stats_depth_text(_run()).split("\n")[:-1]
    assert len(lines) == 27
    expected_prefixes = [f"{kind} {name}:" for name in DEVKIT_NAMES for kind in ("mean", "min ", "max ")]
    assert [line.split(": ")[0] + ":" for line in lines] == expected_prefixes
    assert all(line.endswith(" ") for line in lines)  # the devkit prints "%f \n"
    # metres, not mm: frame a has MAE 1 m, frame b 0 m
    assert lines[0] == "mean mae: 0.500000 " and lines[1] == "min  mae: 0.000000 " and lines[2] == "max  mae: 1.000000 "
    assert lines[6] == "mean inverse mae: 0.125000 "  # (0.25 + 0) / 2 in 1/m


def test_per_frame_csv_has_one_row_per_frame_and_range_columns():
    rows = list(csv.DictReader(io.StringIO(per_frame_csv(_run()))))
    assert [r["id"] for r in rows] == ["a", "b"]
    assert float(rows[0]["mae"]) == 1000.0 and float(rows[0]["mae[0-3]"]) == 500.0
    assert rows[0]["gt_pixels"] == "3" and rows[0]["gt_pixels[0-3]"] == "2"
    assert "epe" not in rows[0]  # no calibration, no disparity columns


def test_error_image_uses_the_log_colours_on_3x3_blocks():
    gt = np.zeros((5, 7), dtype=np.float32)
    pred = np.full((5, 7), 10.0, dtype=np.float32)
    gt[2, 2] = 10.0  # exact: normalised error 0 -> first colour
    gt[2, 3] = 5.0  # |10 - 5| = 5: min(5/3, 20*5/5) = 1.67 -> colour of [1, 2)
    expected = np.zeros((5, 7, 3), dtype=np.uint8)
    expected[1:4, 1] = LOG_COLORS[0][2]
    expected[1:4, 2:5] = LOG_COLORS[5][2]  # overlap: the later pixel (2, 3) wins, as in the devkit
    np.testing.assert_array_equal(error_image(pred, gt), expected)


def test_error_image_skips_the_one_pixel_border_like_the_devkit():
    gt = np.zeros((4, 4), dtype=np.float32)
    gt[0, 0] = gt[3, 3] = 5.0
    assert not error_image(np.full((4, 4), 5.0, np.float32), gt).any()


def test_report_names_are_distinct_readable_and_keep_safe_ids():
    ids = ["a b", "a_b", "drive/0005", "E", "e", "x" * 300, "x" * 301, "café"]
    names = report_names(ids)
    assert len({name.casefold() for name in names.values()}) == len(ids)
    assert names["a_b"] == "a_b" and names["drive/0005"] == "drive__0005" and names["café"] == "caf_"
    assert names["a b"].startswith("a_b~") and names["E"].startswith("E~") and names["e"].startswith("e~")
    assert all(len(name) < 120 for name in names.values())
    assert report_names(["a b"]) == {"a b": "a_b"}  # a hash only where names would meet
