"""Turn a dataset folder of any supported layout into sparse hints plus ``manifest.jsonl``.

Output (``out_dir``):
- ``hints/<id>_depth.png``: the sparse LiDAR hint of the left camera, depth PNG (metres x 256);
- ``hints/<id>_disparity.png``: the same pixels as disparity PNG (pixels x 256),
  ``focal_px * baseline_m / depth``;
- ``gt/<id>_depth.exr``: ground truth, written only when the dataset's own file does not follow
  sdgdepth's map conventions (Virtual KITTI 2 centimetres); otherwise referenced in place;
- ``images/<id>_right.png``: only for KITTI's cropped validation frames, the raw right image cut
  to the crop window; other images are referenced in place;
- ``manifest.jsonl`` (see :mod:`sdgdepth_cli.io.manifest`), merged with earlier runs' entries.

A hint pixel is kept only where both PNGs can hold it: depth <= 65535/256 m and disparity
<= 65535/256 px, so the depth and disparity hints always have the same valid pixels; the hints
left out are counted in the frame's warnings, never dropped without a word. Each frame's images
and hints are checked to agree (:mod:`sdgdepth_cli.core.consistency`) on the hints as given.

One bad frame (unreadable file, missing calibration, size mismatch, a full disk...) is skipped
and reported with a one-line reason (and dropped from the manifest if an earlier run had it);
the others are written. A frame already in the manifest is reused, unless ``overwrite``, when
its record (``.sdgdepth/prepare/<id>.json``, :mod:`sdgdepth_cli.io.provenance`) shows its files
intact and made from the same input files, hint settings, calibration and crop; otherwise it is
redone and listed in ``PrepareSummary.redone``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from sdgdepth_cli.core.consistency import CheckPolicy, Finding, check_frame
from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.core.geometry import depth_to_disparity
from sdgdepth_cli.core.observer import SILENT, Observer
from sdgdepth_cli.datasets import AUTO, open_layout
from sdgdepth_cli.datasets.options import LayoutOptions
from sdgdepth_cli.datasets.record import FrameRecord, check_shape
from sdgdepth_cli.io.atomic import output_folder
from sdgdepth_cli.io.calibration import StereoCalibration
from sdgdepth_cli.io.folder_lock import folder_lock
from sdgdepth_cli.io.images import read_rgb, write_rgb
from sdgdepth_cli.io.manifest import MANIFEST_NAME, ManifestEntry, read_manifest, write_manifest
from sdgdepth_cli.io.maps import PNG_SCALE, write_map
from sdgdepth_cli.io.output_paths import check_frame_id, frame_output_path
from sdgdepth_cli.io.provenance import NOT_DONE, Records, describe

PNG_MAX_VALUE = 65535 / PNG_SCALE  # largest depth [m] / disparity [px] a KITTI PNG holds
MANIFEST_FLUSH_S = 10.0  # rewrite the manifest at least this often during a run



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
    redone: dict[str, str] = field(default_factory=dict)  # id -> why its earlier files were redone
    skipped: list[SkippedFrame] = field(default_factory=list)
    hint_fractions: list[float] = field(default_factory=list)
    frame_warnings: list[tuple[str, Finding]] = field(default_factory=list)  # (id, what disagrees or was lost)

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
            "redone": [{"id": k, "reason": v} for k, v in self.redone.items()],
            "skipped": [{"id": s.id, "reason": s.reason} for s in self.skipped],
            "hint_density": self.hint_density,
            "frame_warnings": [{"id": frame_id, "check": f.check, "message": f.message}
                               for frame_id, f in self.frame_warnings],
        }


@dataclass(frozen=True)
class PreparedFrame:
    """What :func:`prepare_frame` made of one frame."""

    entry: ManifestEntry
    hint_fraction: float
    """The fraction of the pixels with a hint."""
    findings: tuple[Finding, ...]
    """Hints left out, and (when checked) what the frame's images and hints disagree on."""


def representable_hint(depth: np.ndarray, focal_baseline: float) -> np.ndarray:
    """``depth`` [m] with 0 where its depth or disparity would not fit a KITTI PNG."""
    low = focal_baseline / PNG_MAX_VALUE
    keep = (depth > 0) & (depth <= PNG_MAX_VALUE) & (depth >= low)
    return np.where(keep, depth, np.float32(0)).astype(np.float32)


