"""The MS2 layout: detection, frame records, the paper's splits, and ``prepare`` end to end."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from glob import glob
from pathlib import Path

import numpy as np
import pytest

from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.datasets import LAYOUTS, detect_layout, open_layout
from sdgdepth_cli.datasets.ms2 import val_indices
from sdgdepth_cli.datasets.options import LayoutOptions
from sdgdepth_cli.datasets.record import DepthImageHint
from sdgdepth_cli.io.manifest import read_manifest
from sdgdepth_cli.io.maps import read_map
from tests.fixtures.cli import run_cli
from tests.fixtures.datasets import (
    MS2_BASELINE_M,
    MS2_K,
    MS2_SHAPE,
    MS2_TEST_SEQUENCE,
    MS2_TRAIN_SEQUENCES,
    write_ms2,
    write_ms2_calib,
)

REPO_ROOT = Path(__file__).resolve().parents[2]
TRAIN_COUNTS = (7, 5, 4, 6)  # 22 images: the stride of 3 crosses the sequence boundaries
OTHER_SEQUENCE = "_2021-08-13-15-46-59"  # an MS2 sequence in no split of the paper


def _ids(root, *splits):
    return [f.id for f in open_layout(root, "ms2", LayoutOptions(splits=splits)).frames]


def _authors_left_list(root, sequences):
    """The sorted left-image paths per sequence, concatenated, as the authors build them."""
    return [path for seq in sequences for path in sorted(glob(f"{root}/sync_data/{seq}/rgb/img_left/*.png"))]


def _frame_id(path):
    parts = path.split("/")
    return f"{parts[-4]}/{parts[-1].removesuffix('.png')}"


@pytest.fixture(scope="module")
def listing_root(tmp_path_factory):
    """Empty left images only: the paper's sequences, with 620 test images (-> 310 -> 300)."""
    root = tmp_path_factory.mktemp("ms2_listing")
    write_ms2(root, {**dict(zip(MS2_TRAIN_SEQUENCES, TRAIN_COUNTS)), MS2_TEST_SEQUENCE: 620, OTHER_SEQUENCE: 3},
              content=False)
    return root


def test_detected_as_ms2_and_by_no_other_layout(listing_root, tmp_path):
    assert detect_layout(listing_root) == "ms2"
    assert [name for name, module in LAYOUTS.items() if module.detect(listing_root)] == ["ms2"]
    (tmp_path / "sync_data" / MS2_TEST_SEQUENCE / "rgb").mkdir(parents=True)  # no img_left: not MS2
    with pytest.raises(InputError, match="MS2 sync_data/<seq>/rgb/img_left"):
        detect_layout(tmp_path)


def test_train_is_every_third_image_of_the_concatenated_training_sequences(listing_root):
    expected = [_frame_id(p) for p in _authors_left_list(listing_root, MS2_TRAIN_SEQUENCES)[::3]]
    assert len(expected) == 8
    assert _ids(listing_root, "train") == expected
    # The stride runs across sequences: the second sequence starts at its 3rd image (7 = 2 x 3 + 1).
    assert f"{MS2_TRAIN_SEQUENCES[1]}/000002" in expected and f"{MS2_TRAIN_SEQUENCES[1]}/000000" not in expected


def test_test_is_every_second_image_of_the_test_sequence(listing_root):
    ids = _ids(listing_root, "test")
    assert len(ids) == 310
    assert ids == [f"{MS2_TEST_SEQUENCE}/{i:06d}" for i in range(0, 620, 2)]


def test_val_is_the_authors_seeded_300_of_the_test_frames(listing_root):
    lefts = _authors_left_list(listing_root, [MS2_TEST_SEQUENCE])[::2]
    state = np.random.get_state()
    np.random.seed(1000)
    keep = set(np.random.permutation(len(lefts))[:300])
    np.random.set_state(state)
    expected = [_frame_id(p) for index, p in enumerate(lefts) if index in keep]
    before = np.random.get_state()[1].copy()
    ids = _ids(listing_root, "val")
    np.testing.assert_array_equal(np.random.get_state()[1], before)  # global generator untouched
    assert len(ids) == 300 and ids == expected
    assert set(ids) < set(_ids(listing_root, "test"))


def test_val_size_follows_the_test_frame_count():
    assert val_indices(5) == [0, 1, 2, 3, 4]  # fewer than 300 test frames: all kept
    for count in (300, 310, 1000):
        kept = val_indices(count)
        assert len(kept) == 300 and kept == sorted(set(kept)) and kept[-1] < count


