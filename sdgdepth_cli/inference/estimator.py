"""Depth for one frame at a time, numpy in and numpy out: the API a ROS node or a notebook calls.

:class:`DepthEstimator` takes what a robot has at hand (two uint8 RGB images, LiDAR depth in
metres projected into the left image, the focal length and the baseline) and returns depth in
metres, as ``sdgdepth infer --scale auto`` computes it for the same frame: the network (or a
classical ``method``) run at the largest scale that fits the memory and keeps the hints inside
the network's disparity range, its maps brought back to the input's size, the frame's inputs
checked to agree (:mod:`sdgdepth_cli.core.consistency`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from numbers import Real
from pathlib import Path

import numpy as np

from sdgdepth_cli.core.consistency import check_frame
from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.core.geometry import depth_to_disparity
from sdgdepth_cli.inference.plan import ScaleRequest, plan_scales, usable_disparity
from sdgdepth_cli.inference.runner import memory_limit, network_inputs
from sdgdepth_cli.inference.scaling import restore_maps
from sdgdepth_cli.inference.support import finish_maps
from sdgdepth_cli.io.plausibility import BASELINE_RANGE_M, FOCAL_RANGE_PX, plausible
from sdgdepth_cli.runtime.precision import check_precision

OUTPUTS = ("depth", "confidence")


@dataclass(frozen=True)
class DepthPrediction:
    """One frame's result: ``(H, W)`` float32 arrays, and what its inputs disagree on."""

    depth: np.ndarray
    """Metres; every pixel has a value (but those masked by ``max_uncertainty_m``: 0)."""
    uncertainty: np.ndarray
    """The depth's standard deviation, metres (:mod:`~sdgdepth_cli.inference.uncertainty`)."""
    confidence: np.ndarray
    """0..1, how much the network trusts each pixel (a classical method: 1 where it gave a depth)."""
    scale: float
    """The scale the frame ran at (1: its own size)."""
    warnings: list[str] = field(default_factory=list)
    """One line per disagreement between the inputs (units, view order, rectification)."""


def _check_image(name: str, image: np.ndarray, shape: tuple[int, ...] | None = None) -> None:
    if not isinstance(image, np.ndarray) or image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        described = f"{image.dtype} {image.shape}" if isinstance(image, np.ndarray) else type(image).__name__
        raise ValueError(f"{name} must be a uint8 RGB array (H, W, 3), got {described}")
    if image.size == 0:
        raise ValueError(f"{name} has no pixels: {image.shape}")
    if shape is not None and image.shape != shape:
        raise ValueError(f"{name} is {image.shape}, the left image {shape}")


def _check_number(name: str, value: float, bounds: tuple[float, float], unit: str) -> float:
    """``value`` if it is a number within ``bounds``, as the manifest checks calibration; else ``ValueError``."""
    try:
        return plausible(value, name, unit, bounds, None)
    except InputError as exc:
        raise ValueError(exc.problem) from None


def _check_max_uncertainty(value: float | None) -> None:
    """``infer --max-uncertainty``'s range: None, or metres in (0, inf); else ``ValueError``."""
    if value is not None and not (isinstance(value, Real) and 0 < value < math.inf):
        raise ValueError(f"max_uncertainty_m must be a number of metres in (0, inf), got {value!r}")


