"""Middlebury stereo scenes (Scharstein et al.): real photographs with dense ground-truth disparity.

A scene is a folder; SOURCE is one scene or holds scene folders at any depth (frame id: the
scene's path below SOURCE, or its name when SOURCE is the scene). Two forms are read:

- 2014/2021: ``im0.png`` (left), ``im1.png`` (right), ``disp0GT.pfm`` or ``disp0.pfm`` (the left
  view's disparity, ``inf`` = unknown) and ``calib.txt`` (``cam0``, ``baseline`` [mm], ``doffs``).
- 2001-2006: numbered views ``im<N>`` or ``view<N>`` (PNG, PGM, PPM) and ``disp<N>`` ground truth
  (PNG/PGM, value = disparity x a scale the year states, 0 = unknown): the left view is the
  lowest-numbered one with a ``disp<N>``, the right view the highest-numbered other one (Tsukuba
  im3/im4, Venus and 2003 im2/im6, 2005/2006 view1/view5).

These years publish no focal length or baseline, nor does a PNG say its scale: a scene's own
``calib.txt`` may give them (the 2014 keys, and ``disp_scale``), else ``--focal``, ``--baseline``
and ``--gt-scale`` do, for every scene without them. Depth = focal x baseline / (disparity +
doffs); where ``doffs`` is not 0 the right view is shifted by it, so that the prepared frame keeps
the project's disparity = focal x baseline / depth. Middlebury has no LiDAR: the hints are drawn
from the ground truth (``--hints uniform|lines``, ``--hint-density``, ``--seed``), never where it
is unknown.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.datasets.options import LayoutOptions
from sdgdepth_cli.datasets.record import DepthImageHint, DisparityGroundTruth, FrameRecord, SampledHint, no_calibration
from sdgdepth_cli.io.calibration import (
    MIDDLEBURY_DISPARITY_SCALE_KEY,
    MiddleburyCalibration,
    StereoCalibration,
    read_middlebury_calib,
)

NAME = "middlebury"
SPLITS_HELP = "all, or a scene's id"
CALIBRATION_FILE = "calib.txt"
PAIR_2014 = ("im0.png", "im1.png")
GROUND_TRUTH_2014 = ("disp0GT.pfm", "disp0.pfm")
VIEW_SUFFIXES = (".png", ".pgm", ".ppm")
NUMBERED_VIEW = re.compile(r"^(?:im|view)(\d+)$")
NUMBERED_DISPARITY = re.compile(r"^disp(\d+)$")


@dataclass(frozen=True)
class SceneFiles:
    """The files of one scene folder: the two views and the left view's ground truth."""

    left: Path
    right: Path
    ground_truth: Path


def _numbered(folder: Path, pattern: re.Pattern[str]) -> dict[int, Path]:
    found = {}
    for path in sorted(folder.iterdir()):
        match = pattern.match(path.stem)
        if match and path.suffix.lower() in VIEW_SUFFIXES + (".pfm",) and path.is_file():
            found.setdefault(int(match.group(1)), path)
    return found


def scene_files(folder: Path) -> SceneFiles | None:
    """The scene in ``folder``, in the 2014 form or the numbered one; None when it holds none."""
    left, right = (folder / name for name in PAIR_2014)
    truth = next((folder / name for name in GROUND_TRUTH_2014 if (folder / name).is_file()), None)
    if left.is_file() and right.is_file() and truth is not None:
        return SceneFiles(left, right, truth)
    views, disparities = _numbered(folder, NUMBERED_VIEW), _numbered(folder, NUMBERED_DISPARITY)
    with_truth = sorted(set(views) & set(disparities))
    if not with_truth or len(views) < 2:
        return None
    first = with_truth[0]
    last = max(number for number in views if number != first)
    return SceneFiles(views[first], views[last], disparities[first])


SCENE_DEPTH = 3
"""How deep below SOURCE scenes are looked for (``MiddEval3/trainingQ/Adirondack`` is 3)."""


def _scenes(root: Path) -> list[tuple[Path, SceneFiles]]:
    """Every scene folder at most :data:`SCENE_DEPTH` below ``root`` (``root`` included), with its files."""
    below = (p for depth in range(1, SCENE_DEPTH + 1) for p in root.glob("/".join(["*"] * depth)))
    folders = [root, *sorted(p for p in below if p.is_dir() and not any(part.startswith(".") for part in p.parts))]
    return [(folder, files) for folder in folders if (files := scene_files(folder)) is not None]


def detect(root: Path) -> bool:
    return bool(_scenes(root))


def _scene_calibration(folder: Path, files: SceneFiles, options: LayoutOptions) -> MiddleburyCalibration:
    """The scene's ``calib.txt`` values, each missing one taken from the options; :class:`InputError`
    (naming what to pass) when one is still missing."""
    path = folder / CALIBRATION_FILE
    given = read_middlebury_calib(path) if path.is_file() else MiddleburyCalibration(None, None, 0.0, None, None)
    focal = given.focal_px if given.focal_px is not None else options.focal_px
    baseline = given.baseline_m if given.baseline_m is not None else options.baseline_m
    scale = 1.0 if files.ground_truth.suffix.lower() == ".pfm" else (
        given.disparity_scale if given.disparity_scale is not None else options.disparity_scale)
    where = path if path.is_file() else folder
    if focal is None or baseline is None:
        raise InputError(where, f"no focal length or baseline: this scene has no {CALIBRATION_FILE} with cam0 and "
                                "baseline; pass --focal (px) and --baseline (m)")
    if scale is None:
        raise InputError(files.ground_truth, f"the disparity scale of this ground truth is unknown: pass --gt-scale "
                                             f"(Tsukuba 16, Venus 8, 2003 quarter size 4, 2005/2006 half size 2) or "
                                             f"put {MIDDLEBURY_DISPARITY_SCALE_KEY}= in the scene's {CALIBRATION_FILE}")
    return MiddleburyCalibration(focal, baseline, given.doffs_px, scale, given.K)


def _record(root: Path, folder: Path, files: SceneFiles, options: LayoutOptions) -> FrameRecord:
    frame_id = folder.relative_to(root).as_posix() if folder != root else root.resolve().name
    try:
        found = _scene_calibration(folder, files, options)
        calibration = StereoCalibration(found.focal_px, found.baseline_m, found.K, None, str(folder / CALIBRATION_FILE))
    except InputError as exc:
        return FrameRecord(frame_id, files.left, files.right, DepthImageHint(files.ground_truth), no_calibration,
                           unavailable=str(exc))
    truth = DisparityGroundTruth(files.ground_truth, found.disparity_scale, calibration.focal_baseline, found.doffs_px)
    hint = SampledHint(truth, options.hint_density, options.seed, frame_id, pattern=options.hint_pattern)
    return FrameRecord(frame_id, files.left, files.right, hint, lambda: calibration, truth,
                       right_shift_px=found.doffs_px)


def list_frames(root: Path, options: LayoutOptions) -> list[FrameRecord]:
    records = [_record(root, folder, files, options) for folder, files in _scenes(root)]
    if options.wants_everything():
        return records
    unknown = sorted(set(options.splits) - {record.id for record in records})
    if unknown:
        raise InputError(root, f"no Middlebury scene {', '.join(map(repr, unknown))} here "
                               f"(scenes: {', '.join(record.id for record in records)})")
    return [record for record in records if record.id in options.splits]
