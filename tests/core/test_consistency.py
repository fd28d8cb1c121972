"""Input consistency checks: unit mistakes, swapped views and unrectified pairs are named; good frames pass."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from sdgdepth_cli.core.consistency import check_frame
from tests.fixtures.datasets import analytic_depth, sparse_from
from tests.fixtures.scene import stereo_images

FOCAL_BASELINE = 721.5 * 0.54


@pytest.fixture(scope="module")
def frame():
    """A textured stereo pair of the fixture scene and its hints' disparities (every 10th pixel)."""
    depth = analytic_depth()
    left, right = stereo_images(depth, FOCAL_BASELINE)
    hints = sparse_from(depth, 10)
    return left, right, np.where(hints > 0, FOCAL_BASELINE / np.maximum(hints, 1e-6), 0).astype(np.float32)


def _shifted_down(image: np.ndarray, rows: float) -> np.ndarray:
    return cv2.warpAffine(image, np.float32([[1, 0, 0], [0, 1, rows]]), image.shape[1::-1], borderMode=cv2.BORDER_REFLECT)


def test_a_consistent_frame_has_no_finding(frame):
    assert check_frame(*frame) == []


@pytest.mark.parametrize("factor, cause", [
    (1e-3, "LiDAR depth in millimetres where metres are expected"),
    (1e-2, "LiDAR depth in centimetres"),
    (0.256, "a depth PNG holding millimetres (the ROS / RealSense convention) read as metres x 256"),
    (1e3, "a baseline in millimetres where metres are expected"),
    (1e2, "a baseline in centimetres"),
    (3.0, "check the focal length, the baseline and the LiDAR's units"),
])
def test_hints_at_another_scale_than_stereo_name_the_likely_unit_mistake(frame, factor, cause):
    left, right, hints = frame
    findings = check_frame(left, right, hints * factor)
    assert [f.check for f in findings] == ["hint scale"]
    reported = float(findings[0].message.split("disparities are ")[1].split(" times")[0])
    assert reported == pytest.approx(factor, rel=0.1)
    assert cause in findings[0].message


def test_swapped_views_are_named_and_not_taken_for_a_scale_mistake(frame):
    left, right, hints = frame
    findings = check_frame(right, left, hints)
    assert [f.check for f in findings] == ["view order"]
    assert "the left and right images look swapped" in findings[0].message


def test_a_pair_that_is_not_rectified_is_named(frame):
    left, right, hints = frame
    findings = check_frame(left, _shifted_down(right, 4), hints)
    assert "rectification" in [f.check for f in findings]
    message = next(f.message for f in findings if f.check == "rectification")
    assert "apart vertically" in message and float(message.split(" px")[0].split()[-1]) > 3


def test_a_frame_too_plain_to_match_gives_no_finding():
    plain = np.full((120, 320, 3), 128, np.uint8)
    hints = np.zeros((120, 320), np.float32)
    hints[::10, ::10] = 40.0
    assert check_frame(plain, plain, hints) == []
    assert check_frame(plain, plain, hints * 1e-3) == []


@pytest.mark.parametrize("shape", [(1, 1), (1, 256), (128, 1), (16, 16), (24, 16), (15, 64), (16, 63)])
def test_frames_too_small_to_match_give_no_finding_and_no_error(shape):
    rng = np.random.default_rng(0)
    left = rng.integers(0, 255, (*shape, 3), dtype=np.uint8)
    hints = np.where(rng.random(shape) < 0.5, 10.0, 0.0).astype(np.float32)
    assert check_frame(left, np.roll(left, 2, axis=1), hints) == []


def test_the_sample_frames_have_no_finding(tmp_path):
    """The bundled KITTI-like frames are consistent: no check may cry wolf on them (the vertical
    offset once took mismatched features of close objects for a rectification error)."""
    from pathlib import Path

    from sdgdepth_cli.datasets.prepare import prepare_dataset
    from sdgdepth_cli.inference.frames import load_frame
    from sdgdepth_cli.io.manifest import read_manifest

    sample = Path(__file__).resolve().parents[2] / "sample_data" / "kitti"
    summary = prepare_dataset(sample, tmp_path / "prepared", "kitti-completion")
    assert summary.frame_warnings == []
    for entry in read_manifest(summary.manifest):
        frame = load_frame(entry)
        assert check_frame(frame.left, frame.right, frame.hint_disparity) == []
