"""Frame decoding, size checks, batching by size, and per-frame failures in the loader."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest

from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.inference.frames import BatchLoader, load_frame, plan_batches
from sdgdepth_cli.io.manifest import read_manifest
from tests.fixtures.frames import write_ramp_frames


def test_load_frame_decodes_images_and_hint(tmp_path):
    entry = read_manifest(write_ramp_frames(tmp_path, [(40, 60)]))[0]
    frame = load_frame(entry)
    assert frame.left.shape == (40, 60, 3) and frame.left.dtype == np.uint8
    assert frame.right.shape == (40, 60, 3)
    assert frame.hint_disparity.shape == (40, 60) and frame.hint_disparity.dtype == np.float32
    assert 0.02 < (frame.hint_disparity > 0).mean() < 0.08


def test_size_mismatch_names_the_file(tmp_path):
    entry = read_manifest(write_ramp_frames(tmp_path, [(40, 60)]))[0]
    cv2.imwrite(str(entry.right), np.zeros((40, 61, 3), np.uint8))
    with pytest.raises(InputError, match=r"right.*size 61x40 differs from the manifest's 60x40"):
        load_frame(entry)


def test_eight_bit_hint_and_bad_calibration_are_rejected(tmp_path):
    entry = read_manifest(write_ramp_frames(tmp_path, [(40, 60)]))[0]
    with pytest.raises(InputError, match="focal x baseline must be positive"):
        load_frame(dataclasses.replace(entry, baseline_m=0.0))
    cv2.imwrite(str(entry.hint_disparity), np.zeros((40, 60), np.uint8))
    with pytest.raises(InputError, match="16-bit PNG"):
        load_frame(entry)


def test_plan_batches_groups_equal_sizes_in_order(tmp_path):
    sizes = [(40, 60), (32, 48), (40, 60), (40, 60), (32, 48), (40, 60)]
    entries = read_manifest(write_ramp_frames(tmp_path, sizes))
    batches = plan_batches(entries, 3)
    assert [[e.id[-1] for e in b] for b in batches] == [["0", "2", "3"], ["5"], ["1", "4"]]
    assert all(len({(e.height, e.width) for e in b}) == 1 for b in batches)
    with pytest.raises(ValueError):
        plan_batches(entries, 0)


def test_loader_reports_a_corrupt_frame_and_keeps_the_others(tmp_path):
    entries = read_manifest(write_ramp_frames(tmp_path, [(40, 60)] * 3))
    entries[1].left.write_bytes(b"\x89PNG\r\n\x1a\n truncated")
    with BatchLoader(plan_batches(entries, 2), workers=2) as loader:
        loaded = list(loader)
    assert [[f.entry.id for f in b.frames] for b in loaded] == [["drive/0000"], ["drive/0002"]]
    failures = [f for b in loaded for f in b.failures]
    assert len(failures) == 1 and failures[0].id == "drive/0001"
    assert "truncated PNG" in failures[0].reason and str(entries[1].left) in failures[0].reason
