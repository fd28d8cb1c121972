"""benchmarks/eval_uncertainty.py's figures: a perfect ranking has no AUSE, a random one has."""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks import eval_uncertainty


def test_a_standard_deviation_that_ranks_like_the_error_has_no_ause():
    errors = np.random.default_rng(0).exponential(1.0, 10_000)
    perfect = eval_uncertainty.uncertainty_quality(errors, 2 * errors)
    assert perfect["ause"] == pytest.approx(0.0, abs=1e-9) and perfect["within_1_sigma"] == 1.0
    assert perfect["sparsification"][0] == pytest.approx(1.0) and perfect["rmse_drop_at_10_percent"] > 0.3


def test_a_random_standard_deviation_has_ause_and_no_drop():
    rng = np.random.default_rng(1)
    errors = rng.exponential(1.0, 10_000)
    random = eval_uncertainty.uncertainty_quality(errors, rng.random(10_000))
    assert random["ause"] > 0.2 and abs(random["rmse_drop_at_10_percent"]) < 0.05
    assert random["within_2_sigma"] >= random["within_1_sigma"]


def test_the_masking_shares_count_pixels_above_each_threshold():
    errors = np.ones(4)
    sigmas = np.array([1.0, 3.0, 6.0, 20.0])   # ground-truth pixels
    unknown = np.array([0.5, 30.0])            # pixels without ground truth
    masked = eval_uncertainty.uncertainty_quality(errors, sigmas, unknown)["masked"]
    assert masked["2"] == {"without_gt": 0.5, "ground_truth": 0.75}
    assert masked["10"] == {"without_gt": 0.5, "ground_truth": 0.25}


def test_the_mask_shares_the_rmse_of_what_it_keeps_and_masks_and_what_the_inputs_support(tmp_path):
    import cv2

    from sdgdepth_cli.io.manifest import ManifestEntry, write_manifest
    from sdgdepth_cli.io.maps import write_map

    gt = np.full((20, 40), 10.0, np.float32)
    gt[:5] = 0.0  # the sky
    hints = np.zeros((20, 40), np.float32)
    hints[10] = 5.0  # one line of hints on the wall, 10 m at 50 px m: it reaches 8 px, rows 2-18
    plain = np.full((20, 40), 10.0, np.float32)  # the sky filled with the wall's depth
    plain[12, 5] = 14.0  # a supported pixel with a wrong depth (3.6 px of disparity against 5)
    masked = plain.copy()
    masked[:5], masked[19], masked[12, 5] = 0.0, 0.0, 0.0  # the sky, the row out of reach, the wrong pixel
    grey = np.full((20, 40, 3), 128, np.uint8)  # no texture: no stereo evidence anywhere
    for name, image in (("l.png", grey), ("r.png", grey)):
        cv2.imwrite(str(tmp_path / name), image)
    write_map(tmp_path / "hints.exr", hints, "disparity")
    for folder, depth in (("gt", gt), ("plain", plain), ("masked", masked)):
        write_map(tmp_path / folder / "f.exr", depth, "depth")
    entry = ManifestEntry(id="f", left=str(tmp_path / "l.png"), right=str(tmp_path / "r.png"), hint_depth="h.png",
                          hint_disparity=str(tmp_path / "hints.exr"), focal_px=100.0, baseline_m=0.5, height=20,
                          width=40, gt_depth=str(tmp_path / "gt" / "f.exr"))
    write_manifest(tmp_path / "manifest.jsonl", [entry])
    quality = eval_uncertainty.mask_quality(tmp_path / "manifest.jsonl", tmp_path / "plain", tmp_path / "masked")
    assert quality["without_gt"] == 1.0 and quality["ground_truth"] == pytest.approx(41 / 600)
    assert quality["rmse_kept_mm"] == 0.0 and quality["rmse_masked_mm"] == pytest.approx(np.sqrt(16 / 41) * 1000)
    assert quality["unsupported"] == 1.0  # the sky and row 19
    assert quality["supported"] == pytest.approx(1 / 560) and quality["supported_masked_off"] == 1.0
    assert quality["ground_truth_unsupported"] == pytest.approx(40 / 600)  # row 19, out of reach
    assert quality["ground_truth_in_hint_rows"] == 0.0  # the hint rows are row 10 alone, none of it masked


