"""KITTI depth completion benchmark, with the raw drives for the images and calibration.

Splits:
- ``train`` / ``val``: ``ROOT/<split>/<drive>/proj_depth/velodyne_raw/image_02/<frame>.png`` is
  the hint, ``.../groundtruth/image_02/<frame>.png`` the ground truth (when present); images
  come from ``RAW/<date>/<drive>/image_0{2,3}/data/<frame>.png`` and the calibration from
  ``RAW/<date>/calib_cam_to_cam.txt`` (date = first 10 characters of the drive), where RAW is
  ``--raw-root`` if given, else ROOT. Frame id ``<drive>/<frame>``.
- ``val_selection_cropped``: the 1000 cropped validation frames, with K from ``intrinsics/``.
  KITTI ships no right image for them, so the right view is cut from the raw drive's
  ``image_03`` at the crop window, found from the shift between the cropped K and the raw
  ``P_rect_02``; frames whose raw right image is absent are reported, not guessed. Frame id
  ``val_selection_cropped/<file stem>``.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.datasets.kitti_raw import CAM_TO_CAM, cached_calibration
from sdgdepth_cli.datasets.options import LayoutOptions, unknown_split
from sdgdepth_cli.datasets.record import DepthImageHint, FrameRecord, GroundTruth, no_calibration
from sdgdepth_cli.io.calibration import StereoCalibration, read_intrinsics_txt
from sdgdepth_cli.io.file_cache import cached_by_file_identity

NAME = "kitti-completion"
DRIVE_SPLITS = ("train", "val")
CROPPED = "val_selection_cropped"
SPLITS = (*DRIVE_SPLITS, CROPPED)
SPLITS_HELP = "all, train, val, val_selection_cropped"
_CROPPED_NAME = re.compile(r"^(?P<drive>(?P<date>\d{4}_\d{2}_\d{2})_drive_\d{4}_sync)_image_(?P<frame>\d{10})_image_(?P<cam>0[23])$")


def detect(root: Path) -> bool:
    return (root / CROPPED / "velodyne_raw").is_dir() or any(
        any((root / split).glob("*/proj_depth")) for split in DRIVE_SPLITS
    )


def _raw_roots(root: Path, options: LayoutOptions) -> list[Path]:
    return [options.raw_root, root] if options.raw_root is not None else [root]


def _first_existing(candidates: list[Path]) -> Path | None:
    return next((p for p in candidates if p.exists()), None)


def _looked_under(roots: list[Path]) -> str:
    return " or ".join(str(r) for r in roots)


def _calibration_loader(roots: list[Path], date: str):
    candidates = [r / date / CAM_TO_CAM for r in roots]

    def load() -> StereoCalibration:
        found = _first_existing(candidates)
        if found is None:
            raise InputError(candidates[0], f"calibration file not found (looked under {_looked_under(roots)}; "
                             "put the raw date folders there or give --raw-root)")
        return cached_calibration(found, None)

    return load


def _drive_frames(root: Path, split: str, roots: list[Path]) -> list[FrameRecord]:
    frames = []
    for drive in sorted(p for p in (root / split).glob("*") if (p / "proj_depth").is_dir()):
        date = drive.name[:10]
        load = _calibration_loader(roots, date)
        for hint in sorted((drive / "proj_depth" / "velodyne_raw" / "image_02").glob("*.png")):
            stem = hint.stem
            lefts = [r / date / drive.name / "image_02" / "data" / f"{stem}.png" for r in roots]
            left = _first_existing(lefts)
            gt = drive / "proj_depth" / "groundtruth" / "image_02" / f"{stem}.png"
            frames.append(
                FrameRecord(
                    id=f"{drive.name}/{stem}",
                    left=left or lefts[0],
                    right=(left or lefts[0]).parents[2] / "image_03" / "data" / f"{stem}.png",
                    hint=DepthImageHint(hint),
                    calibration=load,
                    gt=GroundTruth(gt) if gt.is_file() else None,
                    unavailable=None if left else (
                        f"{lefts[0]}: raw left image not found (looked under {_looked_under(roots)}; "
                        "give the raw KITTI folder with --raw-root)"
                    ),
                )
            )
    return frames


_cropped_intrinsics = cached_by_file_identity(maxsize=2048)(read_intrinsics_txt)


def _crop_offset(intrinsics: Path, raw: StereoCalibration) -> tuple[int, int]:
    """Top-left corner of the crop: the principal-point shift between the raw and cropped K."""
    K = _cropped_intrinsics(intrinsics)
    shift = np.array([raw.K[0, 2] - K[0, 2], raw.K[1, 2] - K[1, 2]])
    offset = np.rint(shift)
    if np.any(np.abs(shift - offset) > 1e-3) or np.any(offset < 0):
        raise InputError(intrinsics, f"principal point is not a whole-pixel crop of {raw.source} (shift {shift.tolist()})")
    return int(offset[0]), int(offset[1])


def _cropped_frames(root: Path, roots: list[Path]) -> list[FrameRecord]:
    folder = root / CROPPED
    frames = []
    for image in sorted((folder / "image").glob("*.png")):
        match = _CROPPED_NAME.match(image.stem)
        frame_id = f"{CROPPED}/{image.stem}"
        if match is None:
            frames.append(FrameRecord(frame_id, image, image, DepthImageHint(image), no_calibration,
                                      unavailable=f"{image}: name is not <drive>_image_<frame>_image_0X.png"))
            continue
        drive, date, number, cam = match["drive"], match["date"], match["frame"], match["cam"]
        hint = folder / "velodyne_raw" / f"{drive}_velodyne_raw_{number}_image_{cam}.png"
        gt = folder / "groundtruth_depth" / f"{drive}_groundtruth_depth_{number}_image_{cam}.png"
        intrinsics = folder / "intrinsics" / f"{image.stem}.txt"
        rights = [r / date / drive / "image_03" / "data" / f"{number}.png" for r in roots]
        right = _first_existing(rights)
        load_raw = _calibration_loader(roots, date)
        if cam == "03":
            unavailable = f"{image}: the reference view is the right camera (image_03); stereo needs image_02 as left"
        elif right is None:
            unavailable = (
                f"{rights[0]}: no right image (KITTI's val_selection_cropped has none; looked under "
                f"{_looked_under(roots)}: put the raw drive there or give --raw-root)"
            )
        else:
            unavailable = None
        frames.append(
            FrameRecord(
                id=frame_id,
                left=image,
                right=right or rights[0],
                hint=DepthImageHint(hint),
                calibration=lambda i=intrinsics, raw=load_raw: raw().with_intrinsics(_cropped_intrinsics(i), str(i)),
                gt=GroundTruth(gt) if gt.is_file() else None,
                right_crop=lambda i=intrinsics, raw=load_raw: _crop_offset(i, raw()),
                unavailable=unavailable,
            )
        )
    return frames


def list_frames(root: Path, options: LayoutOptions) -> list[FrameRecord]:
    for split in options.splits:
        if split != "all" and split not in SPLITS:
            raise unknown_split(NAME, split, SPLITS_HELP)
    wanted = SPLITS if options.wants_everything() else tuple(s for s in SPLITS if s in options.splits)
    roots = _raw_roots(root, options)
    frames: list[FrameRecord] = []
    for split in wanted:
        frames += _cropped_frames(root, roots) if split == CROPPED else _drive_frames(root, split, roots)
    return frames