def test_sequence_names_all_and_unions(listing_root):
    assert _ids(listing_root, OTHER_SEQUENCE) == [f"{OTHER_SEQUENCE}/{i:06d}" for i in range(3)]
    everything = _ids(listing_root)
    assert everything == _ids(listing_root, "all") and len(everything) == 22 + 620 + 3
    assert everything == sorted(everything)
    assert _ids(listing_root, "test", "val") == _ids(listing_root, "test")  # deduplicated
    assert _ids(listing_root, "train", OTHER_SEQUENCE) == sorted(_ids(listing_root, "train") + _ids(listing_root, OTHER_SEQUENCE))


def test_unknown_split_and_missing_sequence_are_reported(listing_root, tmp_path):
    with pytest.raises(InputError, match="unknown split 'validation' for layout ms2 \\(use all, train"):
        _ids(listing_root, "validation")
    with pytest.raises(InputError, match="unknown split 'bogus'"):
        _ids(listing_root, "all", "bogus")
    write_ms2(tmp_path, {MS2_TRAIN_SEQUENCES[0]: 2}, content=False)
    with pytest.raises(InputError, match=f"{MS2_TRAIN_SEQUENCES[1]}: sequence not found \\(split 'train' needs it\\)"):
        _ids(tmp_path, "train")
    with pytest.raises(InputError, match=f"{MS2_TEST_SEQUENCE}: sequence not found \\(split 'val' needs it\\)"):
        _ids(tmp_path, "val")


@pytest.fixture(scope="module")
def content_root(tmp_path_factory):
    root = tmp_path_factory.mktemp("ms2")
    write_ms2(root, {MS2_TEST_SEQUENCE: 5, OTHER_SEQUENCE: 2})
    return root


def test_frame_records_name_the_dataset_files(content_root):
    frames = open_layout(content_root).frames
    assert [f.id for f in frames][:3] == [f"{OTHER_SEQUENCE}/000000", f"{OTHER_SEQUENCE}/000001", f"{MS2_TEST_SEQUENCE}/000000"]
    frame = frames[2]
    sync, proj = content_root / "sync_data" / MS2_TEST_SEQUENCE / "rgb", content_root / "proj_depth" / MS2_TEST_SEQUENCE / "rgb"
    assert frame.left == sync / "img_left" / "000000.png" and frame.right == sync / "img_right" / "000000.png"
    assert isinstance(frame.hint, DepthImageHint) and frame.hint.path == proj / "depth" / "000000.png"
    assert frame.gt.path == proj / "depth_filtered" / "000000.png" and frame.gt.encoding == "map"
    calibration = frame.calibration()
    assert calibration.focal_px == MS2_K[0, 0] and calibration.baseline_m == pytest.approx(MS2_BASELINE_M)


def test_each_sequence_reads_its_own_calibration(tmp_path):
    write_ms2(tmp_path, {MS2_TEST_SEQUENCE: 1, OTHER_SEQUENCE: 1})
    write_ms2_calib(tmp_path / "sync_data" / OTHER_SEQUENCE / "calib.npy", K=MS2_K * [[1.5], [1.5], [1]],
                    T_rgbR=np.array([[-250.0], [0], [0]]))
    by_id = {f.id.split("/")[0]: f.calibration() for f in open_layout(tmp_path).frames}
    assert (by_id[MS2_TEST_SEQUENCE].focal_px, by_id[MS2_TEST_SEQUENCE].baseline_m) == (64.0, pytest.approx(0.2997))
    assert (by_id[OTHER_SEQUENCE].focal_px, by_id[OTHER_SEQUENCE].baseline_m) == (96.0, pytest.approx(0.25))



def test_prepare_end_to_end_writes_metric_calibration(content_root, tmp_path):
    result = run_cli("prepare", content_root, "--layout", "ms2", "--split", "test", "--out", tmp_path / "out", "--json")
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    assert (summary["layout"], summary["layout_detected"], summary["written"]) == ("ms2", False, 3)
    entries = read_manifest(tmp_path / "out" / "manifest.jsonl")
    assert [e.id for e in entries] == [f"{MS2_TEST_SEQUENCE}/{i:06d}" for i in (0, 2, 4)]
    entry = entries[0]
    assert entry.focal_px == 64.0 and entry.baseline_m == pytest.approx(0.2997, rel=1e-9)
    assert (entry.height, entry.width) == MS2_SHAPE
    proj = content_root / "proj_depth" / MS2_TEST_SEQUENCE / "rgb"
    assert entry.gt_depth == proj / "depth_filtered" / "000000.png"  # referenced in place
    source = read_map(proj / "depth" / "000000.png", "depth")
    hint = read_map(entry.hint_depth, "depth")
    np.testing.assert_array_equal(hint, source)
    disparity = read_map(entry.hint_disparity, "disparity")
    assert np.array_equal(disparity > 0, source > 0)
    np.testing.assert_allclose(disparity[source > 0], 64.0 * 0.2997 / source[source > 0], atol=1 / 256)


