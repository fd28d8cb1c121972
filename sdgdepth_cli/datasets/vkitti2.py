"""Virtual KITTI 2: ``Scene*/<variation>/frames/{rgb,depth}/Camera_{0,1}`` plus per-variation calibration.

Left = ``Camera_0/rgb_<n>.jpg``, right = ``Camera_1/rgb_<n>.jpg``, ground truth =
``frames/depth/Camera_0/depth_<n>.png`` (uint16 centimetres, 65535 = sky); hints are sampled
from the ground truth (``--hint-density``, ``--seed``) as in the SDG-Depth paper. Calibration per
frame from the variation's ``intrinsic.txt``/``extrinsic.txt``. Frame id ``<Scene>/<variation>/<n>``.
"""

from __future__ import annotations

from pathlib import Path

from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.datasets.options import LayoutOptions, unknown_split
from sdgdepth_cli.datasets.record import FrameRecord, GroundTruth, SampledHint
from sdgdepth_cli.io.calibration import StereoCalibration, read_vkitti2_calibration
from sdgdepth_cli.io.file_cache import cached_by_file_identity

NAME = "vkitti2"
# The SDG-Depth paper's split of the five scenes.
NAMED_SPLITS = {"train": ("Scene01", "Scene02"), "test": ("Scene06", "Scene18", "Scene20")}
SPLITS_HELP = "all, train (Scene01, Scene02), test (Scene06, Scene18, Scene20), a scene (Scene01), a variation (clone) or Scene01/clone"


def _variations(root: Path) -> list[Path]:
    return sorted(p.parents[2] for p in root.glob("Scene*/*/frames/rgb/Camera_0") if p.is_dir())


def detect(root: Path) -> bool:
    return bool(_variations(root))


_calibrations = cached_by_file_identity(maxsize=64)(read_vkitti2_calibration)


def _calibration_loader(variation: Path, frame: int):
    def load() -> StereoCalibration:
        table = _calibrations(variation / "intrinsic.txt", variation / "extrinsic.txt")
        if frame not in table:
            raise InputError(variation / "intrinsic.txt", f"no Camera_0 row for frame {frame}")
        return table[frame]

    return load


def _split_names(variation: Path) -> set[str]:
    scene = variation.parent.name
    names = {scene, variation.name, f"{scene}/{variation.name}"}
    return names | {split for split, scenes in NAMED_SPLITS.items() if scene in scenes}


def list_frames(root: Path, options: LayoutOptions) -> list[FrameRecord]:
    variations = _variations(root)
    known = set().union(*(_split_names(v) for v in variations)) | set(NAMED_SPLITS)
    for split in options.splits:
        if split != "all" and split not in known:
            raise unknown_split(NAME, split, SPLITS_HELP)
    frames: list[FrameRecord] = []
    for variation in variations:
        if not (options.wants_everything() or _split_names(variation) & set(options.splits)):
            continue
        rgb, depth = variation / "frames" / "rgb", variation / "frames" / "depth"
        for left in sorted((rgb / "Camera_0").glob("rgb_*.jpg")):
            number = left.stem.removeprefix("rgb_")
            frame_id = f"{variation.parent.name}/{variation.name}/{number}"
            gt = GroundTruth(depth / "Camera_0" / f"depth_{number}.png", "vkitti2_cm")
            frames.append(
                FrameRecord(
                    id=frame_id,
                    left=left,
                    right=rgb / "Camera_1" / left.name,
                    hint=SampledHint(gt, options.hint_density, options.seed, frame_id, options.hint_sampling),
                    calibration=_calibration_loader(variation, int(number)) if number.isdigit() else _bad_name(left),
                    gt=gt,
                )
            )
    return frames


def _bad_name(left: Path):
    def load() -> StereoCalibration:
        raise InputError(left, "name is not rgb_<frame number>.jpg")

    return load
