"""KITTI raw synced+rectified drives: ``<date>/<date>_drive_<NNNN>_sync/{image_02,image_03,velodyne_points}``.

ROOT may be the folder holding the date folders, a date folder, or a single drive folder; the
calibration files are always read from the drive folder's parent (the date folder). Hints are
the drive's Velodyne scans projected into camera 2; ground truth is taken from
``<drive>/proj_depth/groundtruth/image_02/<frame>.png`` when the depth-completion annotations
were unpacked into the drive folders. Frame id: ``<drive>/<frame>``.
"""

from __future__ import annotations

from pathlib import Path

from sdgdepth_cli.datasets.options import LayoutOptions, unknown_split
from sdgdepth_cli.datasets.record import FrameRecord, GroundTruth, PointCloudHint
from sdgdepth_cli.io.calibration import StereoCalibration, read_kitti_calibration
from sdgdepth_cli.io.file_cache import cached_by_file_identity

NAME = "kitti-raw"
SPLITS_HELP = "all, a date (2011_09_26) or a drive (2011_09_26_drive_0001_sync)"
CAM_TO_CAM = "calib_cam_to_cam.txt"
VELO_TO_CAM = "calib_velo_to_cam.txt"


def _is_drive(folder: Path) -> bool:
    return (folder / "image_02" / "data").is_dir() or (folder / "velodyne_points" / "data").is_dir()


def find_drives(root: Path) -> list[Path]:
    """Drive folders at, under, or two levels under ``root``, sorted."""
    if _is_drive(root):
        return [root]
    candidates = [p for p in root.glob("*") if p.is_dir()] + [p for p in root.glob("*/*") if p.is_dir()]
    return sorted(p for p in candidates if _is_drive(p))


def detect(root: Path) -> bool:
    return any((drive.parent / CAM_TO_CAM).is_file() for drive in find_drives(root))


@cached_by_file_identity(maxsize=64)
def cached_calibration(cam_to_cam: Path, velo_to_cam: Path | None) -> StereoCalibration:
    """Calibration files are shared by all frames of a date: read each pair once, and again after it changes."""
    return read_kitti_calibration(cam_to_cam, velo_to_cam)


def _selected(drive: Path, options: LayoutOptions) -> bool:
    return options.wants_everything() or drive.name in options.splits or drive.parent.name in options.splits


def list_frames(root: Path, options: LayoutOptions) -> list[FrameRecord]:
    drives = find_drives(root)
    known = {d.name for d in drives} | {d.parent.name for d in drives}
    for split in options.splits:
        if split != "all" and split not in known:
            raise unknown_split(NAME, split, SPLITS_HELP)
    frames: list[FrameRecord] = []
    for drive in drives:
        if not _selected(drive, options):
            continue
        images = drive / "image_02" / "data"
        scans = drive / "velodyne_points" / "data"
        stems = sorted({p.stem for p in images.glob("*.png")} | {p.stem for p in scans.glob("*.bin")})
        cam_to_cam, velo_to_cam = drive.parent / CAM_TO_CAM, drive.parent / VELO_TO_CAM
        for stem in stems:
            gt_path = drive / "proj_depth" / "groundtruth" / "image_02" / f"{stem}.png"
            frames.append(
                FrameRecord(
                    id=f"{drive.name}/{stem}",
                    left=images / f"{stem}.png",
                    right=drive / "image_03" / "data" / f"{stem}.png",
                    hint=PointCloudHint(scans / f"{stem}.bin", options.remove_see_through),
                    calibration=lambda c=cam_to_cam, v=velo_to_cam: cached_calibration(c, v),
                    gt=GroundTruth(gt_path) if gt_path.is_file() else None,
                )
            )
    return frames
