"""Scoring depth maps on disk: pair predictions with ground truth, score frames in parallel.

Pairing (:func:`pair_folders`, :func:`pair_manifest`) yields :class:`FramePair` records;
:func:`score_pairs` reads and scores them in worker processes with :mod:`sdgdepth_cli.evaluation.metrics`
and returns a :class:`ScoreRun`. Nothing here knows about the command line.

The predictions of a folder ``infer`` wrote are the depth maps its records vouch for
(:func:`prediction_maps`), so nothing else in it is scored: not ``prepared/``, not the extras,
not a map some other run left there; and a folder whose records come from runs with different
settings is refused rather than scored as one.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath

import numpy as np

from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.evaluation.metrics import (
    ALL_PIXELS,
    DepthRange,
    FrameScore,
    Protocol,
    ScoreResult,
    frame_metrics,
    summarise,
)
from sdgdepth_cli.io.manifest import read_manifest
from sdgdepth_cli.io.maps import read_map
from sdgdepth_cli.io.output_paths import frame_output_path
from sdgdepth_cli.io.provenance import INFER_RECORDS, Records, differences
from sdgdepth_cli.runtime.workers import process_pool

PRED_SUFFIXES = (".png", ".exr", ".npy")


@dataclass(frozen=True)
class FramePair:
    """One frame to score: its id, ground truth, prediction (None = missing) and calibration."""

    id: str
    gt: Path
    pred: Path | None
    focal_baseline: float | None = None


@dataclass(frozen=True)
class ScoreOptions:
    """What to score: GT depth limits (metres), ranges, protocol ("devkit" fills holes, "paper"
    scores the authors' pixel selection without filling)."""

    ranges: tuple[DepthRange, ...] = ()
    min_depth: float | None = None
    max_depth: float | None = None
    protocol: Protocol = "devkit"


@dataclass
class ScoreRun:
    """The scored frames (in input order), those skipped as missing, and the summary."""

    pairs: list[FramePair]
    result: ScoreResult
    missing: list[FramePair] = field(default_factory=list)
    without_gt: int = 0

    @property
    def frames_without_gt_pixels(self) -> list[str]:
        """Ids of frames with no ground-truth pixel inside the depth limits (left out of the means)."""
        return [p.id for p, f in zip(self.pairs, self.result.per_frame) if f.pixels[ALL_PIXELS] == 0]


#: ``infer --format both`` writes each depth map twice, as ``<id>.png`` and ``<id>.exr``; the
#: EXR (float32, not rounded to 1/256 m) is the one scored.
BOTH_FORMATS = {".png": 0, ".exr": 1}


def one_map_per_frame(paths: Sequence[Path]) -> Path:
    """The file to score among the maps of one frame: the only one, or the EXR of the PNG + EXR
    pair ``infer --format both`` writes; :class:`InputError` for any other combination."""
    if len(paths) == 1:
        return paths[0]
    suffixes = sorted(p.suffix.lower() for p in paths)
    if len(paths) == 2 and set(suffixes) == set(BOTH_FORMATS):
        return max(paths, key=lambda p: BOTH_FORMATS[p.suffix.lower()])
    first, second = sorted(paths)[:2]
    raise InputError(second, f"ambiguous: {first.name} is a map of the same frame")


def index_maps(folder: Path, suffixes: Sequence[str] = PRED_SUFFIXES) -> dict[str, Path]:
    """Map files under ``folder`` (recursively) by frame key: relative path without suffix.

    In a flat folder the key is the file stem. Several files with one key are resolved by
    :func:`one_map_per_frame` (PNG + EXR: the EXR; others, such as ``a.png`` + ``a.npy``,
    raise :class:`InputError`).
    """
    if not folder.is_dir():
        raise InputError(folder, "not a folder")
    found: dict[str, list[Path]] = {}
    for path in sorted(folder.rglob("*")):
        if path.suffix.lower() not in suffixes or path.name.startswith("."):
            continue  # a FIFO or a folder named like a map stays: reading it fails naming it
        key = PurePosixPath(path.relative_to(folder).as_posix()).with_suffix("").as_posix()
        found.setdefault(key, []).append(path)
    return {key: one_map_per_frame(paths) for key, paths in found.items()}


def vouched_maps(folder: Path) -> dict[str, Path] | None:
    """The depth maps the ``infer`` records of ``folder`` vouch for, by frame id (the EXR of a
    PNG + EXR pair); None when ``folder`` is no ``infer`` output folder (no ``.sdgdepth/infer``).

    A recorded map that is gone is no prediction; one whose size changed since it was written,
    records that cannot be read, or records of runs with other settings (method, weights,
    formats, ...) raise :class:`InputError`, since the folder's maps are not one run's.
    """
    records = Records(folder, INFER_RECORDS)
    if not records.folder.is_dir():
        return None
    maps: dict[str, Path] = {}
    first: tuple[str, object] | None = None
    for frame_id in records.ids():
        try:
            record = records.read(frame_id)
        except ValueError as exc:
            raise InputError(None, f"{exc}; rerun infer into {folder}") from None
        if record is None:  # removed since it was listed
            continue
        if first is None:
            first = (frame_id, record.settings)
        elif record.settings != first[1]:
            raise InputError(folder, _mixed_runs(first, (frame_id, record.settings)))
        present = [p for p in _maps_of(folder, frame_id) if p in record.files]
        for path in present:
            if path.stat().st_size != record.files[path]:
                raise InputError(path, "changed since infer wrote it; rerun infer, or score a copy of the "
                                       "maps outside this folder")
        if present:
            maps[frame_id] = one_map_per_frame(present)
    return maps


def _mixed_runs(first: tuple[str, object], other: tuple[str, object]) -> str:
    """The message for a folder that holds the maps of two infer runs."""
    settings = [s if isinstance(s, dict) else {} for _, s in (first, other)]
    return (f"holds the maps of different infer runs ({differences(*settings)}: frames {first[0]!r} and "
            f"{other[0]!r}); rerun infer into it with --overwrite, or into another folder, and score that")


def prediction_maps(folder: Path) -> dict[str, Path]:
    """The predictions in ``folder`` by frame key: those its ``infer`` records vouch for
    (:func:`vouched_maps`), else every map file in it (:func:`index_maps`)."""
    vouched = vouched_maps(folder)
    return index_maps(folder) if vouched is None else vouched


def pair_folders(pred_dir: Path, gt_dir: Path, focal_baseline: float | None = None) -> tuple[list[FramePair], int]:
    """Pair every ground-truth map in ``gt_dir`` with the prediction of the same key in ``pred_dir``.

    Returns the pairs (sorted by key; ``pred`` None where missing) and the number of
    predictions that have no ground truth.
    """
    gts = index_maps(gt_dir)
    if not gts:
        raise InputError(gt_dir, f"no ground-truth maps ({', '.join(PRED_SUFFIXES)}) in this folder")
    preds = prediction_maps(pred_dir)
    pairs = [FramePair(key, gt, preds.get(key), focal_baseline) for key, gt in sorted(gts.items())]
    check_distinct(pairs)
    return pairs, len(set(preds) - set(gts))


def pair_manifest(pred_dir: Path, manifest: Path) -> tuple[list[FramePair], int]:
    """Pair each manifest entry that has ``gt_depth`` with ``<pred_dir>/<id>.{png,exr,npy}`` (in
    a folder ``infer`` wrote: the map its records vouch for, :func:`vouched_maps`).

    Calibration comes from the entry (enables EPE/D1). Returns the pairs and the number of
    entries without ``gt_depth`` (not scored).
    """
    if not pred_dir.is_dir():
        raise InputError(pred_dir, "not a folder")
    entries = read_manifest(manifest)
    vouched = vouched_maps(pred_dir)
    pairs: list[FramePair] = []
    without_gt = 0
    for entry in entries:
        if entry.gt_depth is None:
            without_gt += 1
            continue
        pred = vouched.get(entry.id) if vouched is not None else _map_of(pred_dir, entry.id)
        pairs.append(FramePair(entry.id, entry.gt_depth, pred, entry.focal_baseline))
    if not pairs:
        raise InputError(manifest, "no entry has gt_depth, nothing to score")
    check_distinct(pairs)
    return pairs, without_gt


def _maps_of(folder: Path, frame_id: str) -> list[Path]:
    """The files ``<folder>/<id>.{png,exr,npy}`` of one frame that exist."""
    return [c for c in (frame_output_path(folder, frame_id, s) for s in PRED_SUFFIXES) if c.is_file()]


def _map_of(folder: Path, frame_id: str) -> Path | None:
    """The map of one frame in ``folder`` (see :func:`one_map_per_frame`), or None."""
    present = _maps_of(folder, frame_id)
    return one_map_per_frame(present) if present else None


def check_distinct(pairs: Sequence[FramePair]) -> None:
    """A prediction must not be its own ground truth (PRED and GT the same folder, or a symbolic or
    hard link to the GT file), which would score perfectly; :class:`InputError` naming the files."""
    for pair in pairs:
        if pair.pred is None:
            continue
        if pair.pred.absolute() == pair.gt.absolute():
            raise InputError(pair.pred, f"is both the prediction and the ground truth of frame {pair.id!r}")
        if _same_file(pair.pred, pair.gt):
            raise InputError(pair.pred, f"is the ground truth {pair.gt} of frame {pair.id!r} itself (a link to "
                                        "it), not a prediction")


def _same_file(first: Path, second: Path) -> bool:
    """Whether two paths name one file (device and inode); False where one cannot be read."""
    try:
        return os.path.samefile(first, second)
    except OSError:
        return False


def check_missing(pairs: list[FramePair], allow_missing: bool) -> tuple[list[FramePair], list[FramePair]]:
    """Split into (present, missing); a missing prediction is an InputError unless allowed."""
    present = [p for p in pairs if p.pred is not None]
    missing = [p for p in pairs if p.pred is None]
    if missing and not allow_missing:
        more = f" (and {len(missing) - 1} more)" if len(missing) > 1 else ""
        raise InputError(missing[0].gt, f"no prediction for frame '{missing[0].id}'{more}; "
                         "use --allow-missing to score the frames that have one")
    if not present:
        raise InputError(pairs[0].gt if pairs else None, "no frame has a prediction, nothing to score")
    return present, missing


def load_pair(pair: FramePair) -> tuple[np.ndarray, np.ndarray]:
    """Read ``(pred, gt)`` depth maps in metres; a size mismatch raises InputError on the prediction."""
    assert pair.pred is not None
    gt = read_map(pair.gt, "depth")
    pred = read_map(pair.pred, "depth")
    if pred.shape != gt.shape:
        raise InputError(
            pair.pred,
            f"size {pred.shape[1]}x{pred.shape[0]} differs from ground truth {gt.shape[1]}x{gt.shape[0]} ({pair.gt})",
        )
    return pred, gt


def score_pair(pair: FramePair, options: ScoreOptions) -> FrameScore:
    """Read and score one frame; problems become InputError naming the file."""
    pred, gt = load_pair(pair)
    try:
        return frame_metrics(
            pred, gt, ranges=options.ranges, min_depth=options.min_depth, max_depth=options.max_depth,
            focal_baseline=pair.focal_baseline, protocol=options.protocol,
        )
    except ValueError as exc:
        raise InputError(pair.pred, str(exc)) from None


def _worker(job: tuple[FramePair, ScoreOptions]) -> FrameScore | tuple[str | None, str]:
    """Process-pool task. InputError does not survive pickling, so it travels as (source, problem)."""
    try:
        return score_pair(*job)
    except InputError as exc:
        return (exc.source, exc.problem)


def score_pairs(
    pairs: list[FramePair],
    options: ScoreOptions,
    *,
    jobs: int | None = None,
    progress: Callable[[int], None] | None = None,
) -> list[FrameScore]:
    """Score frames in ``jobs`` worker processes (default: all cores), results in input order.

    ``progress(n)`` is called as frames finish. The first bad frame raises its InputError.
    """
    jobs = max(1, jobs or os.cpu_count() or 1)
    tasks = [(pair, options) for pair in pairs]
    results: list[FrameScore] = []

    def collect(outcome: FrameScore | tuple[str | None, str]) -> None:
        if isinstance(outcome, tuple):
            raise InputError(*outcome)
        results.append(outcome)
        if progress is not None:
            progress(1)

    if jobs == 1 or len(pairs) < 4:
        for task in tasks:
            collect(_worker(task))
        return results
    with process_pool(jobs) as pool:  # after a bad frame, the rest is not scored
        for outcome in pool.imap(_worker, tasks, chunksize=max(1, min(16, len(tasks) // (4 * jobs)))):
            collect(outcome)
    return results


def run_scoring(
    pairs: list[FramePair],
    options: ScoreOptions,
    *,
    allow_missing: bool = False,
    without_gt: int = 0,
    jobs: int | None = None,
    progress: Callable[[int], None] | None = None,
) -> ScoreRun:
    """Check for missing predictions, score what is present, summarise."""
    present, missing = check_missing(pairs, allow_missing)
    frames = score_pairs(present, options, jobs=jobs, progress=progress)
    return ScoreRun(present, summarise(frames), missing, without_gt)
