"""What each frame's outputs were made from, recorded beside them, so a rerun redoes what changed.

``prepare`` and ``infer`` resume by skipping finished frames. A file's name says nothing about
its content, so each finished frame gets a record ``<out>/.sdgdepth/<command>/<id>.json``::

    {"made_from": {...}, "files": {"hints/x_depth.png": 81234, ...}}

``made_from`` holds what the outputs depend on: every input file as path, size and
modification time (:func:`stamp`), the calibration, and the options and weights that change
the result. A frame counts as done only when its record exists, ``made_from`` equals what
this run would use, and every recorded file is there with its recorded size; otherwise
:meth:`Records.verdict` says why, and the frame is redone. The record is removed before a frame
is rewritten and written after its last file, so it never vouches for files it did not see.
"""

from __future__ import annotations

import dataclasses
import json
import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sdgdepth_cli.io.atomic import write_text_atomic
from sdgdepth_cli.io.output_paths import frame_output_path

RECORDS_FOLDER = ".sdgdepth"
NOT_DONE = "not done yet"


def stamp(path: str | os.PathLike[str]) -> dict[str, Any]:
    """``{"path", "size", "mtime_ns"}`` of a file (``"missing": True`` when there is none)."""
    path = Path(path).resolve()
    try:
        info = path.stat()
    except OSError:
        return {"path": str(path), "missing": True}
    return {"path": str(path), "size": info.st_size, "mtime_ns": info.st_mtime_ns}


def describe(value: Any) -> Any:
    """``value`` as JSON-ready data for a record: paths stamped, dataclasses and arrays unpacked
    (callables, which load data lazily, are left out: record what they return instead)."""
    if isinstance(value, Path):
        return stamp(value)
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        fields = {f.name: getattr(value, f.name) for f in dataclasses.fields(value)}
        return {"type": type(value).__name__,
                **{name: describe(v) for name, v in fields.items() if not callable(v)}}
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Mapping):
        return {str(k): describe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [describe(v) for v in value]
    return value


def _differences(recorded: Mapping[str, Any], current: Mapping[str, Any]) -> str:
    """What differs between two ``made_from`` records, for messages: ``"left, right differ"``."""
    keys = [key for key in sorted(set(recorded) | set(current)) if recorded.get(key) != current.get(key)]
    return f"{', '.join(keys)} differ{'s' if len(keys) == 1 else ''}"


@dataclass(frozen=True)
class Records:
    """The provenance records of one command's outputs under ``root``."""

    root: Path
    command: str

    def path(self, frame_id: str) -> Path:
        return frame_output_path(self.root / RECORDS_FOLDER / self.command, frame_id, ".json")

    def verdict(self, frame_id: str, made_from: Mapping[str, Any], required: Iterable[Path] = ()) -> str | None:
        """None when the frame is done: recorded as made from ``made_from``, with every recorded
        file (and every ``required`` one) present at its recorded size. Otherwise why not:
        :data:`NOT_DONE` when nothing of it exists yet, else what differs."""
        required = list(required)
        record_path = self.path(frame_id)
        if not record_path.is_file():
            existing = [p for p in required if p.exists()]
            return NOT_DONE if not existing else f"{existing[0]} has no record of what it was made from"
        try:
            record = json.loads(record_path.read_text(encoding="utf-8"))
            files = {self.root / name: int(size) for name, size in record["files"].items()}
            recorded = record["made_from"]
        except (OSError, ValueError, KeyError, TypeError, AttributeError):
            return f"{record_path} is unreadable"
        current = json.loads(json.dumps(made_from))  # as it would read back from the record
        if not isinstance(recorded, dict) or recorded != current:
            return f"made from other inputs ({_differences(recorded if isinstance(recorded, dict) else {}, current)})"
        for path in required:
            if path not in files:
                return f"{path} was not written by the earlier run"
        for path, size in files.items():
            if not path.is_file() or path.stat().st_size != size:
                return f"{path} is missing or changed since it was written"
        return None

    def forget(self, frame_id: str) -> None:
        """Drop the record before a frame's files are rewritten."""
        self.path(frame_id).unlink(missing_ok=True)

    def record(self, frame_id: str, made_from: Mapping[str, Any], files: Iterable[Path]) -> None:
        """Vouch for ``files`` (all written, complete) as made from ``made_from``."""
        sizes = {Path(p).relative_to(self.root).as_posix(): Path(p).stat().st_size for p in files}
        write_text_atomic(self.path(frame_id), json.dumps({"made_from": made_from, "files": sizes}) + "\n")
