"""Aloe (Middlebury 2006), the real photograph every real-data benchmark evaluates on: fetched from
Debian's ``opencv-doc`` package, its LiDAR simulated from the ground truth in two seeded patterns, and
written as a ``generic`` dataset folder. Evaluation only: nothing is fitted to it."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np

from benchmarks.common.debian_packages import PackageError, unpacked_package
from benchmarks.common.harness import BenchmarkError
from benchmarks.common.held_out import uniform_hint_depth
from sdgdepth_cli.datasets.simulated_lidar import scan_line_hints
from sdgdepth_cli.io.images import read_image
from sdgdepth_cli.io.maps import write_map

ALOE_FILES = ("aloeL.jpg", "aloeR.jpg", "aloeGT.png")


ALOE_PACKAGE = "opencv-doc"


ALOE_PACKAGE_FOLDER = "usr/share/doc/opencv-doc/examples/data"


ALOE_FOCAL_PX = 3740.0


ALOE_BASELINE_M = 0.160


FRAME_ID = "aloe"


PATTERNS = ("uniform", "scan-lines")


UNIFORM_DENSITY = 0.05


SCAN_LINES = 48


SCAN_DROPOUT = 0.10


HINT_SEED = 0


def fetch_aloe(cache: Path) -> Path:
    """The folder holding :data:`ALOE_FILES`: ``cache`` itself once they are there, else they are
    copied into it from Debian's ``opencv-doc`` package (fetched and unpacked under ``cache``)."""
    if all((cache / name).is_file() for name in ALOE_FILES):
        return cache
    try:
        data = unpacked_package(ALOE_PACKAGE, cache / "packages") / ALOE_PACKAGE_FOLDER
    except PackageError as exc:
        raise BenchmarkError(f"{exc} (pass --frames DIR with {', '.join(ALOE_FILES)})") from None
    for name in ALOE_FILES:
        if not (data / name).is_file():
            raise BenchmarkError(f"{data / name}: not in the {ALOE_PACKAGE} package")
        shutil.copyfile(data / name, cache / f".{name}.part")
        (cache / f".{name}.part").replace(cache / name)
    return cache


def ground_truth_depth(gt_png: Path) -> np.ndarray:
    """Aloe's ground truth as depth [m] ``(H, W)`` float32, 0 where the disparity is unknown."""
    disparity = read_image(gt_png, what="ground truth").astype(np.float32)
    if disparity.ndim == 3:
        disparity = disparity[..., 0]
    return np.where(disparity > 0, ALOE_FOCAL_PX * ALOE_BASELINE_M / np.maximum(disparity, 1e-6), 0).astype(np.float32)


def scan_line_hint_depth(gt_depth: np.ndarray, lines: int = SCAN_LINES, dropout: float = SCAN_DROPOUT,
                         seed: int = HINT_SEED) -> np.ndarray:
    """LiDAR-like hints (:func:`~sdgdepth_cli.datasets.simulated_lidar.scan_line_hints`): ``lines``
    bowed rows, ``dropout`` of their points lost, drawn from ``seed``."""
    return scan_line_hints(gt_depth, lines, np.random.default_rng([seed, 2000]), dropout)


def hint_depth(gt_depth: np.ndarray, pattern: str) -> np.ndarray:
    """The simulated LiDAR of ``pattern`` (one of :data:`PATTERNS`)."""
    if pattern == "uniform":
        return uniform_hint_depth(gt_depth, UNIFORM_DENSITY, HINT_SEED)
    if pattern == "scan-lines":
        return scan_line_hint_depth(gt_depth)
    raise BenchmarkError(f"unknown hint pattern {pattern!r} (known: {', '.join(PATTERNS)})")


def write_dataset(folder: Path, frames: Path, pattern: str) -> Path:
    """A ``generic`` dataset folder with the Aloe frame and the hints of ``pattern`` (EXR, exact)."""
    gt = ground_truth_depth(frames / ALOE_FILES[2])
    for sub, name in (("left", ALOE_FILES[0]), ("right", ALOE_FILES[1])):
        (folder / sub).mkdir(parents=True, exist_ok=True)
        shutil.copyfile(frames / name, folder / sub / f"{FRAME_ID}.jpg")
    for sub, depth in (("gt", gt), ("lidar", hint_depth(gt, pattern))):
        (folder / sub).mkdir(parents=True, exist_ok=True)
        write_map(folder / sub / f"{FRAME_ID}.exr", depth, "depth")
    calibration = {"fx": ALOE_FOCAL_PX, "baseline": ALOE_BASELINE_M}
    (folder / "calib.json").write_text(json.dumps(calibration) + "\n", encoding="utf-8")
    return folder
