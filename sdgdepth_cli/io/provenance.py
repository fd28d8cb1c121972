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

A record may also keep the ``settings`` of the run that wrote it (``infer``: method, weights,
formats, ...), so that a later run can tell the files of another run from its own and ``score``
can refuse a folder that mixes runs.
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
INFER_RECORDS = "infer"
"""The records of ``infer``'s maps, which ``score`` reads to know which maps to score."""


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


def as_recorded(value: Any) -> Any:
    """``value`` as it reads back from a record (tuples as lists, keys as strings), for comparing."""
    return json.loads(json.dumps(value))


def differences(recorded: Mapping[str, Any], current: Mapping[str, Any]) -> str:
    """What differs between two records' mappings, for messages: ``"left, right differ"``."""
    keys = [key for key in sorted(set(recorded) | set(current)) if recorded.get(key) != current.get(key)]
    return f"{', '.join(keys)} differ{'s' if len(keys) == 1 else ''}"


@dataclass(frozen=True)
class Record:
    """One frame's record as read back: what its files were made from, their sizes, and the
    settings of the run that wrote them (None: not kept, as by older versions)."""

    made_from: Any
    files: dict[Path, int]
    settings: Any = None

    def changed(self) -> Path | None:
        """The first recorded file that is missing or has another size now, or None."""
        for path, size in self.files.items():
            if not path.is_file() or path.stat().st_size != size:
                return path
        return None


@dataclass(frozen=True)
class Records:
    """The provenance records of one command's outputs under ``root``."""

    root: Path
    command: str

    @property
    def folder(self) -> Path:
        return self.root / RECORDS_FOLDER / self.command

    def path(self, frame_id: str) -> Path:
        return frame_output_path(self.folder, frame_id, ".json")

    def ids(self) -> list[str]:
        """The ids of the frames that have a record, sorted."""
        if not self.folder.is_dir():
            return []
        return sorted(p.relative_to(self.folder).as_posix()[: -len(".json")] for p in self.folder.rglob("*.json")
                      if not p.name.startswith(".") and p.is_file())

    def read(self, frame_id: str) -> Record | None:
        """The frame's record, None when it has none; ValueError when it is unreadable."""
        record_path = self.path(frame_id)
        if not record_path.is_file():
            return None
        try:
            record = json.loads(record_path.read_text(encoding="utf-8"))
            files = {self.root / name: int(size) for name, size in record["files"].items()}
            return Record(record["made_from"], files, record.get("settings"))
        except (OSError, ValueError, KeyError, TypeError, AttributeError):
            raise ValueError(f"{record_path} is unreadable") from None

    def verdict(self, frame_id: str, made_from: Mapping[str, Any], required: Iterable[Path] = ()) -> str | None:
        """None when the frame is done: recorded as made from ``made_from``, with every recorded
        file (and every ``required`` one) present at its recorded size. Otherwise why not:
        :data:`NOT_DONE` when nothing of it exists yet, else what differs."""
        required = list(required)
        try:
            record = self.read(frame_id)
        except ValueError as exc:
            return str(exc)
        if record is None:
            existing = [p for p in required if p.exists()]
            return NOT_DONE if not existing else f"{existing[0]} has no record of what it was made from"
        current = as_recorded(made_from)
        if not isinstance(record.made_from, dict) or record.made_from != current:
            recorded = record.made_from if isinstance(record.made_from, dict) else {}
            return f"made from other inputs ({differences(recorded, current)})"
        for path in required:
            if path not in record.files:
                return f"{path} was not written by the earlier run"
        changed = record.changed()
        return None if changed is None else f"{changed} is missing or changed since it was written"

    def forget(self, frame_id: str) -> None:
        """Drop the record before a frame's files are rewritten."""
        self.path(frame_id).unlink(missing_ok=True)

    def discard(self, frame_id: str, keep: Iterable[Path] = ()) -> None:
        """Drop the record and remove the files it vouched for, but those in ``keep`` (the ones a
        rewrite replaces), so that no file of an earlier run stays beside a later run's. An
        unreadable record is dropped alone."""
        try:
            record = self.read(frame_id)
        except ValueError:
            record = None
        self.forget(frame_id)
        kept = set(keep)
        for path in record.files if record is not None else ():
            if path not in kept:
                path.unlink(missing_ok=True)
                self._remove_empty_folders(path.parent)

    def _remove_empty_folders(self, folder: Path) -> None:
        """Remove ``folder`` and its parents below ``root`` while they are empty."""
        while folder != self.root and folder.is_relative_to(self.root):
            try:
                folder.rmdir()
            except OSError:
                return
            folder = folder.parent

    def record(self, frame_id: str, made_from: Mapping[str, Any], files: Iterable[Path],
               settings: Mapping[str, Any] | None = None) -> None:
        """Vouch for ``files`` (all written, complete) as made from ``made_from``, by a run with
        ``settings`` (kept when given)."""
        sizes = {Path(p).relative_to(self.root).as_posix(): Path(p).stat().st_size for p in files}
        record: dict[str, Any] = {"made_from": made_from, "files": sizes}
        if settings is not None:
            record["settings"] = settings
        write_text_atomic(self.path(frame_id), json.dumps(record) + "\n")
