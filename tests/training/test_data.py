"""Datasets over a manifest: tensors, ground-truth disparity, and bad input."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.io.manifest import read_manifest, write_manifest
from sdgdepth_cli.io.maps import write_map
from sdgdepth_cli.training.augment import Frame
from sdgdepth_cli.training.data import (
    SampleDraws,
    TrainingFrames,
    ValidationFrames,
    disparity_from_depth,
    read_training_manifest,
)
from tests.fixtures.frames import BASELINE_M, FOCAL_PX


def test_disparity_from_depth_keeps_holes():
    depth = np.array([[0.0, 10.0], [50.0, 0.0]], np.float32)
    assert disparity_from_depth(depth, 100.0).tolist() == [[0.0, 10.0], [2.0, 0.0]]


def test_training_samples(manifest):
    frames = TrainingFrames(read_training_manifest(manifest), (128, 128), seed=0)
    sample = frames[1]
    assert sample["left"].shape == (3, 128, 128) and sample["left"].dtype == torch.float32
    assert sample["hint"].shape == sample["gt_disparity"].shape == (1, 128, 128)
    assert float(sample["focal_baseline"]) == pytest.approx(FOCAL_PX * BASELINE_M)
    valid = sample["gt_disparity"] > 0
    assert torch.allclose(sample["gt_disparity"][valid], torch.tensor(12.0), atol=0.01)
    frames.set_epoch(1)
    assert not torch.equal(frames[1]["left"], sample["left"])
    frames.set_epoch(0)
    assert torch.equal(frames[1]["left"], sample["left"])


def test_validation_samples_are_whole_frames(manifest):
    sample = ValidationFrames(read_training_manifest(manifest))[0]
    assert sample["left"].shape == (3, 128, 320) and sample["gt_depth"].shape == (1, 128, 320)


def test_frames_without_ground_truth_are_refused(manifest):
    entries = [replace(e, gt_depth=None) for e in read_manifest(manifest)]
    write_manifest(manifest, entries)
    with pytest.raises(InputError, match="without gt_depth"):
        read_training_manifest(manifest)


def test_empty_manifest_is_refused(tmp_path):
    (tmp_path / "manifest.jsonl").write_text("")
    with pytest.raises(InputError, match="no frames"):
        read_training_manifest(tmp_path / "manifest.jsonl")


def test_frames_smaller_than_the_crop_are_refused(manifest):
    entries = read_training_manifest(manifest)
    with pytest.raises(InputError, match=rf"is {entries[0].height}x{entries[0].width} \(height x width\), "
                                         r"smaller than the crop 256x512"):
        TrainingFrames(entries, (256, 512))


def test_map_of_another_size_names_the_file(manifest):
    entry = read_manifest(manifest)[0]
    write_map(entry.gt_depth, np.ones((64, 64), np.float32), "depth")
    with pytest.raises(InputError, match="differs from the left image") as err:
        TrainingFrames(read_training_manifest(manifest), (128, 128))[0]
    assert str(entry.gt_depth) in str(err.value)


def test_repeated_frames_give_distinct_samples_with_hints_redrawn_from_ground_truth(manifest):
    entries = read_training_manifest(manifest)
    frames = TrainingFrames(entries, (128, 128), seed=0, draws=SampleDraws(repeat=3, hint_patterns=("uniform", "lines")))
    assert len(frames) == 3 * len(entries)
    samples = [frames[i] for i in (0, len(entries), 2 * len(entries))]  # the same frame three times
    hints = [s["hint"] > 0 for s in samples]
    assert not torch.equal(hints[0], hints[1]) and not torch.equal(hints[1], hints[2])
    for sample, hint in zip(samples, hints):
        assert torch.equal(sample["hint"][hint], sample["gt_disparity"][hint]) and bool((sample["gt_disparity"][hint] > 0).all())
        assert 0.005 < float(hint.float().mean()) < 0.15  # 2-8 % of the pixels, roughly (lines are drawn by rows)
    manifest_hints = TrainingFrames(entries, (128, 128), seed=0)[0]["hint"] > 0
    assert not torch.equal(manifest_hints, hints[0])


def test_vertical_flip_turns_views_and_maps_together():
    rng = np.random.default_rng(0)
    left, right = rng.integers(0, 256, (2, 6, 8, 3), dtype=np.uint8)
    hint, gt = rng.random((2, 6, 8)).astype(np.float32)
    flips = [SampleDraws(vertical_flip=True).apply(Frame(left, right, hint, gt), np.random.default_rng(seed))
             for seed in range(8)]
    turned = [f for f in flips if not np.array_equal(f.left, left)]
    assert 0 < len(turned) < len(flips)
    for frame in turned:
        for part, original in zip((frame.left, frame.right, frame.hint, frame.gt_disparity), (left, right, hint, gt)):
            np.testing.assert_array_equal(part, original[::-1])


def test_redrawn_hints_refuse_self_supervision(manifest):
    with pytest.raises(ValueError, match="ground truth"):
        TrainingFrames(read_training_manifest(manifest, with_gt=False), (128, 128), hold_out=0.2,
                       draws=SampleDraws(hint_patterns=("uniform",)))
