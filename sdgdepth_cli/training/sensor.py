"""Sensor nuisances for training: what real cameras and depth sensors add to clean renderings.

Applied to a cropped training frame after the authors' augmentation (:mod:`.augment`), with
draws from the frame's own ``numpy.random.Generator``:

- hint pattern: with ``uniform_hint_prob`` the LiDAR scan is replaced by uniformly sampled
  ground-truth pixels, ``uniform_density`` of the image (the Virtual KITTI 2 / MS2 protocol);
- exposure, gamma and white balance drawn per view (two cameras never match exactly);
- vignetting (radial fall-off), Gaussian blur (focus, motion), sensor noise (shot + read);
- JPEG compression at a random quality;
- a small vertical mis-rectification of the right view (a few tenths of a pixel).

OpenCV does the blur, the JPEG round trip and the sub-pixel shift; numpy the rest.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from sdgdepth_cli.datasets.simulated_lidar import uniform_hints
from sdgdepth_cli.training.augment import Frame


@dataclass(frozen=True)
class SensorConfig:
    """Probabilities and ranges of the nuisances (each drawn per frame)."""

    uniform_hint_prob: float = 0.5
    uniform_density: tuple[float, float] = (0.01, 0.10)
    exposure: tuple[float, float] = (0.75, 1.3)
    gamma: tuple[float, float] = (0.8, 1.25)
    white_balance: float = 0.08
    """Per-channel gain drawn from 1 +- this, per view."""
    view_difference: float = 0.05
    """The right view's exposure differs from the left's by up to this factor."""
    vignetting: tuple[float, float] = (0.0, 0.35)
    """Brightness lost at the image corners."""
    blur_prob: float = 0.3
    blur_sigma: tuple[float, float] = (0.3, 1.2)
    noise_sigma: tuple[float, float] = (0.5, 4.0)
    """Read noise [grey levels]; shot noise adds sqrt(value) x a tenth of it."""
    jpeg_prob: float = 0.4
    jpeg_quality: tuple[int, int] = (35, 95)
    vertical_shift: float = 0.4
    """Right view moved up or down by up to this many pixels."""


def _camera_response(image: np.ndarray, rng: np.random.Generator, cfg: SensorConfig, exposure: float,
                     gamma: float, falloff: float) -> np.ndarray:
    """Exposure, white balance, vignetting and gamma of one view, on float 0..1 values."""
    h, w = image.shape[:2]
    gains = exposure * rng.uniform(1 - cfg.white_balance, 1 + cfg.white_balance, 3)
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
    radius2 = ((xs - w / 2) / (w / 2)) ** 2 + ((ys - h / 2) / (h / 2)) ** 2
    shading = 1 - falloff * radius2 / 2
    x = image.astype(np.float32) / 255 * gains[None, None, :] * shading[..., None]
    return np.clip(x, 0, 1) ** gamma


def _sensor_noise(x: np.ndarray, rng: np.random.Generator, cfg: SensorConfig) -> np.ndarray:
    sigma = rng.uniform(*cfg.noise_sigma)
    values = x * 255
    noisy = values + rng.normal(0, 1, x.shape) * (sigma + 0.1 * sigma * np.sqrt(values))
    return np.clip(noisy, 0, 255).astype(np.uint8)


def _jpeg(image: np.ndarray, quality: int) -> np.ndarray:
    ok, data = cv2.imencode(".jpg", cv2.cvtColor(image, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:  # pragma: no cover - encoding a valid uint8 image does not fail
        return image
    return cv2.cvtColor(cv2.imdecode(data, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)


def degrade_view(image: np.ndarray, rng: np.random.Generator, cfg: SensorConfig, exposure: float,
                 gamma: float, falloff: float, blur_sigma: float, jpeg_quality: int | None) -> np.ndarray:
    """One uint8 RGB view through the simulated camera: response, blur, noise, compression."""
    x = _camera_response(image, rng, cfg, exposure, gamma, falloff)
    if blur_sigma > 0:
        x = cv2.GaussianBlur(x, (0, 0), blur_sigma)
    out = _sensor_noise(x, rng, cfg)
    return _jpeg(out, jpeg_quality) if jpeg_quality is not None else out


def shift_vertically(image: np.ndarray, dy: float) -> np.ndarray:
    """``image`` moved down by ``dy`` px (sub-pixel, bilinear; edge rows replicated)."""
    matrix = np.float32([[1, 0, 0], [0, 1, dy]])
    return cv2.warpAffine(image, matrix, (image.shape[1], image.shape[0]), flags=cv2.INTER_LINEAR,
                          borderMode=cv2.BORDER_REPLICATE)


def sensor_nuisances(frame: Frame, rng: np.random.Generator, cfg: SensorConfig = SensorConfig()) -> Frame:
    """``frame`` as a real rig would have recorded it (see the module docstring)."""
    hint = frame.hint
    if rng.random() < cfg.uniform_hint_prob:
        hint = uniform_hints(frame.gt_disparity, rng.uniform(*cfg.uniform_density), rng)
    exposure, gamma = rng.uniform(*cfg.exposure), rng.uniform(*cfg.gamma)
    falloff = rng.uniform(*cfg.vignetting)
    blur = rng.uniform(*cfg.blur_sigma) if rng.random() < cfg.blur_prob else 0.0
    quality = int(rng.integers(*cfg.jpeg_quality)) if rng.random() < cfg.jpeg_prob else None
    left = degrade_view(frame.left, rng, cfg, exposure, gamma, falloff, blur, quality)
    right_exposure = exposure * rng.uniform(1 - cfg.view_difference, 1 + cfg.view_difference)
    right = degrade_view(frame.right, rng, cfg, right_exposure, gamma, falloff, blur, quality)
    right = shift_vertically(right, rng.uniform(-cfg.vertical_shift, cfg.vertical_shift))
    return Frame(left, right, hint, frame.gt_disparity)
