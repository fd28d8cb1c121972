"""MS2 (Multi-Spectral Stereo): the rectified RGB stereo pair with projected LiDAR depth.

Per sequence ``<seq>`` (e.g. ``_2021-08-13-16-08-46``): left/right images
``ROOT/sync_data/<seq>/rgb/img_{left,right}/<name>.png``, hint
``ROOT/proj_depth/<seq>/rgb/depth/<name>.png`` and ground truth
``ROOT/proj_depth/<seq>/rgb/depth_filtered/<name>.png`` (both uint16, metres x 256), calibration
``ROOT/sync_data/<seq>/calib.npy`` read per sequence (the authors' code applies the first
sequence's to all) with a restricted unpickler, see :func:`~sdgdepth_cli.io.calibration.read_ms2_calibration`.
Frame id ``<seq>/<stem>``.

Splits reproduce the SDG-Depth authors' frame selection (sequence lists, strides and seeded
subset), each list being the sequence's left images sorted by name:

- ``train``: the four training sequences' lists concatenated in :data:`TRAIN_SEQUENCES` order,
  then every third image of the concatenation (the stride runs across sequence boundaries);
- ``test``: every second image of :data:`TEST_SEQUENCE` (the authors' ``image_set='test'``,
  which their evaluation script scores);
- ``val``: of those n test frames, the ones whose index is among the first 300 of
  ``RandomState(1000).permutation(n)`` (the authors seed numpy's global legacy generator with
  1000: the same numbers), in their original order: 300 frames when the sequence has at least
  599 images (the authors' ``image_set='val'``, their validation during training);
- a sequence name: all its frames; ``all``: every frame found.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.datasets.options import ALL_SPLITS, LayoutOptions, unknown_split
from sdgdepth_cli.datasets.record import DepthImageHint, FrameRecord, GroundTruth
from sdgdepth_cli.io.calibration import read_ms2_calibration
from sdgdepth_cli.io.file_cache import cached_by_file_identity

NAME = "ms2"
TRAIN_SEQUENCES = ("_2021-08-06-11-23-45", "_2021-08-13-16-14-48", "_2021-08-13-16-31-10", "_2021-08-13-17-06-04")
TEST_SEQUENCE = "_2021-08-13-16-08-46"
TRAIN_STRIDE, TEST_STRIDE = 3, 2
VAL_FRAMES, VAL_SEED = 300, 1000
NAMED_SPLITS = ("train", "test", "val")
SPLITS_HELP = (
    "all, train (every 3rd frame of the 4 training sequences), test (every 2nd frame of "
    f"{TEST_SEQUENCE}), val (300 of those test frames, seeded as the authors), or a sequence name"
)

Frame = tuple[str, str]  # (sequence, image file name)


def _sequences(root: Path) -> list[str]:
    return sorted(p.parents[1].name for p in (root / "sync_data").glob("*/rgb/img_left") if p.is_dir())


def detect(root: Path) -> bool:
    return bool(_sequences(root))


def _image_names(root: Path, sequence: str) -> list[str]:
    return sorted(p.name for p in (root / "sync_data" / sequence / "rgb" / "img_left").glob("*.png"))


def val_indices(count: int) -> list[int]:
    """Indices (ascending) the authors keep of ``count`` test frames: the first
    :data:`VAL_FRAMES` of a permutation by the legacy generator seeded with :data:`VAL_SEED`."""
    return sorted(int(i) for i in np.random.RandomState(VAL_SEED).permutation(count)[:VAL_FRAMES])


def _require(root: Path, sequence: str, split: str, present: list[str]) -> list[Frame]:
    if sequence not in present:
        raise InputError(root / "sync_data" / sequence, f"sequence not found (split '{split}' needs it)")
    return [(sequence, name) for name in _image_names(root, sequence)]


def _select(root: Path, split: str, present: list[str]) -> list[Frame]:
    """The frames of one known ``--split`` value (see the module docstring)."""
    if split == ALL_SPLITS:
        return [(sequence, name) for sequence in present for name in _image_names(root, sequence)]
    if split == "train":
        return [frame for sequence in TRAIN_SEQUENCES for frame in _require(root, sequence, split, present)][::TRAIN_STRIDE]
    if split in ("test", "val"):
        test = _require(root, TEST_SEQUENCE, split, present)[::TEST_STRIDE]
        return test if split == "test" else [test[i] for i in val_indices(len(test))]
    return [(split, name) for name in _image_names(root, split)]


_calibration = cached_by_file_identity(maxsize=16)(read_ms2_calibration)


def list_frames(root: Path, options: LayoutOptions) -> list[FrameRecord]:
    present = _sequences(root)
    for split in options.splits:
        if split not in (ALL_SPLITS, *NAMED_SPLITS, *present):
            raise unknown_split(NAME, split, SPLITS_HELP)
    splits = (ALL_SPLITS,) if options.wants_everything() else options.splits
    chosen = sorted({frame for split in splits for frame in _select(root, split, present)})
    frames = []
    for sequence, name in chosen:
        images, depth = root / "sync_data" / sequence / "rgb", root / "proj_depth" / sequence / "rgb"
        calib = root / "sync_data" / sequence / "calib.npy"
        gt = depth / "depth_filtered" / name
        frames.append(
            FrameRecord(
                id=f"{sequence}/{Path(name).stem}",
                left=images / "img_left" / name,
                right=images / "img_right" / name,
                hint=DepthImageHint(depth / "depth" / name),
                calibration=lambda path=calib: _calibration(path),
                gt=GroundTruth(gt) if gt.is_file() else None,
            )
        )
    return frames
