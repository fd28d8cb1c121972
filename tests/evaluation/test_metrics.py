"""KITTI devkit metrics: hand-computed examples for every metric and for the hole filling,
a loop-by-loop reference of the devkit's interpolation, and properties."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sdgdepth_cli.evaluation.hole_filling import fill_holes_like_devkit
from sdgdepth_cli.evaluation.metrics import (
    DepthRange,
    depth_metrics,
    frame_metrics,
    mean_over_frames,
    paper_mask,
    pixel_metrics,
    score_arrays,
)

LN2 = math.log(2.0)


def devkit_interpolation_reference(pred: np.ndarray) -> np.ndarray:
    """Plain loops following the devkit's description (invalid marker -1), the test oracle."""
    d = np.where(pred > 0, pred, -1.0).astype(np.float64)
    h, w = d.shape
    for v in range(h):
        count = 0
        for u in range(w):
            if d[v, u] >= 0:
                if count >= 1:
                    u1, u2 = u - count, u - 1
                    if u1 > 0 and u2 < w - 1:
                        d[v, u1 : u2 + 1] = min(d[v, u1 - 1], d[v, u2 + 1])
                count = 0
            else:
                count += 1
        valid = np.flatnonzero(d[v] >= 0)
        if valid.size:
            d[v, : valid[0]] = d[v, valid[0]]
            d[v, valid[-1] + 1 :] = d[v, valid[-1]]
    for u in range(w):
        valid = np.flatnonzero(d[:, u] >= 0)
        if valid.size:
            d[: valid[0], u] = d[valid[0], u]
            d[valid[-1] + 1 :, u] = d[valid[-1], u]
    return d


# ---------------------------------------------------------------- hole filling


def test_row_gap_takes_smaller_neighbour_and_ends_are_extrapolated():
    pred = np.array([[3, 0, 0, 5, 0, 2, 0], [0, 0, 4, 0, 1, 0, 0]], dtype=np.float32)
    expected = np.array([[3, 3, 3, 5, 2, 2, 2], [4, 4, 4, 1, 1, 1, 1]], dtype=np.float32)
    np.testing.assert_array_equal(fill_holes_like_devkit(pred), expected)


def test_empty_rows_at_top_and_bottom_copy_the_nearest_filled_row():
    pred = np.array([[0, 0, 0], [0, 7, 0], [2, 0, 9], [0, 0, 0]], dtype=np.float32)
    expected = np.array([[7, 7, 7], [7, 7, 7], [2, 2, 9], [2, 2, 9]], dtype=np.float32)
    np.testing.assert_array_equal(fill_holes_like_devkit(pred), expected)


def test_empty_row_between_filled_rows_takes_the_smaller_of_its_neighbours():
    # The devkit leaves this row at -1 (undefined scores); we document and test our rule.
    pred = np.array([[1, 6], [0, 0], [4, 2]], dtype=np.float32)
    np.testing.assert_array_equal(fill_holes_like_devkit(pred)[1], [1, 2])


def test_all_empty_prediction_stays_empty_and_non_finite_counts_as_hole():
    assert not fill_holes_like_devkit(np.zeros((3, 4))).any()
    pred = np.array([[np.nan, 2.0, np.inf, -1.0, 5.0]], dtype=np.float32)
    np.testing.assert_array_equal(fill_holes_like_devkit(pred), [[2, 2, 2, 2, 5]])


@pytest.mark.parametrize("seed", range(6))
def test_matches_loop_reference_of_the_devkit(seed):
    rng = np.random.default_rng(seed)
    h, w = 17, 23
    density = [0.05, 0.3, 0.9][seed % 3]
    pred = np.where(rng.random((h, w)) < density, rng.uniform(0.5, 80, (h, w)), 0).astype(np.float32)
    pred[0, :] = 0  # empty first/last rows exercise the column extrapolation
    pred[-1, :] = 0
    rows_with_values = np.flatnonzero((pred > 0).any(axis=1))
    reference = devkit_interpolation_reference(pred)
    ours = fill_holes_like_devkit(pred)
    # compare wherever the devkit result is defined (interior empty rows stay -1 there)
    defined = reference >= 0
    assert defined[rows_with_values].all()
    np.testing.assert_array_equal(ours[defined], reference[defined].astype(np.float32))