NO_HINT = Finding("no hint", "the frame has no hint in the image: check T_cam_lidar (inverted, or another "
                                "camera's?) and K, or the LiDAR file")
"""A scan that projects no point into the image is a calibration mistake far more often than an empty scan."""


def left_out_hints(depth: np.ndarray, focal_baseline: float) -> Finding | None:
    """How many of the hints ``depth`` [m] a KITTI PNG cannot hold (so :func:`representable_hint`
    leaves them out), and the likely unit mistake when they are most of them; :data:`NO_HINT`
    when there is no hint at all; None when every hint fits."""
    given = int(np.count_nonzero(depth > 0))
    if given == 0:
        return NO_HINT
    far = int(np.count_nonzero(depth > PNG_MAX_VALUE))
    near_limit = focal_baseline / PNG_MAX_VALUE
    near = int(np.count_nonzero((depth > 0) & (depth < near_limit)))
    if far + near == 0:
        return None
    cause = ""
    if far > given / 2:
        cause = ": most lie beyond it, likely LiDAR depth in millimetres or centimetres where metres are expected"
    elif near > given / 2:
        cause = ": most are nearer, likely a baseline in millimetres or centimetres where metres are expected"
    return Finding("hint range", f"{far + near} of {given} hints left out: a 16-bit PNG holds depths from "
                                 f"{near_limit:.3g} m (disparity {PNG_MAX_VALUE:.6g} px) to {PNG_MAX_VALUE:.6g} m "
                                 f"({far} beyond, {near} nearer){cause}")


def _crop(record: FrameRecord, right: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    x, y = record.right_crop()
    height, width = shape
    if y + height > right.shape[0] or x + width > right.shape[1]:
        raise InputError(
            record.right,
            f"crop window {width}x{height} at ({x}, {y}) does not fit this {right.shape[1]}x{right.shape[0]} image",
        )
    return right[y : y + height, x : x + width]


def shift_left(image: np.ndarray, pixels: float) -> np.ndarray:
    """``image`` moved ``pixels`` (sub-pixel, bilinear) to the left: ``out(x) = image(x + pixels)``;
    the columns it uncovers are black."""
    matrix = np.float32([[1, 0, pixels], [0, 1, 0]])
    return cv2.warpAffine(image, matrix, (image.shape[1], image.shape[0]), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                          borderMode=cv2.BORDER_CONSTANT, borderValue=0)


def _outputs(out_dir: Path, frame_id: str) -> dict[str, Path]:
    return {
        "hint_depth": frame_output_path(out_dir / "hints", frame_id, "_depth.png"),
        "hint_disparity": frame_output_path(out_dir / "hints", frame_id, "_disparity.png"),
        "gt_depth": frame_output_path(out_dir / "gt", frame_id, "_depth.exr"),
        "right": frame_output_path(out_dir / "images", frame_id, "_right.png"),
    }


def prepare_frame(record: FrameRecord, out_dir: Path, checks: CheckPolicy = CheckPolicy()) -> PreparedFrame:
    """Write one frame's outputs; return its manifest entry, the fraction of pixels with a hint
    and what its ``checks`` found (on the hints as the LiDAR gave them, before a PNG clips them).

    Raises :class:`InputError` (one line, naming the file) when the frame cannot be prepared, or
    when ``checks.strict`` and its images and hints disagree; nothing of this frame is then left
    under its final names except complete files.
    """
    if record.unavailable:
        raise InputError(None, record.unavailable)
    try:
        frame_id = check_frame_id(record.id)
    except InputError as exc:
        raise InputError(record.left, exc.problem) from None
    paths = _outputs(out_dir, frame_id)
    inputs = {Path(p).resolve() for p in (record.left, record.right, getattr(record.hint, "path", None),
                                          record.gt.path if record.gt else None) if p is not None}
    for path in paths.values():
        if path.resolve() in inputs:
            raise InputError(path, f"an output of frame {frame_id!r} would overwrite one of its inputs; choose another --out")
    left = read_rgb(record.left)
    shape = left.shape[:2]
    right = read_rgb(record.right)
    calibration = record.calibration()
    right_path = record.right
    if record.right_crop is not None:
        right = _crop(record, right, shape)
        right_path = paths["right"]
    if record.right_shift_px:
        right = shift_left(right, record.right_shift_px)
        right_path = paths["right"]
    check_shape(record.right, right, shape, "right image")
    hint, findings = _checked_hint(record, left, right, record.hint.depth(calibration, shape), calibration, checks)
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
        principal_point=None if calibration.K is None else (float(calibration.K[0][2]), float(calibration.K[1][2])),
        T_cam_lidar=None if calibration.T_cam_lidar is None else tuple(map(tuple, calibration.T_cam_lidar.tolist())),
    )
    return PreparedFrame(entry, float(np.count_nonzero(hint)) / hint.size, findings)


