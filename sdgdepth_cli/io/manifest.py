"""The frame manifest (``manifest.jsonl``) that ``prepare`` writes and ``infer``/``score``/``train`` read.

One JSON object per line::

    {"id": "2011_09_26_drive_0002_sync/0000000005", "left": "...", "right": "...",
     "hint_depth": "...", "hint_disparity": "...", "gt_depth": "..." (optional),
     "focal_px": 721.5377, "baseline_m": 0.5372, "height": 375, "width": 1242}

Paths are relative to the manifest's folder (absolute where outside it). Frame ids become output
file names, so they are restricted to relative POSIX paths without ``..``
(see :func:`sdgdepth_cli.io.output_paths.check_frame_id`).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, fields
from pathlib import Path

from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.io.atomic import write_text_atomic
from sdgdepth_cli.io.calibration import checked_transform
from sdgdepth_cli.io.files import read_text
from sdgdepth_cli.io.output_paths import check_frame_id
from sdgdepth_cli.io.plausibility import BASELINE_RANGE_M, FOCAL_RANGE_PX, plausible

MANIFEST_NAME = "manifest.jsonl"


@dataclass(frozen=True)
class ManifestEntry:
    """One prepared frame; paths are absolute in memory."""

    id: str
    left: Path
    right: Path
    hint_depth: Path
    hint_disparity: Path
    focal_px: float
    baseline_m: float
    height: int
    width: int
    gt_depth: Path | None = None
    principal_point: tuple[float, float] | None = None
    """``(cx, cy)`` [px] of the rectified left camera (pixel centres at whole numbers), None where
    the calibration gives the focal length alone; with ``focal_px`` it maps pixels to rays."""
    T_cam_lidar: tuple[tuple[float, ...], ...] | None = None
    """The 4x4 transform [m] from the LiDAR to the left camera, where the calibration has it (point
    clouds in the LiDAR's frame)."""

    @property
    def focal_baseline(self) -> float:
        """focal [px] x baseline [m]: depth = focal_baseline / disparity."""
        return self.focal_px * self.baseline_m


_PATH_FIELDS = ("left", "right", "hint_depth", "hint_disparity", "gt_depth")
_OPTIONAL = ("gt_depth", "principal_point", "T_cam_lidar")
_REQUIRED = tuple(f.name for f in fields(ManifestEntry) if f.name not in _OPTIONAL)


def _relative(path: Path, root: Path) -> str:
    try:
        return Path(path).resolve().relative_to(root.resolve()).as_posix()
    except ValueError:
        return str(Path(path).resolve())


def entry_to_json(entry: ManifestEntry, root: Path) -> dict[str, object]:
    """The manifest line for ``entry``, with paths relative to ``root`` where possible."""
    record: dict[str, object] = {}
    for field in fields(ManifestEntry):
        value = getattr(entry, field.name)
        if value is None and field.name in _OPTIONAL:
            continue
        if field.name in _PATH_FIELDS:
            value = _relative(value, root)
        elif field.name == "principal_point":
            value = list(value)
        elif field.name == "T_cam_lidar":
            value = [list(row) for row in value]
        record[field.name] = value
    return record


def write_manifest(path: str | os.PathLike[str], entries: list[ManifestEntry]) -> None:
    """Write ``entries`` as JSON lines, atomically."""
    path = Path(path)
    lines = [json.dumps(entry_to_json(e, path.parent)) for e in entries]
    write_text_atomic(path, "".join(line + "\n" for line in lines))


def _size(value: object, name: str, where: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise InputError(where, f"{name} must be a positive whole number of pixels, got {value!r}")
    return value


def _principal_point(value: object, where: str) -> tuple[float, float] | None:
    """``[cx, cy]`` as two finite numbers of pixels, or None when absent."""
    if value is None:
        return None
    if (not isinstance(value, list) or len(value) != 2
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value)):
        raise InputError(where, f"principal_point must be [cx, cy] in pixels, got {value!r}")
    return float(value[0]), float(value[1])


def _transform(value: object, where: str) -> tuple[tuple[float, ...], ...] | None:
    """``T_cam_lidar`` as a nested tuple of a valid 4x4 transform, or None when absent."""
    if value is None:
        return None
    if not isinstance(value, list) or any(isinstance(v, bool) for row in value if isinstance(row, list) for v in row):
        raise InputError(where, f"T_cam_lidar must be a 4x4 list of numbers, got {value!r}")
    return tuple(tuple(float(v) for v in row) for row in checked_transform(value, where))


def _entry(record: object, root: Path, where: str) -> ManifestEntry:
    """The entry of one parsed line; :class:`InputError` naming ``where`` for any bad field."""
    if not isinstance(record, dict):
        raise InputError(where, "expected a JSON object")
    missing = [name for name in _REQUIRED if name not in record]
    if missing:
        raise InputError(where, f"missing field(s) {', '.join(missing)}")
    if not isinstance(record["id"], str):
        raise InputError(where, f"id must be a string, got {record['id']!r}")
    try:
        check_frame_id(record["id"])
    except InputError as exc:
        raise InputError(where, exc.problem) from None
    values: dict[str, object] = {
        "id": record["id"],
        "focal_px": plausible(record["focal_px"], "focal_px", "px", FOCAL_RANGE_PX, where),
        "baseline_m": plausible(record["baseline_m"], "baseline_m", "m", BASELINE_RANGE_M, where),
        "height": _size(record["height"], "height", where),
        "width": _size(record["width"], "width", where),
        "principal_point": _principal_point(record.get("principal_point"), where),
        "T_cam_lidar": _transform(record.get("T_cam_lidar"), where),
    }
    for name in _PATH_FIELDS:
        value = record.get(name)
        if value is None and name not in _REQUIRED:
            continue
        if not isinstance(value, str) or not value:
            raise InputError(where, f"{name} must be a file path, got {value!r}")
        values[name] = root / value
    return ManifestEntry(**values)


def read_manifest(path: str | os.PathLike[str], allow_empty: bool = False) -> list[ManifestEntry]:
    """Parse a manifest; :class:`InputError` naming the file (and line) for text that is not
    UTF-8, a malformed line, an implausible value, an id that repeats an earlier line's, or, unless
    ``allow_empty``, a manifest without frames."""
    path = Path(path)
    if not path.exists():  # anything else that is there is named by read_text (a FIFO, a folder)
        raise InputError(path, "manifest not found")
    text = read_text(path, "manifest")
    root = path.parent
    entries: list[ManifestEntry] = []
    lines: dict[str, int] = {}
    for number, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        where = f"{path}:{number}"
        try:
            record = json.loads(line)
        except json.JSONDecodeError as exc:
            raise InputError(where, f"not valid JSON ({exc.msg})") from None
        entry = _entry(record, root, where)
        if entry.id in lines:
            raise InputError(where, f"frame id {entry.id!r} repeats line {lines[entry.id]}; ids must be unique")
        lines[entry.id] = number
        entries.append(entry)
    if not entries and not allow_empty:
        raise InputError(path, "manifest lists no frames")
    return entries
