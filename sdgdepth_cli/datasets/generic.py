"""A custom rig: ``left/``, ``right/``, ``lidar/``, optional ``gt/``, and ``calib.json``, matched by file stem.

``lidar/<stem>`` is either a sparse depth image already in the left camera (``.png`` uint16
metres x 256, or ``.exr``) or a point cloud in the LiDAR frame (``.bin`` KITTI float32 x, y, z, r,
or ``.npy`` N x 3|4), projected with ``K`` and ``T_cam_lidar`` from the calibration.
Calibration: ``calib/<stem>.json`` if present, else ``calib.json`` at the root. Frame id ``<stem>``.
"""

from __future__ import annotations

from pathlib import Path

from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.datasets.options import LayoutOptions, unknown_split
from sdgdepth_cli.datasets.record import (
    DepthImageHint,
    FrameRecord,
    GroundTruth,
    HintSource,
    PointCloudHint,
    no_calibration,
)
from sdgdepth_cli.io.calibration import StereoCalibration, read_calib_json
from sdgdepth_cli.io.files import check_regular_file
from sdgdepth_cli.io.lidar import POINT_SUFFIXES
from sdgdepth_cli.io.maps import MAP_SUFFIXES

NAME = "generic"
SPLITS_HELP = "all"
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".ppm", ".tif", ".tiff")
DEPTH_IMAGE_SUFFIXES = (".png", ".exr")  # in lidar/, .npy means points, so depth images are PNG or EXR


def detect(root: Path) -> bool:
    return (root / "left").is_dir() and (root / "right").is_dir()


def _by_stem(folder: Path, suffixes: tuple[str, ...]) -> dict[str, list[Path]]:
    """Every entry of ``folder`` whose name ends with one of ``suffixes``, by stem. Folders, FIFOs,
    devices and dangling links so named are listed too: their frame then fails naming them (see
    :func:`_one`) instead of vanishing, or losing its ground truth, without a word."""
    found: dict[str, list[Path]] = {}
    for path in sorted(folder.glob("*")):
        if path.suffix.lower() in suffixes:
            found.setdefault(path.stem, []).append(path)
    return found


def _calibration_loader(root: Path, stem: str):
    def load() -> StereoCalibration:
        per_frame = root / "calib" / f"{stem}.json"
        if per_frame.exists():
            return read_calib_json(per_frame)
        shared = root / "calib.json"
        if not shared.exists():
            raise InputError(shared, f"calibration file not found (nor {per_frame})")
        return read_calib_json(shared)

    return load


def _one(paths: list[Path] | None, expected: Path, what: str) -> tuple[Path | None, str | None]:
    """The single file for a stem, or the reason there is none / too many."""
    if not paths:
        return None, f"{expected}.*: no {what} with this stem"
    if len(paths) > 1:
        return None, f"{paths[0]}: several {what} files share this stem ({', '.join(p.name for p in paths)})"
    try:
        check_regular_file(paths[0], what)
    except InputError as exc:
        return None, str(exc)
    return paths[0], None


def _hint(path: Path, options: LayoutOptions) -> HintSource:
    if path.suffix.lower() in POINT_SUFFIXES:
        return PointCloudHint(path, options.remove_see_through)
    return DepthImageHint(path)


def list_frames(root: Path, options: LayoutOptions) -> list[FrameRecord]:
    for split in options.splits:
        if split != "all":
            raise unknown_split(NAME, split, SPLITS_HELP)
    lefts = _by_stem(root / "left", IMAGE_SUFFIXES)
    rights = _by_stem(root / "right", IMAGE_SUFFIXES)
    hints = _by_stem(root / "lidar", DEPTH_IMAGE_SUFFIXES + POINT_SUFFIXES)
    gts = _by_stem(root / "gt", MAP_SUFFIXES)
    frames: list[FrameRecord] = []
    for stem in sorted(lefts):
        left, left_problem = _one(lefts[stem], root / "left" / stem, "left image")
        right, right_problem = _one(rights.get(stem), root / "right" / stem, "right image")
        hint, hint_problem = _one(hints.get(stem), root / "lidar" / stem, "LiDAR")
        gt, gt_problem = _one(gts.get(stem), root / "gt" / stem, "ground-truth map") if stem in gts else (None, None)
        problem = left_problem or right_problem or hint_problem or gt_problem
        placeholder = left or lefts[stem][0]
        frames.append(
            FrameRecord(
                id=stem,
                left=placeholder,
                right=right or placeholder,
                hint=_hint(hint, options) if hint else DepthImageHint(placeholder),
                calibration=_calibration_loader(root, stem) if problem is None else no_calibration,
                gt=GroundTruth(gt) if gt else None,
                unavailable=problem,
            )
        )
    return frames
