"""``sdgdepth infer`` on an image that decodes with a decoder warning: that frame fails, named; the others are written."""

from __future__ import annotations

import dataclasses
import json

import cv2
import numpy as np
import pytest

from sdgdepth_cli.cli.exit_codes import ExitCode
from sdgdepth_cli.io.manifest import read_manifest, write_manifest
from tests.fixtures.cli import run_module
from tests.fixtures.frames import write_ramp_frames


@pytest.mark.slow
def test_a_left_jpeg_corrupt_mid_file_fails_its_frame_naming_the_file(tmp_path):
    manifest = write_ramp_frames(tmp_path / "data", [(40, 60)] * 3)
    entries = read_manifest(manifest)
    noise = np.random.default_rng(0).integers(0, 256, (40, 60, 3), dtype=np.uint8)
    data = cv2.imencode(".jpg", noise)[1].tobytes()
    middle = len(data) // 2  # 40 bytes inverted mid-file; the end-of-image marker is kept
    corrupt = entries[1].left.with_suffix(".jpg")
    corrupt.write_bytes(data[:middle] + bytes(b ^ 0xFF for b in data[middle:middle + 40]) + data[middle + 40:])
    entries[1] = dataclasses.replace(entries[1], left=corrupt)
    write_manifest(manifest, entries)
    run = run_module("infer", manifest, "--out", tmp_path / "out", "--method", "lidar-linear", "--json", timeout=300)
    assert run.returncode == ExitCode.SOME_FAILED, run.stderr
    summary = json.loads(run.stdout.strip().splitlines()[-1])
    assert (summary["written"], summary["failed"]) == (2, 1), summary
    assert f"{corrupt}: the image decoder reports: Corrupt JPEG data" in summary["failures"][0]["reason"]
    leaked = [line for line in run.stderr.splitlines() if "Corrupt JPEG" in line and str(corrupt) not in line]
    assert leaked == [], run.stderr
