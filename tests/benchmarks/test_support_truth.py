"""benchmarks/common/support_truth.py: what the inputs support, from the ground truth."""

from __future__ import annotations

import numpy as np

from benchmarks.common.support_truth import hint_on_the_surface, supported_pixels
from tests.fixtures.frames import ramp_frame


def test_a_hint_supports_its_own_surface_in_reach_and_not_another():
    gt = np.full((30, 30), 10.0, np.float32)
    gt[:, 20:] = 30.0  # a farther wall from column 20
    hints = np.zeros((30, 30), np.float32)
    hints[15, 18] = 10.2  # on the near wall, 2 % off
    found = hint_on_the_surface(gt, hints, 5.0)
    assert found[15, 13:20].all() and found[10, 18] and not found[15, 20:].any()  # not the far wall beside it
    assert not found[15, 12] and not found[9, 18]  # beyond the reach


def test_stereo_supports_a_textured_surface_the_right_camera_sees():
    frame = ramp_frame(96, 160, seed=1)
    truth = 100.0 / np.linspace(4.0, 12.0, 96, dtype=np.float32)[:, None].repeat(160, 1)  # the ramp's depth, fb = 100
    supported = supported_pixels(truth, np.zeros((96, 160), np.float32), frame.left, frame.right, 100.0)
    assert supported[8:-8, 24:-8].mean() > 0.9 and not supported[:, :4].any()