# ---------------------------------------------------------------- metrics by hand

G3 = np.array([1.0, 2.0, 4.0])
P3 = np.array([2.0, 2.0, 2.0])


def test_depth_errors_by_hand():
    m = pixel_metrics(P3, G3)
    # |g - p| = 1, 0, 2 m
    assert m["mae"] == pytest.approx(1000.0)
    assert m["rmse"] == pytest.approx(math.sqrt(5 / 3) * 1000)
    # |1/g - 1/p| = 0.5, 0, 0.25 1/m
    assert m["imae"] == pytest.approx(250.0)
    assert m["irmse"] == pytest.approx(math.sqrt(0.3125 / 3) * 1000)
    # ln g - ln p = -ln2, 0, ln2
    assert m["log_mae"] == pytest.approx(2 * LN2 / 3)
    assert m["log_rmse"] == pytest.approx(LN2 * math.sqrt(2 / 3))
    assert m["silog"] == pytest.approx(LN2 * math.sqrt(2 / 3))  # mean log difference is 0
    assert m["abs_rel"] == pytest.approx((1 + 0 + 0.5) / 3)
    assert m["sq_rel"] == pytest.approx((1 + 0 + 0.25) / 3)  # devkit: (g - p)^2 / g^2
    assert math.isnan(m["epe"]) and math.isnan(m["d1"])


def test_scale_invariant_log_with_nonzero_mean_by_hand():
    m = pixel_metrics(np.array([1.0, 1.0]), np.array([1.0, math.e]))
    # d = 0, 1: sqrt(mean d^2 - (mean d)^2) = sqrt(0.5 - 0.25)
    assert m["silog"] == pytest.approx(0.5)
    assert m["log_rmse"] == pytest.approx(math.sqrt(0.5))


def test_delta_thresholds_by_hand():
    m = pixel_metrics(np.array([1.2, 1.5, 1.9, 3.0]), np.ones(4))
    assert (m["delta1"], m["delta2"], m["delta3"]) == pytest.approx((0.25, 0.5, 0.75))
    # the ratio is symmetric: under-estimating by the same factor counts the same
    assert pixel_metrics(np.array([1 / 1.2]), np.ones(1))["delta1"] == 1.0


def test_disparity_epe_and_d1_by_hand():
    # focal x baseline = 10: D_g = 10, 5, 2.5 px, D_p = 5, 5, 5 px; errors 5, 0, 2.5 px
    m = pixel_metrics(P3, G3, focal_baseline=10.0)
    assert m["epe"] == pytest.approx(2.5)
    assert m["d1"] == pytest.approx(100 / 3)  # only the 5 px error is > 3 px and > 5 %
    # 4 px off a 100 px disparity: above 3 px but below 5 % -> not an outlier
    near = pixel_metrics(np.array([10 / 96]), np.array([0.1]), focal_baseline=10.0)
    assert near["epe"] == pytest.approx(4.0) and near["d1"] == 0.0


def test_holes_are_filled_before_scoring_and_gt_zero_is_ignored():
    pred = np.array([[3, 0, 0, 5]], dtype=np.float32)  # the hole pixels become min(3, 5) = 3
    gt = np.array([[3, 4, 0, 5]], dtype=np.float32)  # one scored hole: |4 - 3| = 1 m
    m = depth_metrics(pred, gt)
    assert m["mae"] == pytest.approx(1000 / 3)
    assert m["rmse"] == pytest.approx(1000 / math.sqrt(3))


def test_min_and_max_depth_limit_the_ground_truth():
    pred = np.array([[2.0, 2.0, 2.0]], dtype=np.float32)
    gt = np.array([[1.0, 2.0, 4.0]], dtype=np.float32)
    assert depth_metrics(pred, gt, min_depth=1.5)["mae"] == pytest.approx(1000.0)  # pixels 2, 4
    assert depth_metrics(pred, gt, max_depth=2.0)["mae"] == pytest.approx(500.0)  # pixels 1, 2


