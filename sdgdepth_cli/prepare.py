"""Turn a dataset folder of any supported layout into sparse hints plus ``manifest.jsonl``.

Output (``out_dir``):
- ``hints/<id>_depth.png``: the sparse LiDAR hint of the left camera, depth PNG (metres x 256);
- ``hints/<id>_disparity.png``: the same pixels as disparity PNG (pixels x 256),
  ``focal_px * baseline_m / depth``;
- ``gt/<id>_depth.exr``: ground truth, written only when the dataset's own file does not follow
  sdgdepth's map conventions (Virtual KITTI 2 centimetres); otherwise referenced in place;
- ``images/<id>_right.png``: only for KITTI's cropped validation frames, the raw right image cut
  to the crop window; other images are referenced in place;
- ``manifest.jsonl`` (see :mod:`sdgdepth_cli.manifest`), merged with earlier runs' entries.

A hint pixel is kept only where both PNGs can hold it: depth <= 65535/256 m and disparity
<= 65535/256 px, so the depth and disparity hints always have the same valid pixels.

One bad frame (unreadable file, missing calibration, size mismatch...) is skipped and reported
with a one-line reason; the others are written. Frames already in the manifest with all their
output files present are not redone unless ``overwrite``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sdgdepth_cli.datasets import AUTO, open_layout
from sdgdepth_cli.datasets.options import LayoutOptions
from sdgdepth_cli.datasets.record import FrameRecord, check_shape
from sdgdepth_cli.errors import InputError
from sdgdepth_cli.geometry import depth_to_disparity
from sdgdepth_cli.io.images import read_rgb, write_rgb
from sdgdepth_cli.io.maps import PNG_SCALE, write_map
from sdgdepth_cli.manifest import MANIFEST_NAME, ManifestEntry, check_frame_id, frame_output_path, read_manifest, write_manifest

PNG_MAX_VALUE = 65535 / PNG_SCALE  # largest depth [m] / disparity [px] a KITTI PNG holds
MANIFEST_FLUSH_S = 10.0  # rewrite the manifest at least this often during a run

ProgressCallback = Callable[[int, int, str], None]


@dataclass(frozen=True)
class SkippedFrame:
    """A frame that could not be prepared, with the one-line reason (naming the file)."""

    id: str
    reason: str


@dataclass
class PrepareSummary:
    """What a :func:`prepare_dataset` run did."""

    layout: str
    layout_detected: bool
    manifest: Path
    frames: int = 0
    written: list[str] = field(default_factory=list)
    reused: list[str] = field(default_factory=list)
    skipped: list[SkippedFrame] = field(default_factory=list)
    hint_fractions: list[float] = field(default_factory=list)

    @property
    def hint_density(self) -> float | None:
        """Mean fraction of pixels with a hint over the frames written in this run (None if none)."""
        return float(np.mean(self.hint_fractions)) if self.hint_fractions else None

    def to_json(self) -> dict[str, object]:
        return {
            "layout": self.layout,
            "layout_detected": self.layout_detected,
            "manifest": str(self.manifest),
            "frames": self.frames,
            "written": len(self.written),
            "reused": len(self.reused),
            "skipped": [{"id": s.id, "reason": s.reason} for s in self.skipped],
            "hint_density": self.hint_density,
        }


def representable_hint(depth: np.ndarray, focal_baseline: float) -> np.ndarray:
    """``depth`` [m] with 0 where its depth or disparity would not fit a KITTI PNG."""
    low = focal_baseline / PNG_MAX_VALUE
    keep = (depth > 0) & (depth <= PNG_MAX_VALUE) & (depth >= low)
    return np.where(keep, depth, np.float32(0)).astype(np.float32)


def _crop(record: FrameRecord, right: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    x, y = record.right_crop()
    height, width = shape
    if y + height > right.shape[0] or x + width > right.shape[1]:
        raise InputError(
            record.right,
            f"crop window {width}x{height} at ({x}, {y}) does not fit this {right.shape[1]}x{right.shape[0]} image",
        )
    return right[y : y + height, x : x + width]


def _outputs(out_dir: Path, frame_id: str) -> dict[str, Path]:
    return {
        "hint_depth": frame_output_path(out_dir / "hints", frame_id, "_depth.png"),
        "hint_disparity": frame_output_path(out_dir / "hints", frame_id, "_disparity.png"),
        "gt_depth": frame_output_path(out_dir / "gt", frame_id, "_depth.exr"),
        "right": frame_output_path(out_dir / "images", frame_id, "_right.png"),
    }


def prepare_frame(record: FrameRecord, out_dir: Path) -> tuple[ManifestEntry, float]:
    """Write one frame's outputs; return its manifest entry and the fraction of pixels with a hint.

    Raises :class:`InputError` (one line, naming the file) when the frame cannot be prepared;
    nothing of this frame is then left under its final names except complete files.
    """
    if record.unavailable:
        raise InputError(None, record.unavailable)
    try:
        frame_id = check_frame_id(record.id)
    except InputError as exc:
        raise InputError(record.left, exc.problem) from None
    paths = _outputs(out_dir, frame_id)
    left = read_rgb(record.left)
    shape = left.shape[:2]
    right = read_rgb(record.right)
    calibration = record.calibration()
    right_path = record.right
    if record.right_crop is not None:
        right = _crop(record, right, shape)
        right_path = paths["right"]
    check_shape(record.right, right, shape, "right image")
    hint = representable_hint(record.hint.depth(calibration, shape), calibration.focal_baseline)
    gt_path = None
    if record.gt is not None:
        gt = record.gt.read(shape)
        gt_path = record.gt.path if record.gt.readable_as_map else paths["gt_depth"]
        if not record.gt.readable_as_map:
            write_map(gt_path, gt, "depth")
    if right_path != record.right:
        write_rgb(right_path, right)
    write_map(paths["hint_disparity"], depth_to_disparity(hint, calibration.focal_baseline), "disparity")
    write_map(paths["hint_depth"], hint, "depth")
    entry = ManifestEntry(
        id=frame_id,
        left=record.left,
        right=right_path,
        hint_depth=paths["hint_depth"],
        hint_disparity=paths["hint_disparity"],
        focal_px=calibration.focal_px,
        baseline_m=calibration.baseline_m,
        height=int(shape[0]),
        width=int(shape[1]),
        gt_depth=gt_path,
    )
    return entry, float(np.count_nonzero(hint)) / hint.size


def _is_complete(entry: ManifestEntry, out_dir: Path) -> bool:
    """Whether every file this run would have written for ``entry`` exists."""
    written = [entry.hint_depth, entry.hint_disparity, entry.right, entry.gt_depth]
    inside = [p for p in written if p is not None and Path(p).resolve().is_relative_to(out_dir.resolve())]
    return all(Path(p).is_file() for p in inside)


def prepare_dataset(
    source: str | Path,
    out_dir: str | Path,
    layout: str = AUTO,
    options: LayoutOptions | None = None,
    limit: int | None = None,
    overwrite: bool = False,
    progress: ProgressCallback | None = None,
) -> PrepareSummary:
    """Prepare every frame of ``source`` into ``out_dir`` (see the module docstring).

    ``limit`` takes the first N frames in id order (per layout). ``progress(done, total, id)``
    is called once before the first frame (``done = 0``) and after each frame.
    Raises :class:`InputError` when the folder is not a dataset or the existing manifest is broken.
    """
    out_dir = Path(out_dir)
    manifest_path = out_dir / MANIFEST_NAME
    opened = open_layout(source, layout, options)
    frames = opened.frames[:limit] if limit is not None else opened.frames
    entries = {e.id: e for e in read_manifest(manifest_path, allow_empty=True)} if manifest_path.is_file() else {}
    summary = PrepareSummary(opened.name, opened.detected, manifest_path, frames=len(frames))
    dirty = False
    last_flush = time.monotonic()

    def flush() -> None:
        write_manifest(manifest_path, [entries[key] for key in sorted(entries)])

    if progress:
        progress(0, len(frames), "")
    try:
        for done, record in enumerate(frames, start=1):
            previous = entries.get(record.id)
            if previous is not None and not overwrite and _is_complete(previous, out_dir):
                summary.reused.append(record.id)
            else:
                try:
                    entry, fraction = prepare_frame(record, out_dir)
                except InputError as exc:
                    summary.skipped.append(SkippedFrame(record.id, str(exc)))
                else:
                    entries[entry.id] = entry
                    summary.written.append(entry.id)
                    summary.hint_fractions.append(fraction)
                    dirty = True
            if dirty and time.monotonic() - last_flush > MANIFEST_FLUSH_S:
                flush()
                dirty, last_flush = False, time.monotonic()
            if progress:
                progress(done, len(frames), record.id)
    finally:
        if dirty or not manifest_path.is_file():
            flush()
    return summary
