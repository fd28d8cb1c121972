"""The frame record every dataset layout yields, and the ways a frame's sparse hint is obtained.

A :class:`FrameRecord` only names files and knows how to load them; nothing is read until
``prepare`` asks, so that one broken frame is reported and skipped without stopping the others.
"""

from __future__ import annotations

import zlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import cv2
import numpy as np

from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.core.geometry import disparity_to_depth
from sdgdepth_cli.datasets.simulated_lidar import HINT_PATTERNS, simulated_hints
from sdgdepth_cli.io.calibration import StereoCalibration
from sdgdepth_cli.io.images import read_image
from sdgdepth_cli.io.lidar import lidar_depth_map, read_points
from sdgdepth_cli.io.maps import read_map

DepthEncoding = Literal["map", "vkitti2_cm"]
VKITTI2_NO_DEPTH_CM = 65535  # Virtual KITTI 2 stores sky / beyond range as 655.35 m


def read_vkitti2_depth(path: str | Path) -> np.ndarray:
    """Virtual KITTI 2 depth PNG (uint16 centimetres, 65535 = no value) as float32 metres."""
    codes = read_image(path, cv2.IMREAD_UNCHANGED, "PNG")
    if codes.ndim != 2 or codes.dtype != np.uint16:
        raise InputError(path, f"expected a single-channel 16-bit depth PNG in centimetres, got {codes.dtype} {codes.shape}")
    depth = codes.astype(np.float32) / np.float32(100)
    depth[codes == VKITTI2_NO_DEPTH_CM] = 0
    return depth


def check_shape(path: Path, values: np.ndarray, shape: tuple[int, int], what: str) -> np.ndarray:
    """``values`` if its ``(H, W)`` equals ``shape``, else an :class:`InputError` naming ``path``."""
    if values.shape[:2] != tuple(shape):
        h, w = values.shape[:2]
        raise InputError(path, f"{what} is {w}x{h} but the left image is {shape[1]}x{shape[0]}")
    return values


@dataclass(frozen=True)
class GroundTruth:
    """A dense or semi-dense ground-truth depth file; ``encoding='map'`` is any :func:`read_map` format."""

    path: Path
    encoding: DepthEncoding = "map"

    def read(self, shape: tuple[int, int]) -> np.ndarray:
        """Float32 ``(H, W)`` depth [m], 0 = no value; the size must match the left image."""
        depth = read_map(self.path, "depth") if self.encoding == "map" else read_vkitti2_depth(self.path)
        return check_shape(self.path, depth, shape, "ground truth")

    @property
    def readable_as_map(self) -> bool:
        """Whether the file already follows sdgdepth's map conventions (so it is referenced in place)."""
        return self.encoding == "map"


@dataclass(frozen=True)
class DisparityGroundTruth:
    """Ground truth stored as disparity, as Middlebury publishes it: a PFM (float, ``inf`` = unknown)
    or an 8/16-bit PNG/PGM whose values are the disparity times ``scale`` (0 = unknown).

    Depth [m] = ``focal_baseline`` / (disparity + ``doffs_px``), ``doffs_px`` being the difference
    of the two cameras' principal points (Middlebury 2014's ``doffs``).
    """

    path: Path
    scale: float
    focal_baseline: float
    doffs_px: float = 0.0

    def disparity(self, shape: tuple[int, int]) -> np.ndarray:
        """Float32 ``(H, W)`` disparity [px] as the file gives it, 0 = unknown."""
        if self.path.suffix.lower() == ".pfm":
            values = read_map(self.path, "disparity")
        else:
            values = read_image(self.path, cv2.IMREAD_UNCHANGED, "ground-truth disparity")
            if values.ndim == 3 and np.all(values == values[..., :1]):
                values = values[..., 0]  # a grey picture saved with three equal channels
            if values.ndim != 2 or values.dtype not in (np.uint8, np.uint16):
                raise InputError(self.path, f"expected a single-channel 8- or 16-bit disparity image, got "
                                            f"{values.dtype} with shape {values.shape}")
        check_shape(self.path, values, shape, "ground-truth disparity")
        return np.where(values > 0, values.astype(np.float32) / np.float32(self.scale), np.float32(0))

    def read(self, shape: tuple[int, int]) -> np.ndarray:
        """Float32 ``(H, W)`` depth [m], 0 = no value; the size must match the left image."""
        measured = self.disparity(shape)
        return disparity_to_depth(np.where(measured > 0, measured + np.float32(self.doffs_px), 0), self.focal_baseline)

    @property
    def readable_as_map(self) -> bool:
        """Never: the depth is computed from the disparity, so ``prepare`` writes it."""
        return False


@dataclass(frozen=True)
class DepthImageHint:
    """A sparse depth image already in the left camera (e.g. KITTI ``velodyne_raw`` PNGs)."""

    path: Path

    def depth(self, calibration: StereoCalibration, shape: tuple[int, int]) -> np.ndarray:
        return check_shape(self.path, read_map(self.path, "depth"), shape, "sparse depth")


@dataclass(frozen=True)
class PointCloudHint:
    """A raw LiDAR scan, projected with the calibration (see :mod:`sdgdepth_cli.io.lidar`)."""

    path: Path
    remove_see_through: bool = True

    def depth(self, calibration: StereoCalibration, shape: tuple[int, int]) -> np.ndarray:
        points = read_points(self.path)
        try:
            return lidar_depth_map(points, calibration, shape, remove_occluded=self.remove_see_through)
        except InputError as exc:
            raise InputError(self.path, f"cannot project: {exc}") from None


