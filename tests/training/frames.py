"""Tiny generated stereo frames in a manifest, and a tiny network config, for training tests."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from sdgdepth_cli.io.images import write_rgb
from sdgdepth_cli.io.maps import write_map
from sdgdepth_cli.manifest import ManifestEntry, write_manifest
from sdgdepth_cli.model.config import ModelConfig, get_preset

TINY_PRESET = "tiny"
"""The name training tests record for :func:`tiny_config` (no preset of that name exists)."""
FOCAL_PX, BASELINE_M = 200.0, 0.5


def tiny_config() -> ModelConfig:
    """``lite`` narrowed further and with a 64 px disparity range: a training step in about a second."""
    return replace(get_preset("lite"), max_disparity=64, stem_channels=4, encoder_channels=(8, 8, 16, 16, 16),
                   gwc_channels=(4, 8, 8, 8, 8), num_groups=4, concat_channels=2, coarse_channels=(4, 4, 4),
                   refine_channels=(4, 4), unet_channels=4, unet_bottleneck_channels=4)


def write_frames(root: Path, count: int = 2, height: int = 128, width: int = 320, seed: int = 0) -> Path:
    """``count`` frames of a textured fronto-parallel plane (disparity 8..12 px), with every 4th row
    of ground truth as the LiDAR hint; returns the manifest path."""
    rng = np.random.default_rng(seed)
    entries = []
    for i in range(count):
        disparity = 8.0 + 4.0 * i / max(count - 1, 1)
        texture = rng.integers(0, 256, (height, width + 32, 3)).astype(np.uint8)
        shift = int(round(disparity))
        left, right = texture[:, :width], texture[:, shift:shift + width]  # x_left = x_right + shift
        depth = np.full((height, width), FOCAL_PX * BASELINE_M / shift, np.float32)
        hint_depth = np.zeros_like(depth)
        hint_depth[::4] = depth[::4]
        hint_disp = np.where(hint_depth > 0, FOCAL_PX * BASELINE_M / np.maximum(hint_depth, 1e-6), 0).astype(np.float32)
        names = {k: root / f"{k}/{i:04d}{ext}" for k, ext in
                 (("left", ".png"), ("right", ".png"), ("hint_depth", ".png"), ("hint_disparity", ".png"), ("gt_depth", ".png"))}
        for path in names.values():
            path.parent.mkdir(parents=True, exist_ok=True)
        write_rgb(names["left"], left)
        write_rgb(names["right"], right)
        write_map(names["hint_depth"], hint_depth, "depth")
        write_map(names["hint_disparity"], hint_disp, "disparity")
        write_map(names["gt_depth"], depth, "depth")
        entries.append(ManifestEntry(id=f"{i:04d}", focal_px=FOCAL_PX, baseline_m=BASELINE_M, height=height,
                                     width=width, **names))
    manifest = root / "manifest.jsonl"
    write_manifest(manifest, entries)
    return manifest
