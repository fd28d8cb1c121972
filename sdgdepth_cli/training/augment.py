"""Training-time augmentation of one stereo frame, as the authors' KITTI training applies it.

Order: photometric jitter of both views, eraser patches on the right view, a random crop (biased
towards the borders by the reference's margins), one occlusion patch on the right crop. Maps are
never resampled, so sparse LiDAR hints and ground truth stay exact. Every random draw comes from
the ``numpy.random.Generator`` passed in, so a frame's augmentation is reproducible from its seed.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class AugmentConfig:
    """Ranges of the reference's sparse-data augmentor (brightness, contrast, saturation, hue)."""

    brightness: float = 0.3
    contrast: float = 0.3
    saturation: tuple[float, float] = (0.7, 1.3)
    hue: float = 0.3 / 3.14
    """Hue shift range as a fraction of the colour circle."""
    asymmetric_prob: float = 0.2
    """Probability of drawing each view's jitter separately rather than once for both."""
    eraser_prob: float = 0.5
    occlusion_prob: float = 0.5
    patch_size: tuple[int, int] = (50, 100)
    """Side of eraser and occlusion patches [px], drawn from ``[lo, hi)``."""
    crop_margin: tuple[int, int] = (20, 50)
    """(y, x) margins that make crops touching the bottom / the sides more likely."""


@dataclass
class Frame:
    """One training sample: ``left``/``right`` uint8 (H, W, 3) RGB, float32 (H, W) maps [px]."""

    left: np.ndarray
    right: np.ndarray
    hint: np.ndarray
    gt_disparity: np.ndarray


def jitter_colour(image: np.ndarray, brightness: float, contrast: float, saturation: float, hue: float) -> np.ndarray:
    """Brightness, contrast and saturation factors (1 = unchanged) and a hue shift (fraction of
    the circle) on a uint8 RGB image, in that order, each clipped to 0..255 like torchvision's."""
    x = np.clip(image.astype(np.float32) * brightness, 0, 255)
    grey = cv2.cvtColor(x.astype(np.uint8), cv2.COLOR_RGB2GRAY).astype(np.float32)
    x = np.clip(grey.mean() + contrast * (x - grey.mean()), 0, 255)
    grey = cv2.cvtColor(x.astype(np.uint8), cv2.COLOR_RGB2GRAY).astype(np.float32)[..., None]
    x = np.clip(grey + saturation * (x - grey), 0, 255).astype(np.uint8)
    if hue:
        hsv = cv2.cvtColor(x, cv2.COLOR_RGB2HSV)  # OpenCV's uint8 hue runs 0..179
        hsv[..., 0] = ((hsv[..., 0].astype(np.int32) + int(round(hue * 180))) % 180).astype(np.uint8)
        x = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)
    return x


def _draw_jitter(rng: np.random.Generator, cfg: AugmentConfig) -> tuple[float, float, float, float]:
    return (rng.uniform(1 - cfg.brightness, 1 + cfg.brightness), rng.uniform(1 - cfg.contrast, 1 + cfg.contrast),
            rng.uniform(*cfg.saturation), rng.uniform(-cfg.hue, cfg.hue))


def photometric(left: np.ndarray, right: np.ndarray, rng: np.random.Generator,
                cfg: AugmentConfig) -> tuple[np.ndarray, np.ndarray]:
    """Colour jitter of each view: the same draw for both, or one each (``asymmetric_prob``)."""
    first = _draw_jitter(rng, cfg)
    second = _draw_jitter(rng, cfg) if rng.random() < cfg.asymmetric_prob else first
    return jitter_colour(left, *first), jitter_colour(right, *second)


def mean_colour(image: np.ndarray) -> np.ndarray:
    """The mean RGB of ``image`` (3,)."""
    return image.reshape(-1, image.shape[-1]).mean(axis=0)


def erase(right: np.ndarray, rng: np.random.Generator, cfg: AugmentConfig) -> np.ndarray:
    """With ``eraser_prob``: 1 or 2 mean-colour patches anywhere on the right view (may overhang)."""
    right = right.copy()
    if rng.random() < cfg.eraser_prob:
        h, w = right.shape[:2]
        colour = mean_colour(right)  # of the view before any patch, as the reference
        for _ in range(rng.integers(1, 3)):
            y, x = int(rng.integers(0, h)), int(rng.integers(0, w))
            right[y:y + int(rng.integers(*cfg.patch_size)), x:x + int(rng.integers(*cfg.patch_size))] = colour
    return right


def occlude(right: np.ndarray, rng: np.random.Generator, cfg: AugmentConfig) -> np.ndarray:
    """With ``occlusion_prob``: one mean-colour patch fully inside the (cropped) right view."""
    right = right.copy()
    if rng.random() < cfg.occlusion_prob:
        h, w = right.shape[:2]
        ph = min(int(rng.integers(*cfg.patch_size)), h)
        pw = min(int(rng.integers(*cfg.patch_size)), w)
        y, x = int(rng.integers(0, h - ph + 1)), int(rng.integers(0, w - pw + 1))
        right[y:y + ph, x:x + pw] = mean_colour(right)
    return right


def crop_origin(height: int, width: int, crop: tuple[int, int], rng: np.random.Generator,
                margin: tuple[int, int]) -> tuple[int, int]:
    """Top-left corner of a ``crop`` (h, w) window; the margins let it stick to the bottom and sides."""
    ch, cw = crop
    if ch > height or cw > width:
        raise ValueError(f"crop {ch}x{cw} is larger than the frame {height}x{width}")
    y = int(rng.integers(0, height - ch + margin[0]))
    x = int(rng.integers(-margin[1], width - cw + margin[1]))
    return min(max(y, 0), height - ch), min(max(x, 0), width - cw)


def augment(frame: Frame, crop: tuple[int, int], rng: np.random.Generator, cfg: AugmentConfig = AugmentConfig()) -> Frame:
    """The full training augmentation of ``frame``, cropped to ``crop`` = (h, w)."""
    left, right = photometric(frame.left, frame.right, rng, cfg)
    right = erase(right, rng, cfg)
    y, x = crop_origin(*left.shape[:2], crop, rng, cfg.crop_margin)
    window = (slice(y, y + crop[0]), slice(x, x + crop[1]))
    right = occlude(np.ascontiguousarray(right[window]), rng, cfg)
    return Frame(np.ascontiguousarray(left[window]), right, np.ascontiguousarray(frame.hint[window]),
                 np.ascontiguousarray(frame.gt_disparity[window]))
