"""benchmarks/eval_uncertainty.py's figures: a perfect ranking has no AUSE, a random one has."""

from __future__ import annotations

import numpy as np
import pytest

from tests.fixtures.scripts import benchmark_script


@pytest.fixture(scope="module")
def script():
    with benchmark_script("eval_uncertainty") as module:
        yield module


def test_a_standard_deviation_that_ranks_like_the_error_has_no_ause(script):
    errors = np.random.default_rng(0).exponential(1.0, 10_000)
    perfect = script.uncertainty_quality(errors, 2 * errors)
    assert perfect["ause"] == pytest.approx(0.0, abs=1e-9) and perfect["within_1_sigma"] == 1.0
    assert perfect["sparsification"][0] == pytest.approx(1.0) and perfect["rmse_drop_at_10_percent"] > 0.3


def test_a_random_standard_deviation_has_ause_and_no_drop(script):
    rng = np.random.default_rng(1)
    errors = rng.exponential(1.0, 10_000)
    random = script.uncertainty_quality(errors, rng.random(10_000))
    assert random["ause"] > 0.2 and abs(random["rmse_drop_at_10_percent"]) < 0.05
    assert random["within_2_sigma"] >= random["within_1_sigma"]


def test_the_masking_shares_count_pixels_above_each_threshold(script):
    errors = np.ones(4)
    sigmas = np.array([1.0, 3.0, 6.0, 20.0])   # ground-truth pixels
    unknown = np.array([0.5, 30.0])            # pixels without ground truth
    masked = script.uncertainty_quality(errors, sigmas, unknown)["masked"]
    assert masked["2"] == {"without_gt": 0.5, "ground_truth": 0.75}
    assert masked["10"] == {"without_gt": 0.5, "ground_truth": 0.25}
