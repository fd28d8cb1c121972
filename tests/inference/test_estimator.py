"""The numpy API gives what infer writes for the same frame, checks its inputs, and refuses bad arrays in one line."""

from __future__ import annotations

import numpy as np
import pytest

from sdgdepth_cli.inference.estimator import DepthEstimator
from sdgdepth_cli.inference.frames import load_frame
from sdgdepth_cli.io.manifest import read_manifest
from sdgdepth_cli.io.maps import read_map
from tests.fixtures.cli import run_cli
from tests.fixtures.datasets import analytic_depth, sparse_from
from tests.fixtures.frames import write_ramp_frames
from tests.fixtures.scene import stereo_images


@pytest.fixture(scope="module")
def estimator():
    return DepthEstimator(device="cpu")


def _lidar_of(frame):
    hint = frame.hint_disparity
    return np.where(hint > 0, frame.entry.focal_baseline / np.where(hint > 0, hint, 1), 0).astype(np.float32)


@pytest.mark.parametrize("method", ["network", "lidar-linear"])
def test_a_frame_gives_what_infer_writes_for_it(tmp_path, method):
    manifest = write_ramp_frames(tmp_path / "data", [(40, 60)])
    result = run_cli("infer", manifest, "--out", tmp_path / "out", "--format", "exr", "--scale", "auto",
                     "--method", method, "--device", "cpu", "--save", "uncertainty")
    assert result.exit_code == 0, result.output
    frame = load_frame(read_manifest(manifest)[0])
    predicted = DepthEstimator(device="cpu", method=method).predict(
        frame.left, frame.right, _lidar_of(frame), frame.entry.focal_px, frame.entry.baseline_m)
    written = read_map(tmp_path / "out" / f"{frame.entry.id}.exr", "depth")
    np.testing.assert_allclose(predicted.depth, written, rtol=1e-4, atol=1e-4)
    assert predicted.depth.dtype == np.float32 and predicted.confidence.shape == written.shape
    written_sigma = read_map(tmp_path / "out" / "uncertainty" / f"{frame.entry.id}.exr", "depth")
    np.testing.assert_allclose(predicted.uncertainty, written_sigma, rtol=1e-3, atol=1e-4)


@pytest.mark.slow
def test_inputs_that_disagree_come_back_as_warnings(estimator):
    depth = analytic_depth()
    left, right = stereo_images(depth, 721.5 * 0.54)
    lidar = sparse_from(depth, 10)
    assert estimator.predict(left, right, lidar, 721.5, 0.54).warnings == []
    warned = estimator.predict(left, right, lidar * 3.9, 721.5, 0.54)  # a millimetre PNG read as metres x 256
    assert len(warned.warnings) == 1 and "read as metres x 256" in warned.warnings[0]


@pytest.mark.parametrize("change, message", [
    (lambda a: {**a, "left": a["left"].astype(np.float32)}, "left must be a uint8 RGB array (H, W, 3), got float32 (32, 48, 3)"),
    (lambda a: {**a, "right": a["right"][:, :-1]}, "right is (32, 47, 3), the left image (32, 48, 3)"),
    (lambda a: {**a, "lidar_depth_m": a["lidar_depth_m"][1:]}, "lidar_depth_m is (31, 48), the images (32, 48)"),
    (lambda a: {**a, "focal_px": float("nan")}, "focal_px must be a finite number, got nan"),
    (lambda a: {**a, "baseline_m": 540.0}, "baseline_m 540 m is outside the plausible range 0.001 to 10 m"),
])
def test_bad_arrays_and_numbers_are_refused_in_one_line(estimator, change, message):
    rng = np.random.default_rng(0)
    good = {"left": rng.integers(0, 256, (32, 48, 3), dtype=np.uint8),
            "right": rng.integers(0, 256, (32, 48, 3), dtype=np.uint8),
            "lidar_depth_m": np.full((32, 48), 5.0, np.float32), "focal_px": 100.0, "baseline_m": 0.5}
    with pytest.raises(ValueError) as err:
        estimator.predict(**change(good))
    assert str(err.value) == message


@pytest.mark.slow
def test_max_uncertainty_leaves_no_value_where_sigma_is_larger(estimator):
    depth = analytic_depth()
    left, right = stereo_images(depth, 721.5 * 0.54)
    lidar = sparse_from(depth, 10)
    full = estimator.predict(left, right, lidar, 721.5, 0.54)
    limit = float(np.median(full.uncertainty))
    masked = estimator.predict(left, right, lidar, 721.5, 0.54, max_uncertainty_m=limit)
    assert (masked.depth[full.uncertainty > limit] == 0).all()
    np.testing.assert_array_equal(masked.depth[full.uncertainty <= limit], full.depth[full.uncertainty <= limit])


@pytest.mark.parametrize("shape", [(0, 256, 3), (128, 0, 3)])
def test_empty_images_are_refused_naming_the_argument_and_its_shape(estimator, shape):
    empty = np.zeros(shape, np.uint8)
    with pytest.raises(ValueError) as err:
        estimator.predict(empty, empty, np.zeros(shape[:2], np.float32), 100.0, 0.5)
    assert str(err.value) == f"left has no pixels: {shape}"


@pytest.mark.parametrize("limit", [-1.0, 0.0, float("nan"), float("inf"), "1"])
def test_a_max_uncertainty_outside_zero_to_infinity_is_refused(estimator, limit):
    left = np.zeros((32, 48, 3), np.uint8)
    with pytest.raises(ValueError) as err:
        estimator.predict(left, left, np.full((32, 48), 5.0, np.float32), 100.0, 0.5, max_uncertainty_m=limit)
    assert str(err.value) == f"max_uncertainty_m must be a number of metres in (0, inf), got {limit!r}"


@pytest.mark.parametrize("arguments, message", [
    ({"weights": "nosuch.pt"}, "nosuch.pt: weights file not found"),
    ({"device": "tpu"}, "unknown device 'tpu' (use auto, cpu, cuda or cuda:N)"),
    ({"precision": "fp8"}, "precision must be one of fp32, tf32, bf16, fp16, got 'fp8'"),
    ({"preset": "huge"}, "no bundled weights for preset 'huge'"),
    ({"method": "nosuch"}, "unknown method 'nosuch'"),
    ({"method": "lidar-linear", "device": "tpu"}, "unknown device 'tpu'"),
    ({"method": "lidar-linear", "precision": "fp8"}, "precision must be one of"),
    ({"method": "lidar-linear", "weights": "model.pt"}, "method 'lidar-linear' takes no weights or preset"),
])
def test_every_argument_is_checked_at_construction_and_refused_as_value_error(arguments, message):
    with pytest.raises(ValueError) as err:
        DepthEstimator(**arguments)
    assert type(err.value) is ValueError and str(err.value).startswith(message)
