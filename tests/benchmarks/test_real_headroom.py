"""benchmarks/eval_headroom.py: the per-pixel oracle and the photometric choice behind the real-photograph figures."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from benchmarks import eval_headroom
from benchmarks.common.harness import BenchmarkError
from sdgdepth_cli.io.maps import write_map
from sdgdepth_cli.methods.classical import METHODS
from tests.fixtures.frames import ramp_frame


def _grey(image: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(image, cv2.COLOR_RGB2GRAY).astype(np.float32)


def test_the_true_disparity_explains_the_right_image_best():
    frame = ramp_frame(64, 128, seed=1)
    left, right = _grey(frame.left), _grey(frame.right)
    truth = np.linspace(4.0, 12.0, 64, dtype=np.float32)[:, None].repeat(128, 1)
    inner = (slice(8, -8), slice(24, -24))
    right_cost = eval_headroom.zncc_cost(left, right, truth, 5)[inner]
    for wrong in (truth + 3, truth - 3):
        assert (right_cost < eval_headroom.zncc_cost(left, right, wrong, 5)[inner]).mean() > 0.9
    assert right_cost.mean() < 0.05


def test_the_oracle_takes_whichever_candidate_is_nearer_the_truth():
    truth = np.array([[5.0, 5.0, 0.0]])
    np.testing.assert_array_equal(eval_headroom.oracle(np.array([[4.0, 6.0, 1.0]]), np.array([[5.5, 8.0, 2.0]]), truth),
                                  [[5.5, 6.0, 1.0]])


def _work_folder(folder, truth: np.ndarray) -> None:
    """What eval_real.py leaves: Aloe's files (a textured stand-in) and each method's depth PNG."""
    frame = ramp_frame(*truth.shape, seed=2)
    (folder / "source").mkdir(parents=True)
    cv2.imwrite(str(folder / "source" / "aloeL.jpg"), frame.left)
    cv2.imwrite(str(folder / "source" / "aloeR.jpg"), frame.right)
    cv2.imwrite(str(folder / "source" / "aloeGT.png"), np.rint(3740 * 0.16 / truth).astype(np.uint8))
    rng = np.random.default_rng(0)
    for offset, method in enumerate(("network", *METHODS)):
        write_map(folder / "uniform" / method / "aloe.png", truth * (1 + 0.01 * offset) + rng.normal(0, 0.05, truth.shape))


def test_each_pattern_gets_the_target_the_oracles_and_the_photometric_rows(tmp_path):
    truth = np.full((48, 96), 3740 * 0.16 / 50)
    _work_folder(tmp_path, truth)
    rows = eval_headroom.headroom(tmp_path, "uniform")
    classical = {m: rows[m] for m in METHODS}
    assert rows["target"]["rmse"] == pytest.approx(0.9 * min(r["rmse"] for r in classical.values()))
    prior = rows["stereo-guided"]
    for method in ("network", *METHODS):
        if method != "stereo-guided":
            oracle = rows[f"oracle:{method}"]
            assert oracle["rmse"] <= min(prior["rmse"], rows[method]["rmse"]) + 1e-6
    assert {"photometric:5", "photometric:9+margin"} <= set(rows)
    assert 0 <= rows["photometric:5"]["moved_share"] <= 1
    assert 0 < rows["prior far off"]["pixel_share"] <= 1
    table = eval_headroom.markdown_table({"uniform": rows})
    assert "| uniform | oracle:sgbm |" in table and "of the squared error in" in table


def test_a_missing_method_names_its_file_and_eval_real(tmp_path):
    _work_folder(tmp_path, np.full((48, 96), 10.0))
    (tmp_path / "uniform" / "sgbm" / "aloe.png").unlink()
    with pytest.raises(BenchmarkError, match=r"sgbm/aloe.png: missing \(run python -m benchmarks.eval_real"):
        eval_headroom.headroom(tmp_path, "uniform")