def _checked_hint(record: FrameRecord, left: np.ndarray, right: np.ndarray, given: np.ndarray,
                  calibration: StereoCalibration, checks: CheckPolicy) -> tuple[np.ndarray, tuple[Finding, ...]]:
    """The hint depth a PNG can hold, and what ``checks`` found on the hints as ``given`` (the
    hints left out among it); :class:`InputError` when ``checks.strict`` and the inputs disagree."""
    findings = tuple(check_frame(left, right, depth_to_disparity(given, calibration.focal_baseline))
                     if checks.images else ())
    if checks.strict and findings:
        raise InputError(record.left, "inputs disagree (--strict): " + "; ".join(f.message for f in findings))
    left_out = left_out_hints(given, calibration.focal_baseline)
    return representable_hint(given, calibration.focal_baseline), findings + ((left_out,) if left_out else ())


def frame_made_from(record: FrameRecord) -> dict[str, object]:
    """What a frame's prepared files depend on: its input files (stamped), how its hint is
    made (source, density, seed, sampler, see-through removal), its calibration and crop.
    Raises :class:`InputError` when the calibration or crop cannot be read."""
    calibration = record.calibration()
    return {
        "record": describe(record),
        "calibration": describe({"focal_px": calibration.focal_px, "baseline_m": calibration.baseline_m,
                                 "K": calibration.K, "T_cam_lidar": calibration.T_cam_lidar}),
        "right_crop": None if record.right_crop is None else list(record.right_crop()),
    }


def _written(entry: ManifestEntry, out_dir: Path) -> list[Path]:
    """The files of ``entry`` that prepare wrote itself (inside ``out_dir``)."""
    files = [entry.hint_depth, entry.hint_disparity, entry.right, entry.gt_depth]
    return [Path(p) for p in files if p is not None and Path(p).resolve().is_relative_to(out_dir.resolve())]


def _reuse_verdict(records: Records, record: FrameRecord, previous: ManifestEntry | None) -> tuple[str | None, dict | None]:
    """(why the frame must be prepared, or None to reuse it; what it is made from, if known)."""
    if record.unavailable:
        return NOT_DONE, None
    try:
        made_from = frame_made_from(record)
    except InputError as exc:
        return str(exc), None
    if previous is None:
        return NOT_DONE, made_from
    return records.verdict(record.id, made_from), made_from


def check_unique_ids(frames: list[FrameRecord]) -> None:
    """Two frames of one dataset may not share an id (one's outputs would replace the other's)."""
    seen: dict[str, FrameRecord] = {}
    for record in frames:
        if record.id in seen:
            raise InputError(record.left, f"frame id {record.id!r} is also the id of {seen[record.id].left}; "
                                          "ids must be unique")
        seen[record.id] = record


def _one_line(exc: Exception) -> str:
    if isinstance(exc, OSError) and exc.strerror:
        return f"{exc.filename}: {exc.strerror}" if exc.filename else exc.strerror
    return str(exc)


