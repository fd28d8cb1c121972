"""Synthetic KITTI-like depth frames for benchmarks and cross-checks (no dataset needed).

Ground truth: a road plane seen from a camera 1.65 m high (depth grows towards the horizon)
with box-shaped obstacles, capped at 80 m, sampled sparsely (~15 % of pixels, lower 2/3 of the
image as in KITTI). Prediction: the dense scene with a few percent multiplicative noise, small
random holes and a few empty blocks, so the devkit's hole filling is exercised.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sdgdepth_cli.io.maps import write_map

FOCAL_PX = 721.5377
CAMERA_HEIGHT_M = 1.65


def dense_scene(rng: np.random.Generator, height: int = 375, width: int = 1242) -> np.ndarray:
    """Dense depth (metres) of a road plane with a few box obstacles, ``(H, W)`` float32."""
    horizon = height * 0.4
    rows = np.arange(height, dtype=np.float64)[:, None]
    depth = np.where(rows > horizon + 1, FOCAL_PX * CAMERA_HEIGHT_M / np.maximum(rows - horizon, 1e-3), 80.0)
    depth = np.broadcast_to(np.minimum(depth, 80.0), (height, width)).copy()
    for _ in range(int(rng.integers(3, 8))):
        z = rng.uniform(4.0, 60.0)
        w = int(min(width - 2, max(4, 1.8 * FOCAL_PX / z)))
        h = int(min(height - 2, max(4, 1.5 * FOCAL_PX / z)))
        bottom = int(min(height - 1, horizon + FOCAL_PX * CAMERA_HEIGHT_M / z))
        left = int(rng.integers(0, max(1, width - w)))
        block = depth[max(0, bottom - h) : bottom, left : left + w]
        np.minimum(block, z, out=block)
    return depth.astype(np.float32)


def sample_frame(rng: np.random.Generator, height: int = 375, width: int = 1242) -> tuple[np.ndarray, np.ndarray]:
    """``(prediction, sparse ground truth)`` depth maps in metres, 0 = no value."""
    scene = dense_scene(rng, height, width)
    keep = rng.random((height, width)) < 0.15 * 1.5
    keep[: height // 3] = False
    gt = np.where(keep, scene, 0).astype(np.float32)
    pred = scene * (1 + rng.normal(0, 0.03, scene.shape)).astype(np.float32)
    pred[rng.random((height, width)) < 0.02] = 0
    for _ in range(3):
        v, u = int(rng.integers(0, height - 20)), int(rng.integers(0, width - 40))
        pred[v : v + 20, u : u + 40] = 0
    return np.clip(pred, 0, None).astype(np.float32), gt


def write_frames(pred_dir: Path, gt_dir: Path, count: int, seed: int = 0, height: int = 375, width: int = 1242) -> None:
    """Write ``count`` frames as KITTI 16-bit PNGs ``0000000000.png`` ... into both folders."""
    rng = np.random.default_rng(seed)
    for index in range(count):
        pred, gt = sample_frame(rng, height, width)
        name = f"{index:010d}.png"
        write_map(pred_dir / name, pred)
        write_map(gt_dir / name, gt)


def synthetic_dataset(root: Path, frames: int, size: str | None = None) -> Path:
    """``frames`` synthetic driving frames (``sdgdepth synth``, KITTI raw layout, in ``root/raw``; its
    default size unless ``size``, ``"HxW"``), prepared into ``root/prepared``; their manifest."""
    from benchmarks.common.harness import sdgdepth
    from sdgdepth_cli.datasets.prepare import prepare_dataset

    sdgdepth("synth", str(root / "raw"), "-n", str(frames), *(["--size", size] if size else []))
    return prepare_dataset(root / "raw", root / "prepared").manifest

