"""Depth <-> disparity for a rectified stereo pair: ``depth [m] = focal [px] x baseline [m] / disparity [px]``.

Both directions keep "no value" as 0: a 0, negative or non-finite input gives 0 out, so sparse
maps stay sparse and never gain infinities.
"""

from __future__ import annotations

import numpy as np


def _checked_focal_baseline(focal_baseline: float) -> float:
    value = float(focal_baseline)
    if not np.isfinite(value) or value <= 0:
        raise ValueError(f"focal x baseline must be a positive number of px*m, got {focal_baseline!r}")
    return value


def _reciprocal_scaled(values: np.ndarray, scale: float) -> np.ndarray:
    """``scale / values`` where values are finite and > 0, else 0; float32, same shape."""
    values = np.asarray(values, dtype=np.float32)
    valid = np.isfinite(values) & (values > 0)
    out = np.zeros(values.shape, dtype=np.float32)
    out[valid] = (scale / values[valid].astype(np.float64)).astype(np.float32)
    return out


def depth_to_disparity(depth: np.ndarray, focal_baseline: float) -> np.ndarray:
    """Disparity in pixels from depth in metres (any shape); 0 (no value) stays 0.

    ``focal_baseline`` is focal length [px] x baseline [m] of the rectified pair.
    """
    return _reciprocal_scaled(depth, _checked_focal_baseline(focal_baseline))


def disparity_to_depth(disparity: np.ndarray, focal_baseline: float) -> np.ndarray:
    """Depth in metres from disparity in pixels (any shape); 0 (no value) stays 0."""
    return _reciprocal_scaled(disparity, _checked_focal_baseline(focal_baseline))