def prepare_dataset(
    source: str | Path,
    out_dir: str | Path,
    layout: str = AUTO,
    options: LayoutOptions | None = None,
    limit: int | None = None,
    overwrite: bool = False,
    observer: Observer = SILENT,
    checks: CheckPolicy = CheckPolicy(),
) -> PrepareSummary:
    """Prepare every frame of ``source`` into ``out_dir`` (see the module docstring).

    ``limit`` takes the first N frames in id order (per layout). ``observer`` hears of the
    ``prepare`` stage and of each frame. Each frame
    prepared is checked by ``checks`` (:func:`prepare_frame`); findings go to
    ``summary.frame_warnings``.
    Raises :class:`InputError` when the folder is not a dataset, ``out_dir`` is not writable,
    another run is writing it (:func:`~sdgdepth_cli.io.folder_lock.folder_lock`) or the existing
    manifest is broken; temporaries that killed runs left in ``out_dir`` are removed.
    """
    out_dir = Path(out_dir)
    with folder_lock(out_dir):  # two runs would each write the manifest without the other's frames
        opened = open_layout(source, layout, options)
        output_folder(out_dir)
        frames = opened.frames[:limit] if limit is not None else opened.frames
        manifest = _Manifest(out_dir / MANIFEST_NAME)
        summary = PrepareSummary(opened.name, opened.detected, manifest.path, frames=len(frames))
        check_unique_ids(frames)
        records = Records(out_dir, "prepare")
        observer.stage("prepare", len(frames))
        try:
            for record in frames:
                _prepare_or_reuse(record, out_dir, overwrite, records, manifest, summary, checks)
                manifest.flush_if_due()
                observer.advance()
        finally:
            manifest.close()
        return summary


class _Manifest:
    """The manifest a run updates: its entries by id, rewritten while they change (at most every
    :data:`MANIFEST_FLUSH_S`) and at the end, so that a killed run keeps what it finished."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.entries = {e.id: e for e in read_manifest(path, allow_empty=True)} if path.is_file() else {}
        self.dirty = False
        self.last_flush = time.monotonic()

    def put(self, entry: ManifestEntry) -> None:
        self.entries[entry.id] = entry
        self.dirty = True

    def drop(self, frame_id: str) -> None:
        """Forget the entry of ``frame_id`` (its old files are stale now), if there is one."""
        self.dirty |= self.entries.pop(frame_id, None) is not None

    def flush_if_due(self) -> None:
        if self.dirty and time.monotonic() - self.last_flush > MANIFEST_FLUSH_S:
            self._write()
            self.dirty, self.last_flush = False, time.monotonic()

    def close(self) -> None:
        """The final write: of the changes, or of an empty manifest when there was none."""
        if self.dirty or not self.path.is_file():
            self._write()

    def _write(self) -> None:
        write_manifest(self.path, [self.entries[key] for key in sorted(self.entries)])


def _prepare_or_reuse(record: FrameRecord, out_dir: Path, overwrite: bool, records: Records, manifest: _Manifest,
                      summary: PrepareSummary, checks: CheckPolicy) -> None:
    """Reuse the frame's earlier files if they are intact and made from the same inputs, else
    prepare it; a frame that cannot be prepared (its id too) is skipped with its reason."""
    try:
        check_frame_id(record.id)
    except InputError as exc:
        summary.skipped.append(SkippedFrame(record.id, f"{record.left}: {exc.problem}"))
        return
    previous = manifest.entries.get(record.id)
    reason, made_from = _reuse_verdict(records, record, previous)
    if reason is None and not overwrite:
        summary.reused.append(record.id)
        return
    if previous is not None and reason is not None and reason != NOT_DONE:
        summary.redone[record.id] = reason
    records.forget(record.id)
    try:
        prepared = prepare_frame(record, out_dir, checks)
        entry = prepared.entry
        records.record(entry.id, made_from, _written(entry, out_dir))
    except (InputError, OSError) as exc:  # OSError: a full disk, permissions
        summary.skipped.append(SkippedFrame(record.id, _one_line(exc)))
        summary.redone.pop(record.id, None)  # counted as skipped only, so the counts add up
        manifest.drop(record.id)
    else:
        manifest.put(entry)
        summary.written.append(entry.id)
        summary.hint_fractions.append(prepared.hint_fraction)
        summary.frame_warnings += [(entry.id, finding) for finding in prepared.findings]