def test_ranges_are_half_open_and_empty_ranges_are_nan():
    pred = np.full((1, 4), 10.0, dtype=np.float32)
    gt = np.array([[5.0, 20.0, 30.0, 0.0]], dtype=np.float32)
    score = frame_metrics(pred, gt, ranges=[DepthRange(0, 20), DepthRange(20, 100), DepthRange(100, 200)])
    assert score.pixels == {"all": 3, "0-20": 1, "20-100": 2, "100-200": 0}
    assert score.metrics["0-20"]["mae"] == pytest.approx(5000.0)
    assert score.metrics["20-100"]["mae"] == pytest.approx(15000.0)
    assert math.isnan(score.metrics["100-200"]["rmse"])
    # pooled RMSE per 5 m bin: 5 m -> bin 1, 20 m -> bin 4, 30 m -> bin 6
    assert np.flatnonzero(score.bin_count).tolist() == [1, 4, 6]


def test_mean_over_frames_is_a_plain_mean_skipping_undefined_frames():
    frames = [{"rmse": 1.0, "mae": math.nan}, {"rmse": 3.0, "mae": 2.0}]
    mean = mean_over_frames(frames)
    assert mean["rmse"] == 2.0 and mean["mae"] == 2.0 and math.isnan(mean["epe"])


def test_score_arrays_entry_point_averages_per_image():
    gt = np.array([[1.0, 2.0, 4.0]], dtype=np.float32)
    pairs = [(np.full((1, 3), 2.0, np.float32), gt), (gt.copy(), gt)]
    result = score_arrays(pairs, ranges=[DepthRange(0, 3)], focal_baselines=[10.0, None])
    assert result.mean["all"]["mae"] == pytest.approx(500.0)  # (1000 + 0) / 2
    assert result.mean["0-3"]["mae"] == pytest.approx(250.0)  # frame 1: (1 + 0) / 2 m
    assert result.mean["all"]["epe"] == pytest.approx(2.5)  # only frame 1 is calibrated
    assert result.rmse_by_depth[0][:2] == (0.0, 5.0) and result.rmse_by_depth[0][3] == 6


def test_shape_mismatch_and_empty_prediction_raise():
    with pytest.raises(ValueError, match="shape"):
        depth_metrics(np.ones((2, 3)), np.ones((3, 2)))
    with pytest.raises(ValueError, match="no valid pixel"):
        depth_metrics(np.zeros((2, 3)), np.ones((2, 3)))


def test_depth_range_parse():
    assert DepthRange.parse(" 0-20 ") == DepthRange(0, 20)
    assert DepthRange.parse("20-100").name == "20-100"
    for bad in ("20", "20-10", "a-b"):
        with pytest.raises(ValueError):
            DepthRange.parse(bad)


# ---------------------------------------------------------------- properties


@pytest.mark.parametrize("seed", range(5))
def test_perfect_prediction_scores_zero(seed):
    rng = np.random.default_rng(seed)
    gt = np.where(rng.random((30, 40)) < 0.2, rng.uniform(0.5, 90, (30, 40)), 0).astype(np.float32)
    m = depth_metrics(gt.copy(), gt, focal_baseline=387.0)  # holes get filled but are not scored
    for key in ("mae", "rmse", "imae", "irmse", "log_mae", "log_rmse", "silog", "abs_rel", "sq_rel", "epe", "d1"):
        assert m[key] == pytest.approx(0.0, abs=1e-9), key
    assert m["delta1"] == m["delta2"] == m["delta3"] == 1.0


@pytest.mark.parametrize("scale", [0.5, 1.7, 3.0])
def test_scaling_the_prediction_leaves_scale_invariant_log_unchanged(scale):
    rng = np.random.default_rng(11)
    gt = rng.uniform(1, 80, (25, 35)).astype(np.float32)
    pred = (gt * rng.uniform(0.8, 1.25, gt.shape)).astype(np.float64)
    base = depth_metrics(pred, gt)
    scaled = depth_metrics(pred * scale, gt)
    assert scaled["silog"] == pytest.approx(base["silog"], rel=1e-5)
    assert scaled["rmse"] != pytest.approx(base["rmse"], rel=1e-3)  # the others do change


