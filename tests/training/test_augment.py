"""Augmentation: identity settings, crops that keep maps exact, patches on the right view only."""

from __future__ import annotations

import numpy as np
import pytest

from sdgdepth_cli.training.augment import (
    AugmentConfig,
    Frame,
    augment,
    crop_origin,
    jitter_colour,
    occlude,
    photometric,
)

NO_PATCHES = AugmentConfig(eraser_prob=0.0, occlusion_prob=0.0)


def _frame(h: int = 64, w: int = 96) -> Frame:
    rng = np.random.default_rng(1)
    image = rng.integers(0, 256, (h, w, 3)).astype(np.uint8)
    plane = np.arange(h * w, dtype=np.float32).reshape(h, w)
    return Frame(image, image.copy(), plane, plane + 0.5)


def test_identity_jitter_keeps_the_image():
    image = _frame().left
    assert np.array_equal(jitter_colour(image, 1.0, 1.0, 1.0, 0.0), image)


def test_brightness_scales_and_clips():
    image = np.full((2, 2, 3), 200, np.uint8)
    assert jitter_colour(image, 1.5, 1.0, 1.0, 0.0).max() == 255
    assert jitter_colour(image, 0.5, 1.0, 1.0, 0.0).max() == 100


def test_symmetric_jitter_treats_both_views_alike():
    image = _frame().left
    left, right = photometric(image, image.copy(), np.random.default_rng(3), AugmentConfig(asymmetric_prob=0.0))
    assert np.array_equal(left, right) and not np.array_equal(left, image)
    left, right = photometric(image, image.copy(), np.random.default_rng(3), AugmentConfig(asymmetric_prob=1.0))
    assert not np.array_equal(left, right)


def test_crop_origin_stays_inside_and_margins_reach_the_borders():
    rng = np.random.default_rng(0)
    origins = [crop_origin(100, 200, (64, 128), rng, (20, 50)) for _ in range(400)]
    ys, xs = zip(*origins)
    assert min(ys) == 0 and max(ys) == 36 and min(xs) == 0 and max(xs) == 72
    assert xs.count(0) > 20 and xs.count(72) > 20  # the x margin piles crops onto the sides
    with pytest.raises(ValueError, match="larger than the frame"):
        crop_origin(60, 200, (64, 128), rng, (20, 50))


def test_crop_keeps_maps_exact_and_aligned():
    frame = _frame()
    out = augment(frame, (32, 64), np.random.default_rng(5), NO_PATCHES)
    assert out.left.shape == (32, 64, 3) and out.hint.shape == (32, 64)
    y, x = divmod(int(out.hint[0, 0]), 96)
    assert np.array_equal(out.hint, frame.hint[y:y + 32, x:x + 64])
    assert np.array_equal(out.gt_disparity, frame.gt_disparity[y:y + 32, x:x + 64])


def test_augmentation_is_a_function_of_the_seed():
    a = augment(_frame(), (32, 64), np.random.default_rng(9))
    b = augment(_frame(), (32, 64), np.random.default_rng(9))
    c = augment(_frame(), (32, 64), np.random.default_rng(10))
    assert all(np.array_equal(getattr(a, k), getattr(b, k)) for k in ("left", "right", "hint"))
    assert not np.array_equal(a.right, c.right)


def test_occlusion_paints_one_mean_colour_patch_inside_the_right_view():
    image = _frame(120, 160).right
    out = occlude(image, np.random.default_rng(0), AugmentConfig(occlusion_prob=1.0))
    changed = np.any(out != image, axis=-1)
    rows, cols = np.nonzero(changed)
    assert 50 <= np.ptp(rows) + 1 < 100 and 50 <= np.ptp(cols) + 1 < 100
    patch = out[rows.min():rows.max() + 1, cols.min():cols.max() + 1]
    assert np.all(patch == patch[0, 0])
    assert np.abs(patch[0, 0].astype(float) - image.reshape(-1, 3).mean(0)).max() <= 1.0
    assert np.array_equal(occlude(image, np.random.default_rng(0), AugmentConfig(occlusion_prob=0.0)), image)


def test_left_view_is_never_occluded():
    frame = _frame()
    cfg = AugmentConfig(eraser_prob=1.0, occlusion_prob=1.0, brightness=0, contrast=0, saturation=(1, 1), hue=0)
    out = augment(frame, (64, 96), np.random.default_rng(2), cfg)
    assert np.array_equal(out.left, frame.left)
    assert not np.array_equal(out.right, frame.right)
