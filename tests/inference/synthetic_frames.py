"""Small generated stereo frames with a manifest, laid out as ``prepare`` writes them."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from sdgdepth_cli.io.maps import write_map
from sdgdepth_cli.manifest import ManifestEntry, write_manifest

FOCAL_PX = 200.0
BASELINE_M = 0.5


def write_frame(root: Path, frame_id: str, height: int, width: int, seed: int) -> ManifestEntry:
    """A textured left image, the right view shifted by a planar disparity, and 5 % hints."""
    rng = np.random.default_rng(seed)
    texture = cv2.resize(rng.uniform(0, 255, (height // 4 + 1, width // 4 + 1, 3)).astype(np.float32),
                         (width + 32, height), interpolation=cv2.INTER_LINEAR)
    rows = np.linspace(4.0, 12.0, height, dtype=np.float32)[:, None].repeat(width, 1)
    columns = np.arange(width, dtype=np.float32)[None].repeat(height, 0)
    left = texture[:, :width]
    right = cv2.remap(texture, columns + rows, np.arange(height, dtype=np.float32)[:, None].repeat(width, 1),
                      cv2.INTER_LINEAR)  # right(x) = left(x + d): a point at x in the left is at x - d
    hint = np.where(rng.random((height, width)) < 0.05, rows, 0).astype(np.float32)
    paths = {name: root / "frames" / name / f"{frame_id}.png" for name in ("left", "right", "hint_disparity", "hint_depth")}
    for path in paths.values():
        path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(paths["left"]), np.rint(left[..., ::-1]).astype(np.uint8))
    cv2.imwrite(str(paths["right"]), np.rint(right[..., ::-1]).astype(np.uint8))
    write_map(paths["hint_disparity"], hint, "disparity")
    write_map(paths["hint_depth"], np.where(hint > 0, FOCAL_PX * BASELINE_M / np.maximum(hint, 1e-6), 0), "depth")
    return ManifestEntry(id=frame_id, left=paths["left"], right=paths["right"],
                         hint_depth=paths["hint_depth"], hint_disparity=paths["hint_disparity"],
                         focal_px=FOCAL_PX, baseline_m=BASELINE_M, height=height, width=width)


def write_frames(root: Path, sizes: list[tuple[int, int]], prefix: str = "drive/") -> Path:
    """One frame per ``(height, width)`` in ``sizes``, ids ``<prefix>0000`` ...; returns the manifest."""
    entries = [write_frame(root, f"{prefix}{i:04d}", h, w, seed=i) for i, (h, w) in enumerate(sizes)]
    manifest = root / "manifest.jsonl"
    write_manifest(manifest, entries)
    return manifest
