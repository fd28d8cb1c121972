"""A calibration file edited in place is seen by the next read, in every layout that caches its
calibration: a long-lived process (a notebook, a service preparing folder after folder) must not
go on using the old values."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from sdgdepth_cli.datasets import open_layout
from tests.fixtures.datasets import (
    DATE,
    MS2_K,
    MS2_TEST_SEQUENCE,
    write_kitti_raw_drive,
    write_ms2,
    write_ms2_calib,
    write_val_selection_cropped,
    write_vkitti2,
)


def _dated_later(path: Path, before: os.stat_result) -> None:
    """Date ``path`` a second after ``before``, as a hand edit would be. An edit that keeps the
    size inside the file system's timestamp resolution is beyond any stat-based check."""
    os.utime(path, ns=(before.st_atime_ns, before.st_mtime_ns + 1_000_000_000))


def _edit_text(path: Path, old: str, new: str) -> None:
    before, text = path.stat(), path.read_text()
    assert old in text
    path.write_text(text.replace(old, new))
    _dated_later(path, before)


def _first_calibration(root: Path):
    return open_layout(root).frames[0].calibration


def test_kitti_raw_calibration_edit_is_seen(tmp_path):
    write_kitti_raw_drive(tmp_path, frames=1)
    calibration = _first_calibration(tmp_path)
    assert calibration().focal_px == pytest.approx(721.5377)
    _edit_text(tmp_path / DATE / "calib_cam_to_cam.txt", "P_rect_02: 7.215377e+02", "P_rect_02: 7.000000e+02")
    assert calibration().focal_px == pytest.approx(700.0)


def test_kitti_cropped_intrinsics_edit_is_seen(tmp_path):
    folder = write_val_selection_cropped(tmp_path, frames=1)
    calibration = _first_calibration(tmp_path)
    assert calibration().K[0, 0] == pytest.approx(721.5377)
    (intrinsics,) = (folder / "intrinsics").glob("*.txt")
    _edit_text(intrinsics, "7.215377e+02", "7.000000e+02")
    assert calibration().K[0, 0] == pytest.approx(700.0)


def test_vkitti2_calibration_edit_is_seen(tmp_path):
    write_vkitti2(tmp_path, scenes=(("Scene01", "clone"),), frames=1)
    calibration = _first_calibration(tmp_path)
    assert calibration().focal_px == pytest.approx(725.0087)
    _edit_text(tmp_path / "Scene01" / "clone" / "intrinsic.txt", "725.0087", "700.0087")
    assert calibration().focal_px == pytest.approx(700.0087)


def test_ms2_calibration_replaced_is_seen(tmp_path):
    write_ms2(tmp_path, {MS2_TEST_SEQUENCE: 1})
    calibration = _first_calibration(tmp_path)
    assert calibration().focal_px == pytest.approx(MS2_K[0, 0])
    path = tmp_path / "sync_data" / MS2_TEST_SEQUENCE / "calib.npy"
    before = path.stat()
    write_ms2_calib(path, K=np.array([[80.0, 0, 31.5], [0, 80.0, 23.5], [0, 0, 1]]))
    _dated_later(path, before)
    assert calibration().focal_px == pytest.approx(80.0)