def test_prepare_detects_ms2_and_takes_the_val_selection(tmp_path):
    write_ms2(tmp_path / "ms2", {MS2_TEST_SEQUENCE: 620})
    result = run_cli("prepare", tmp_path / "ms2", "--split", "val", "--limit", "4", "--out", tmp_path / "out", "--json")
    assert result.exit_code == 0, result.output
    assert json.loads(result.stdout)["layout_detected"] is True
    chosen = [index * 2 for index in val_indices(310)[:4]]
    assert [e.id for e in read_manifest(tmp_path / "out" / "manifest.jsonl")] == [f"{MS2_TEST_SEQUENCE}/{i:06d}" for i in chosen]


def test_a_missing_file_skips_only_its_frame(tmp_path):
    root = tmp_path / "ms2"
    write_ms2(root, {OTHER_SEQUENCE: 3})
    right = root / "sync_data" / OTHER_SEQUENCE / "rgb" / "img_right" / "000000.png"
    hint = root / "proj_depth" / OTHER_SEQUENCE / "rgb" / "depth" / "000001.png"
    right.unlink()
    hint.unlink()
    result = run_cli("prepare", root, "--out", tmp_path / "out", "--json")
    assert result.exit_code == 3
    summary = json.loads(result.stdout)
    assert summary["written"] == 1
    reasons = {s["id"]: s["reason"] for s in summary["skipped"]}
    assert reasons[f"{OTHER_SEQUENCE}/000000"].startswith(f"{right}: ")
    assert reasons[f"{OTHER_SEQUENCE}/000001"].startswith(f"{hint}: ")


def test_missing_calibration_skips_the_sequence_with_one_line_each(tmp_path):
    root = tmp_path / "ms2"
    write_ms2(root, {OTHER_SEQUENCE: 2})
    (root / "sync_data" / OTHER_SEQUENCE / "calib.npy").unlink()
    result = run_cli("prepare", root, "--out", tmp_path / "out", "--json")
    assert result.exit_code == 3
    skipped = json.loads(result.stdout)["skipped"]
    calib = root / "sync_data" / OTHER_SEQUENCE / "calib.npy"
    assert [s["reason"] for s in skipped] == [f"{calib}: file not found"] * 2


def test_malicious_calibration_is_refused_and_runs_nothing(tmp_path):
    root = tmp_path / "ms2"
    write_ms2(root, {OTHER_SEQUENCE: 1})
    marker = tmp_path / "pwned"

    class Payload:
        def __reduce__(self):
            return eval, (f"open({str(marker)!r}, 'w').write('x')",)

    calib = root / "sync_data" / OTHER_SEQUENCE / "calib.npy"
    np.save(calib, {"K_rgbL": MS2_K, "T_rgbR": Payload()})
    done = subprocess.run([sys.executable, "-m", "sdgdepth_cli", "prepare", str(root), "--out", str(tmp_path / "out")], check=False,
                          capture_output=True, text=True, cwd=REPO_ROOT, env={**os.environ, "OMP_NUM_THREADS": "1"},
                          timeout=120)
    assert done.returncode == 3, done.stderr
    assert f"{calib}: refused pickle global builtins.eval" in done.stdout.replace("\n", "")
    assert not marker.exists()
    # An unknown split stops before any frame: exit 1, one line.
    bad = run_cli("prepare", root, "--split", "val2", "--out", tmp_path / "out")
    assert bad.exit_code == 1 and bad.output.strip().count("\n") == 0 and "unknown split 'val2' for layout ms2" in bad.output


def test_prepare_infer_score_chain_of_the_paper(content_root, tmp_path):
    """docs/guide/reproduce.md, MS2, with the bundled weights in place of the authors' checkpoint."""
    prepared, depth = tmp_path / "prepared", tmp_path / "depth"
    steps = (
        ["prepare", content_root, "--out", prepared, "--split", "test", "--json"],
        ["infer", prepared / "manifest.jsonl", "--out", depth, "--device", "cpu", "--json"],
        ["score", depth, "--manifest", prepared / "manifest.jsonl", "--protocol", "paper", "--ranges", "0-20,20-100",
         "--json"],
    )
    outputs = []
    for step in steps:
        result = run_cli(*step)
        assert result.exit_code == 0, result.output
        outputs.append(json.loads(result.stdout))
    summary = outputs[-1]
    assert summary["protocol"] == "paper" and summary["frames"] == 3
    assert list(summary["metrics"]) == ["all", "0-20", "20-100"]
    assert all(np.isfinite(summary["metrics"]["all"][key]) for key in ("rmse", "mae", "irmse", "imae"))