@dataclass(frozen=True)
class SampledHint:
    """Hints drawn from dense ground truth: ``density`` x H x W valid pixels, without replacement.

    ``sampler`` names one of :data:`HINT_SAMPLERS`: ``"per-frame"`` seeds the generator with
    ``(seed, crc32(frame_id))``, so a frame gets the same hints whatever the order, ``--limit`` or
    resumption of the run; ``"authors"`` is the SDG-Depth authors' draw
    (:func:`sample_hints_as_authors`, ``seed`` unused). ``pattern`` ``"lines"`` draws LiDAR-like
    scan lines instead (:mod:`~sdgdepth_cli.datasets.simulated_lidar`, per-frame seeding only).
    """

    gt: GroundTruth | DisparityGroundTruth
    density: float
    seed: int
    frame_id: str
    sampler: str = "per-frame"
    pattern: str = "uniform"

    def __post_init__(self) -> None:
        if self.sampler not in HINT_SAMPLERS:
            raise InputError(None, f"unknown hint sampling '{self.sampler}' (use {', '.join(HINT_SAMPLERS)})")
        if self.pattern not in HINT_PATTERNS:
            raise InputError(None, f"unknown hint pattern '{self.pattern}' (use {', '.join(HINT_PATTERNS)})")
        if self.pattern != "uniform" and self.sampler != "per-frame":
            raise InputError(None, f"the {self.sampler} hint sampling draws uniform hints only, not {self.pattern}")

    def depth(self, calibration: StereoCalibration, shape: tuple[int, int]) -> np.ndarray:
        truth = self.gt.read(shape)
        if self.pattern == "uniform":
            return HINT_SAMPLERS[self.sampler](self, truth)
        return simulated_hints(truth, self.pattern, self.density, np.random.default_rng(self.frame_seed))

    @property
    def frame_seed(self) -> tuple[int, int]:
        """The seed of this frame's draw: ``(seed, crc32(frame_id))``."""
        return self.seed, zlib.crc32(self.frame_id.encode())


AUTHORS_HINT_SEED = 1000
AUTHORS_MAX_DEPTH_M = 655.0
"""The authors' Virtual KITTI 2 reader counts depth in (0, 655) m as ground truth."""


def _check_density(density: float) -> None:
    if not 0 < density <= 1:
        raise ValueError(f"hint density must be in (0, 1], got {density}")


def _keep(flat: np.ndarray, chosen: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    out = np.zeros_like(flat, dtype=np.float32)
    out[chosen] = flat[chosen]
    return out.reshape(shape)


def sample_hints(depth: np.ndarray, density: float, seed: int | tuple[int, ...]) -> np.ndarray:
    """Keep ``round(density * H * W)`` randomly chosen valid pixels of ``depth`` (all if fewer are valid)."""
    _check_density(density)
    flat = depth.ravel()
    candidates = np.flatnonzero(flat > 0)
    count = min(int(round(density * flat.size)), candidates.size)
    return _keep(flat, np.random.default_rng(list(np.atleast_1d(seed))).choice(candidates, size=count, replace=False), depth.shape)


def sample_hints_as_authors(depth: np.ndarray, density: float) -> np.ndarray:
    """The authors' hint draw, pixel for pixel: numpy's legacy generator seeded with 1000 for every
    frame chooses ``int(H * W * density)`` of the pixels with depth in (0, 655) m (in row-major
    order) without replacement; all of them if fewer are valid (where the authors' code fails)."""
    _check_density(density)
    flat = depth.ravel()
    candidates = np.flatnonzero((flat > 0) & (flat < AUTHORS_MAX_DEPTH_M))
    count = min(int(flat.size * density), candidates.size)
    picked = np.random.RandomState(AUTHORS_HINT_SEED).choice(candidates.size, size=count, replace=False)
    return _keep(flat, candidates[picked], depth.shape)


HINT_SAMPLERS: dict[str, Callable[[SampledHint, np.ndarray], np.ndarray]] = {
    "per-frame": lambda hint, depth: sample_hints(depth, hint.density, hint.frame_seed),
    "authors": lambda hint, depth: sample_hints_as_authors(depth, hint.density),
}
"""How :class:`SampledHint` draws its pixels from a frame's ground-truth depth, by name."""


HintSource = DepthImageHint | PointCloudHint | SampledHint


def no_calibration() -> StereoCalibration:
    """Calibration loader of a frame marked ``unavailable`` (never called for such frames)."""
    raise InputError(None, "this frame has no calibration")


@dataclass(frozen=True)
class FrameRecord:
    """One stereo frame of any layout.

    Attributes:
        id: frame id, a relative POSIX path (``<drive>/<frame>``...), also the output file stem.
        left, right: rectified left/right colour images.
        hint: how to get the sparse depth hint of the left camera.
        calibration: loads the frame's calibration (raises :class:`InputError` naming the file).
        gt: optional ground-truth depth.
        right_crop: where the right image must be cut to match a cropped left image: returns the
            ``(x, y)`` top-left corner of a window of the left image's size; None = use as is.
        unavailable: why this frame cannot be prepared, when the layout already knows (a
            one-line reason naming the file); None for a normal frame.
        right_shift_px: the right image is moved this many pixels to the left (sub-pixel) so that
            disparity = focal x baseline / depth where the cameras' principal points differ
            (Middlebury's ``doffs``); 0 = used as is.
    """

    id: str
    left: Path
    right: Path
    hint: HintSource
    calibration: Callable[[], StereoCalibration]
    gt: GroundTruth | DisparityGroundTruth | None = None
    right_crop: Callable[[], tuple[int, int]] | None = None
    unavailable: str | None = None
    right_shift_px: float = 0.0