def test_the_hint_rows_run_from_the_first_to_the_last_row_with_a_hint():
    hints = np.zeros((8, 5), np.float32)
    hints[2, 1], hints[5, 3] = 4.0, 3.0
    assert eval_uncertainty.in_hint_rows(hints).any(axis=1).tolist() == [False, False, True, True, True, True, False, False]
    assert eval_uncertainty.in_hint_rows(hints)[2:6].all()
    assert not eval_uncertainty.in_hint_rows(np.zeros((3, 3), np.float32)).any()


def test_the_ranking_in_the_hint_rows_reads_only_their_pixels():
    errors = np.array([1.0, 2.0, 3.0, 100.0])
    sigmas = np.array([4.0, 3.0, 2.0, 1.0])  # ranks backwards, worst on the pixel outside the rows
    in_rows = np.array([True, True, True, False])
    within = eval_uncertainty.ranking_in_hint_rows(errors, sigmas, in_rows)
    assert within["pixels"] == 3 and within["within_1_sigma"] == pytest.approx(2 / 3)
    assert eval_uncertainty.ranking_in_hint_rows(errors, sigmas, np.zeros(4, bool)) == {}


def test_the_semi_dense_share_counts_the_masked_ground_truth_of_each_frame(tmp_path, monkeypatch):
    from sdgdepth_cli.io.manifest import ManifestEntry, write_manifest
    from sdgdepth_cli.io.maps import write_map

    calls = []
    monkeypatch.setattr(eval_uncertainty, "sdgdepth", lambda *args: calls.append(args))
    gt = np.zeros((4, 5), np.float32)
    gt[2:] = 10.0  # semi-dense: the lower two rows, 10 pixels
    masked = np.full((4, 5), 10.0, np.float32)
    masked[3, :2] = 0.0  # two of them blanked
    write_map(tmp_path / "gt.exr", gt, "depth")
    write_map(tmp_path / "masked" / "f.exr", masked, "depth")
    entry = ManifestEntry(id="f", left="l.png", right="r.png", hint_depth="h.png", hint_disparity="h.exr",
                          focal_px=100.0, baseline_m=0.5, height=4, width=5, gt_depth=str(tmp_path / "gt.exr"))
    write_manifest(tmp_path / "manifest.jsonl", [entry])
    share = eval_uncertainty.semi_dense_masked(tmp_path / "manifest.jsonl", tmp_path / "masked", ["--format", "exr"])
    assert share == pytest.approx(2 / 10)
    assert calls and "--mask-unsupported" in calls[0] and "--format" in calls[0]


def test_a_semi_dense_set_without_ground_truth_is_an_error(tmp_path, monkeypatch):
    from sdgdepth_cli.io.manifest import ManifestEntry, write_manifest

    monkeypatch.setattr(eval_uncertainty, "sdgdepth", lambda *args: None)
    entry = ManifestEntry(id="f", left="l.png", right="r.png", hint_depth="h.png", hint_disparity="h.exr",
                          focal_px=100.0, baseline_m=0.5, height=4, width=5)
    write_manifest(tmp_path / "manifest.jsonl", [entry])
    with pytest.raises(eval_uncertainty.BenchmarkError, match="no ground truth"):
        eval_uncertainty.semi_dense_masked(tmp_path / "manifest.jsonl", tmp_path / "masked", [])


def test_a_missing_manifest_is_named_before_any_set_runs(tmp_path, monkeypatch):
    import argparse

    calls = []
    monkeypatch.setattr(eval_uncertainty, "sdgdepth", lambda *args: calls.append(args))
    (tmp_path / "held.jsonl").write_text("")
    options = argparse.Namespace(synthetic=tmp_path / "held.jsonl", semi_dense=tmp_path / "val.jsonl", work=tmp_path)
    with pytest.raises(eval_uncertainty.BenchmarkError, match=r"val.jsonl: no such manifest"):
        eval_uncertainty.measured(options)
    assert calls == []
