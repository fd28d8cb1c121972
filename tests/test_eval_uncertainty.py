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


def test_the_mask_shares_and_the_rmse_of_what_it_keeps_and_masks(tmp_path):
    from sdgdepth_cli.io.maps import write_map
    from sdgdepth_cli.manifest import ManifestEntry, write_manifest

    gt = np.array([[0.0, 10.0, 10.0, 10.0]], np.float32)  # one pixel without ground truth
    plain = np.array([[20.0, 11.0, 10.0, 14.0]], np.float32)
    masked = np.array([[0.0, 11.0, 10.0, 0.0]], np.float32)  # the sky and the worst pixel masked
    for folder, depth in (("gt", gt), ("plain", plain), ("masked", masked)):
        write_map(tmp_path / folder / "f.exr", depth, "depth")
    entry = ManifestEntry(id="f", left="l.png", right="r.png", hint_depth="h.png", hint_disparity="d.png",
                          focal_px=100.0, baseline_m=0.5, height=1, width=4, gt_depth=str(tmp_path / "gt" / "f.exr"))
    write_manifest(tmp_path / "manifest.jsonl", [entry])
    quality = eval_uncertainty.mask_quality(tmp_path / "manifest.jsonl", tmp_path / "plain", tmp_path / "masked")
    assert quality["without_gt"] == 1.0 and quality["ground_truth"] == pytest.approx(1 / 3)
    assert quality["rmse_kept_mm"] == pytest.approx(np.sqrt(0.5) * 1000) and quality["rmse_masked_mm"] == pytest.approx(4000)