def test_metrics_are_symmetric_under_swapping_for_log_errors():
    rng = np.random.default_rng(4)
    a, b = rng.uniform(1, 50, 100), rng.uniform(1, 50, 100)
    ab, ba = pixel_metrics(a, b), pixel_metrics(b, a)
    for key in ("mae", "rmse", "imae", "irmse", "log_mae", "log_rmse", "silog", "delta1"):
        assert ab[key] == pytest.approx(ba[key]), key


# ---------------------------------------------------------------- the authors' ("paper") protocol

FB = 100.0  # focal x baseline: GT disparity < 192 px <=> g > 0.5208 m; 100 m <=> 1 px
PAPER_GT = np.array([[0.0, 0.5, 0.6, 50.0, 99.0, 100.0, 150.0, 30.0]], dtype=np.float32)
PAPER_PRED = np.array([[5.0, 5.0, 5.0, 0.0, 5.0, 5.0, 5.0, 120.0]], dtype=np.float32)


def test_paper_mask_by_hand():
    # no GT | disparity 200 px | ok | no prediction | ok | not < 100 m | beyond 100 m | prediction beyond 100 m
    expected = [[False, False, True, False, True, False, False, False]]
    np.testing.assert_array_equal(paper_mask(PAPER_PRED, PAPER_GT, FB), expected)
    np.testing.assert_array_equal(paper_mask(PAPER_PRED, PAPER_GT, FB, min_depth=1.0)[0, [2, 4]], [False, True])
    np.testing.assert_array_equal(paper_mask(PAPER_PRED, PAPER_GT, FB, max_depth=50.0)[0, [2, 4]], [True, False])


def test_paper_protocol_scores_without_filling_and_needs_calibration():
    m = depth_metrics(PAPER_PRED, PAPER_GT, focal_baseline=FB, protocol="paper")
    assert m["mae"] == pytest.approx((4.4 + 94.0) / 2 * 1000, rel=1e-6)  # pixels 0.6 m and 99 m only
    score = frame_metrics(PAPER_PRED, PAPER_GT, focal_baseline=FB, protocol="paper", ranges=[DepthRange(0, 20)])
    assert score.pixels == {"all": 2, "0-20": 1}
    assert math.isnan(depth_metrics(np.zeros((1, 8)), PAPER_GT, focal_baseline=FB, protocol="paper")["mae"])
    with pytest.raises(ValueError, match="calibration"):
        depth_metrics(PAPER_PRED, PAPER_GT, protocol="paper")


def test_paper_protocol_caps_predicted_disparity_at_192_px_for_inverse_metrics():
    pred, gt = np.array([[0.4]], np.float32), np.array([[1.0]], np.float32)  # predicted disparity 250 px
    assert depth_metrics(pred, gt, focal_baseline=FB, protocol="paper")["imae"] == pytest.approx(920.0, rel=1e-5)
    assert depth_metrics(pred, gt, focal_baseline=FB)["imae"] == pytest.approx(1500.0, rel=1e-5)


def test_a_frame_records_its_prediction_density_and_the_gt_pixels_filled():
    pred = np.array([[3, 0, 0, 5]], dtype=np.float32)
    gt = np.array([[3, 4, 0, 5]], dtype=np.float32)
    devkit = frame_metrics(pred, gt)
    assert devkit.density == 0.5 and devkit.filled == 1  # the 0 at a GT pixel is filled; the other has no GT
    held = frame_metrics(pred, gt, protocol="held")
    assert held.density == 0.5 and held.filled == 0 and held.pixels["all"] == 2
    assert held.metrics["all"]["mae"] == 0.0  # only the two pixels the prediction holds, both exact
    with pytest.raises(ValueError, match="prediction has no valid pixel$"):
        frame_metrics(np.zeros_like(pred), gt, protocol="held")
    with pytest.raises(ValueError, match=r"unknown protocol 'x' \(use devkit, paper, held\)"):
        frame_metrics(pred, gt, protocol="x")
