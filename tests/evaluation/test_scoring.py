"""Pairing predictions with ground truth on disk, and parallel scoring's error reporting."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.evaluation.scoring import ScoreOptions, check_missing, index_maps, pair_folders, score_pairs
from sdgdepth_cli.io.maps import write_map


def _maps(folder: Path, names: list[str], shape=(6, 8), value=5.0) -> None:
    for name in names:
        write_map(folder / name, np.full(shape, value, np.float32))


def test_pairing_by_stem_counts_predictions_without_ground_truth(tmp_path):
    _maps(tmp_path / "gt", ["a.png", "b.png"])
    _maps(tmp_path / "pred", ["a.exr", "c.png"])
    (tmp_path / "pred" / "notes.txt").write_text("ignored")
    pairs, extra = pair_folders(tmp_path / "pred", tmp_path / "gt")
    assert [(p.id, p.pred.name if p.pred else None) for p in pairs] == [("a", "a.exr"), ("b", None)]
    assert extra == 1
    present, missing = check_missing(pairs, allow_missing=True)
    assert [p.id for p in present] == ["a"] and [p.id for p in missing] == ["b"]
    with pytest.raises(InputError, match="no prediction for frame 'b'"):
        check_missing(pairs, allow_missing=False)


def test_two_files_for_one_frame_are_ambiguous(tmp_path):
    _maps(tmp_path, ["a.png", "a.npy"])
    with pytest.raises(InputError, match="ambiguous"):
        index_maps(tmp_path)


def test_empty_ground_truth_folder_is_an_input_error(tmp_path):
    (tmp_path / "gt").mkdir()
    (tmp_path / "pred").mkdir()
    with pytest.raises(InputError, match="no ground-truth maps"):
        pair_folders(tmp_path / "pred", tmp_path / "gt")


def test_a_bad_frame_in_a_worker_process_is_reported_with_its_file(tmp_path):
    names = [f"{i:04d}.png" for i in range(8)]
    _maps(tmp_path / "gt", names)
    _maps(tmp_path / "pred", names)
    write_map(tmp_path / "pred" / names[5], np.ones((3, 3), np.float32))
    pairs, _ = pair_folders(tmp_path / "pred", tmp_path / "gt")
    with pytest.raises(InputError) as caught:
        score_pairs(pairs, ScoreOptions(), jobs=2)
    assert caught.value.source == str(tmp_path / "pred" / names[5]) and "differs" in caught.value.problem
    good = [p for p in pairs if p.id != "0005"]
    frames = score_pairs(good, ScoreOptions(), jobs=2)
    assert len(frames) == 7 and all(f.metrics["all"]["rmse"] == 0 for f in frames)


def test_the_png_and_exr_pair_infer_writes_is_scored_from_the_exr(tmp_path):
    depth = np.full((4, 5), 7.3, np.float32)
    for folder in ("pred", "pred/disparity"):
        write_map(tmp_path / folder / "a.png", depth)
        write_map(tmp_path / folder / "a.exr", depth)
    write_map(tmp_path / "gt" / "a.png", depth)
    pairs, _ = pair_folders(tmp_path / "pred", tmp_path / "gt")
    assert [(p.id, p.pred.name) for p in pairs] == [("a", "a.exr")]
    (tmp_path / "pred" / "a.npy").write_bytes(b"")
    with pytest.raises(InputError, match="ambiguous"):
        index_maps(tmp_path / "pred")


def test_a_prediction_that_is_its_own_ground_truth_is_refused(tmp_path):
    _maps(tmp_path, ["a.png"])
    with pytest.raises(InputError, match="a.png: is both the prediction and the ground truth of frame 'a'"):
        pair_folders(tmp_path, tmp_path)
