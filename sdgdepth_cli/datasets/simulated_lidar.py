"""LiDAR simulated from dense ground truth: where a dataset has no LiDAR (Middlebury), or where
training draws a new hint pattern for every sample.

Two patterns, each drawn from a ``numpy.random.Generator`` so that a seed fixes it:

- ``uniform``: valid ground-truth pixels kept at random, a given share of the image (the Virtual
  KITTI 2 / MS2 protocol);
- ``lines``: LiDAR-like scan rows across the image, each bowed like a projected scan line (a
  parabola through the image centre) and slightly tilted, one point per column, some lost at
  random.

Unknown ground truth (0 or not finite) is never a hint. The maps are float32 ``(H, W)`` in the
unit of the input (depth [m] or disparity [px]), 0 = no hint.
"""

from __future__ import annotations

import numpy as np

HINT_PATTERNS = ("uniform", "lines")
"""The simulated patterns, by the name ``prepare --hints`` and ``train`` use."""
SCAN_DROPOUT = 0.10
"""The share of a scan line's points lost (absorbed, specular or out of range returns)."""


def _valid(truth: np.ndarray) -> np.ndarray:
    return np.isfinite(truth) & (truth > 0)


def uniform_hints(truth: np.ndarray, density: float, rng: np.random.Generator) -> np.ndarray:
    """Each valid pixel of ``truth`` kept with the probability that makes the hints ``density``
    of the image's pixels (all valid ones where fewer are valid)."""
    valid = _valid(truth)
    share = min(1.0, density * valid.size / max(int(valid.sum()), 1))
    keep = valid & (rng.random(truth.shape) < share)
    return np.where(keep, truth, 0).astype(np.float32)


def scan_line_hints(truth: np.ndarray, lines: int, rng: np.random.Generator,
                    dropout: float = SCAN_DROPOUT) -> np.ndarray:
    """``lines`` scan rows spread evenly over the height (each placed within a fifth of the spacing
    at random), bowed by 1-3 % of the height and tilted by up to 0.5 %, one point per column,
    ``dropout`` of them lost, kept where ``truth`` is valid."""
    height, width = truth.shape
    spacing = height / max(lines, 1)
    rows = (np.arange(lines) + 0.5) * spacing + rng.uniform(-0.2, 0.2, lines) * spacing
    bows = rng.uniform(0.01, 0.03, lines) * height
    tilts = rng.uniform(-0.005, 0.005, lines) * height
    u = (np.arange(width) - width / 2) / (width / 2)  # -1..1 across the image
    ys = np.rint(rows[:, None] + bows[:, None] * (u[None] ** 2 - 1) / 2 + tilts[:, None] * u[None]).astype(int)
    xs = np.broadcast_to(np.arange(width), ys.shape)
    keep = (ys >= 0) & (ys < height) & (rng.random(ys.shape) >= dropout)
    ys, xs = ys[keep], xs[keep]
    hints = np.zeros(truth.shape, np.float32)
    hints[ys, xs] = np.where(_valid(truth[ys, xs]), truth[ys, xs], 0)
    return hints


def lines_for_density(density: float, height: int, dropout: float = SCAN_DROPOUT) -> int:
    """The number of scan lines whose points are about ``density`` of an image ``height`` rows
    high (one point per column and line, ``dropout`` of them lost); at least one."""
    return max(1, int(round(density * height / (1 - dropout))))


def simulated_hints(truth: np.ndarray, pattern: str, density: float, rng: np.random.Generator) -> np.ndarray:
    """Hints of ``pattern`` (one of :data:`HINT_PATTERNS`) at about ``density`` of the pixels."""
    if pattern == "uniform":
        return uniform_hints(truth, density, rng)
    if pattern == "lines":
        return scan_line_hints(truth, lines_for_density(density, truth.shape[0]), rng)
    raise ValueError(f"unknown hint pattern {pattern!r} (known: {', '.join(HINT_PATTERNS)})")
