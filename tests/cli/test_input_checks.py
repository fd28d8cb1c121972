"""infer warns about frames whose inputs disagree, naming the frame and the likely cause; --strict fails them."""

from __future__ import annotations

import json
import shutil

import cv2
import numpy as np
import pytest

from tests.fixtures.cli import run_cli
from tests.fixtures.datasets import write_generic


def _millimetre_png(path):
    """Rewrite a KITTI depth PNG (metres x 256) as the ROS / RealSense convention has it: millimetres."""
    metres = cv2.imread(str(path), cv2.IMREAD_UNCHANGED).astype(np.float64) / 256
    cv2.imwrite(str(path), np.round(metres * 1000).astype(np.uint16))


def _swap_views(root):
    (root / "left").rename(root / "was_left")
    (root / "right").rename(root / "left")
    (root / "was_left").rename(root / "right")


@pytest.mark.parametrize("mistake, cause", [
    ("millimetres", "likely a depth PNG holding millimetres (the ROS / RealSense convention) read as metres x 256"),
    ("swapped", "the left and right images look swapped"),
])
def test_a_rig_mistake_is_a_warning_naming_the_frame_and_strict_fails_the_frame(tmp_path, mistake, cause):
    write_generic(tmp_path / "rig", kinds=("png",))
    shutil.copytree(tmp_path / "rig", tmp_path / "good")
    if mistake == "millimetres":
        _millimetre_png(tmp_path / "rig" / "lidar" / "frame_png.png")
    else:
        _swap_views(tmp_path / "rig")
    good = run_cli("infer", tmp_path / "good", "--out", tmp_path / "good_out", "--method", "lidar-nearest", "--json")
    assert good.exit_code == 0 and json.loads(good.stdout)["frame_warnings"] == []

    warned = run_cli("infer", tmp_path / "rig", "--out", tmp_path / "out", "--method", "lidar-nearest", "--json")
    assert warned.exit_code == 0, warned.output
    summary = json.loads(warned.stdout)
    assert summary["written"] == 1 and len(summary["frame_warnings"]) == 1
    assert summary["frame_warnings"][0]["id"] == "frame_png" and cause in summary["frame_warnings"][0]["message"]
    assert "warning: frame frame_png: inputs disagree: " in warned.stderr and cause in warned.stderr

    strict = run_cli("infer", tmp_path / "rig", "--out", tmp_path / "strict", "--method", "lidar-nearest", "--strict")
    assert strict.exit_code == 3, strict.output
    assert "frame frame_png failed: inputs disagree (--strict): " in strict.stderr and cause in strict.stderr
    assert not (tmp_path / "strict" / "frame_png.png").exists()