class DepthEstimator:
    """Dense metric depth from one rectified stereo pair and its LiDAR depth, numpy arrays in and out.

    ``weights``: a checkpoint (the authors' ``.pth`` or ours) or None for the bundled default;
    ``method``: ``network`` or a classical method of ``sdgdepth infer --method`` (which takes no
    ``weights`` nor ``preset``); ``precision``: one of :data:`~sdgdepth_cli.runtime.precision.PRECISIONS`.
    Every argument is checked here: a bad one (a weights file that cannot be read, an unknown
    device) raises ``ValueError`` naming it.

    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> left = rng.integers(0, 256, (64, 128, 3), dtype=np.uint8)
    >>> right = np.roll(left, -8, axis=1)                     # everything 8 px away: 10 m here
    >>> lidar = np.zeros((64, 128), np.float32); lidar[::8, ::8] = 10.0
    >>> result = DepthEstimator(device="cpu").predict(left, right, lidar, focal_px=100.0, baseline_m=0.8)
    >>> result.depth.shape, result.depth.dtype, bool(abs(float(np.median(result.depth)) - 10.0) < 0.5)
    ((64, 128), dtype('float32'), True)
    """

    def __init__(self, weights: str | Path | None = None, preset: str | None = None, device: str = "auto",
                 method: str = "network", precision: str = "fp32") -> None:
        from sdgdepth_cli.methods.classical import BaselinePredictor
        from sdgdepth_cli.model import load_model
        from sdgdepth_cli.runtime.devices import resolve_device

        self.precision = check_precision(precision)
        try:
            resolve_device(device)  # before the weights are read, and for a classical method too
            if method == "network":
                self.model = load_model(weights, preset=preset, device=device, inference_only=True)
            else:
                self.model = BaselinePredictor(method)
        except InputError as exc:
            raise ValueError(str(exc)) from None
        if method != "network" and (weights is not None or preset is not None):
            raise ValueError(f"method {method!r} takes no weights or preset (they are the network's)")

    def predict(self, left: np.ndarray, right: np.ndarray, lidar_depth_m: np.ndarray, focal_px: float,
                baseline_m: float, scale: float | None = None, max_uncertainty_m: float | None = None,
                mask_unsupported: bool = False) -> DepthPrediction:
        """Depth for one frame: ``left``, ``right`` uint8 RGB ``(H, W, 3)``; ``lidar_depth_m``
        ``(H, W)`` metres in the left camera, 0 (or NaN) where there is no point; ``scale`` in
        (0, 1], or None for ``infer --scale auto``'s choice; ``max_uncertainty_m``: no value (0)
        where the depth's standard deviation exceeds it, as ``infer --max-uncertainty``;
        ``mask_unsupported``: no value where neither hints nor stereo support the depth, as ``infer
        --mask-unsupported``. Bad inputs (an empty image, ``max_uncertainty_m`` outside (0, inf))
        raise ``ValueError`` naming the argument."""
        _check_image("left", left)
        _check_image("right", right, left.shape)
        _check_max_uncertainty(max_uncertainty_m)
        lidar = np.asarray(lidar_depth_m, dtype=np.float32)
        if lidar.shape != left.shape[:2]:
            raise ValueError(f"lidar_depth_m is {lidar.shape}, the images {left.shape[:2]}")
        focal_baseline = (_check_number("focal_px", focal_px, FOCAL_RANGE_PX, "px")
                          * _check_number("baseline_m", baseline_m, BASELINE_RANGE_M, "m"))
        hint = depth_to_disparity(lidar, focal_baseline)  # NaN, 0: no point
        warnings = [finding.message for finding in check_frame(left, right, hint)]
        chosen = self._scale(left.shape[:2], hint, scale)
        maps = self._predict(left, right, hint, focal_baseline, chosen)
        searched = self._max_disparity()  # at the scale the network ran at; a classical method: None
        max_disparity = None if searched is None else usable_disparity(searched) / chosen
        finish_maps(maps, left, right, hint, focal_baseline, max_disparity, True, max_uncertainty_m, mask_unsupported)
        return DepthPrediction(maps["depth"], maps["uncertainty"], maps["confidence"], chosen, warnings)

    def _scale(self, size: tuple[int, int], hint: np.ndarray, scale: float | None) -> float:
        """``scale``, or as ``infer --scale auto`` picks it: fits the memory, keeps the hints in range."""
        request = ScaleRequest(scale)
        limit = memory_limit(self.model.device) if request.auto else None
        plan = plan_scales(request, [size], getattr(self.model, "preset", None), 1, limit, self._max_disparity())
        return plan.frame_scale(size, hint)[0]

    def _max_disparity(self) -> int | None:
        """The network's disparity range [px at the scale it runs at]; None for a classical method."""
        return getattr(getattr(self.model, "config", None), "max_disparity", None)

    def _predict(self, left: np.ndarray, right: np.ndarray, hint: np.ndarray, focal_baseline: float,
                 scale: float) -> dict[str, np.ndarray]:
        """The :data:`OUTPUTS` maps at the frame's own size, predicted at ``scale``."""
        inputs = network_inputs([left], [right], [hint], [focal_baseline], self.model.device, scale)
        out = self.model.predict(*inputs, precision=self.precision)
        return restore_maps({name: out[name][0].float().cpu().numpy() for name in OUTPUTS}, hint.shape)
