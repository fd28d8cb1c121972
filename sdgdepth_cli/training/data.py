"""Training and validation samples from a frame manifest.

Each sample is a dict of tensors: ``left``, ``right`` ``(3, H, W)`` float RGB 0..255, ``hint``
``(1, H, W)`` sparse disparity [px] (0 = none), ``gt_disparity`` ``(1, H, W)`` [px] (0 = none,
from ``focal_baseline / gt_depth``), ``focal_baseline`` () [px m]. Training samples are augmented
and cropped; the random draws of sample ``i`` in epoch ``e`` come from the seed ``(seed, e, i)``,
so a run, and a resumed run, sees exactly the same data. Samples for self-supervised adaptation
(:class:`TrainingFrames` with ``hold_out``) have no ``gt_disparity``, never read a ground-truth
file, and carry ``hidden_hint``, the hints hidden from ``hint``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset

from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.datasets.simulated_lidar import simulated_hints
from sdgdepth_cli.io.files import check_regular_file
from sdgdepth_cli.io.images import read_rgb
from sdgdepth_cli.io.manifest import ManifestEntry, read_manifest
from sdgdepth_cli.io.maps import read_map
from sdgdepth_cli.training.augment import AugmentConfig, Frame, augment
from sdgdepth_cli.training.self_supervised import hide_hints
from sdgdepth_cli.training.sensor import SensorConfig, sensor_nuisances

UNCHANGED_VIEWS = AugmentConfig(brightness=0.0, contrast=0.0, saturation=(1.0, 1.0), hue=0.0, asymmetric_prob=0.0,
                                eraser_prob=0.0, occlusion_prob=0.0)
"""Crops only: the views keep their pixels, as the photometric loss of adaptation needs."""


def disparity_from_depth(depth: np.ndarray, focal_baseline: float) -> np.ndarray:
    """``focal_baseline / depth`` [px] where depth > 0, else 0; float32 (H, W)."""
    out = np.zeros_like(depth, dtype=np.float32)
    valid = depth > 0
    out[valid] = focal_baseline / depth[valid]
    return out


def load_frame(entry: ManifestEntry, with_gt: bool = True) -> Frame:
    """Read one manifest frame; every map must have the left image's size. Without ``with_gt``
    the ground truth is not read (its map is all 0)."""
    if with_gt and entry.gt_depth is None:
        raise InputError(entry.id, "frame has no gt_depth in the manifest (training needs ground truth)")
    left, right = read_rgb(entry.left), read_rgb(entry.right)
    hint = read_map(entry.hint_disparity, kind="disparity")
    if with_gt:
        gt = disparity_from_depth(read_map(entry.gt_depth, kind="depth"), entry.focal_baseline)
    else:
        gt = np.zeros(hint.shape, np.float32)
    for path, array in ((entry.right, right), (entry.hint_disparity, hint), (entry.gt_depth, gt)):
        if array.shape[:2] != left.shape[:2]:
            raise InputError(path, f"size {array.shape[1]}x{array.shape[0]} differs from the left image's "
                                   f"{left.shape[1]}x{left.shape[0]}")
    return Frame(left, right, hint, gt)


def frame_tensors(frame: Frame, focal_baseline: float) -> dict[str, torch.Tensor]:
    """A :class:`Frame` as the network's input tensors (see the module docstring)."""
    image = lambda x: torch.from_numpy(np.ascontiguousarray(x)).permute(2, 0, 1).float()  # noqa: E731
    plane = lambda x: torch.from_numpy(np.ascontiguousarray(x, dtype=np.float32))[None]  # noqa: E731
    return {"left": image(frame.left), "right": image(frame.right), "hint": plane(frame.hint),
            "gt_disparity": plane(frame.gt_disparity),
            "focal_baseline": torch.tensor(focal_baseline, dtype=torch.float32)}


def read_training_manifest(path: str | Path, with_gt: bool = True) -> list[ManifestEntry]:
    """The manifest's frames; an empty manifest, or (``with_gt``) one without ground truth, is an
    input error. Without ``with_gt`` ground-truth files are neither needed nor looked at."""
    entries = read_manifest(path)
    if not entries:
        raise InputError(path, "manifest lists no frames")
    missing = [e.id for e in entries if e.gt_depth is None]
    if with_gt and missing:
        raise InputError(path, f"{len(missing)} frame(s) without gt_depth (first: {missing[0]}); training needs ground truth")
    # Checked up front: a missing file would otherwise stop the run mid-epoch, or at its first validation.
    for entry in entries:
        roles = (("left", entry.left), ("right", entry.right), ("hint_disparity", entry.hint_disparity))
        for role, file in roles + ((("gt_depth", entry.gt_depth),) if with_gt else ()):
            if not Path(file).exists():
                raise InputError(file, f"file not found ({role} of frame {entry.id} in {path})")
            check_regular_file(file, f"{role} of frame {entry.id} in {path}")
    return entries


REDRAWN_HINT_DENSITY = (0.02, 0.08)
"""The share of a sample's pixels that redrawn hints cover, drawn per sample (the real-scene
benchmarks use 4-5 %)."""


@dataclass(frozen=True)
class SampleDraws:
    """What each training sample draws beyond the authors' augmentation: ``repeat`` samples per
    frame an epoch, hints redrawn from the ground truth in one of ``hint_patterns`` (empty: the
    manifest's), and with ``vertical_flip`` half of them upside down."""

    repeat: int = 1
    hint_patterns: tuple[str, ...] = ()
    vertical_flip: bool = False

    def apply(self, frame: Frame, rng: np.random.Generator) -> Frame:
        """``frame`` with its hints redrawn and turned over, as drawn from ``rng``."""
        hint = frame.hint
        if self.hint_patterns:
            pattern = self.hint_patterns[int(rng.integers(len(self.hint_patterns)))]
            hint = simulated_hints(frame.gt_disparity, pattern, float(rng.uniform(*REDRAWN_HINT_DENSITY)), rng)
        frame = Frame(frame.left, frame.right, hint, frame.gt_disparity)
        if self.vertical_flip and rng.random() < 0.5:
            frame = Frame(*(np.ascontiguousarray(part[::-1]) for part in (frame.left, frame.right, frame.hint,
                                                                         frame.gt_disparity)))
        return frame


class TrainingFrames(Dataset):
    """Augmented, cropped samples of a manifest's frames (crop ``(h, w)``, multiples of the network's);
    with ``sensor`` also the simulated sensor nuisances of :mod:`.sensor` (hint pattern included),
    then ``draws`` (:class:`SampleDraws`). With ``hold_out`` in (0, 1): samples for self-supervision,
    without ground truth, that share of the hints hidden from ``hint`` and given as ``hidden_hint``."""

    def __init__(self, entries: list[ManifestEntry], crop: tuple[int, int], seed: int = 0,
                 augment_config: AugmentConfig = AugmentConfig(), sensor: SensorConfig | None = None,
                 hold_out: float | None = None, draws: SampleDraws = SampleDraws()) -> None:
        small = [e for e in entries if e.height < crop[0] or e.width < crop[1]]
        if small:
            e = small[0]
            raise InputError(e.left, f"frame {e.id} is {e.height}x{e.width} (height x width), smaller than "
                                     f"the crop {crop[0]}x{crop[1]}")
        self.entries = entries
        self.crop = crop
        self.seed = seed
        self.epoch = 0
        self.augment_config = augment_config
        self.sensor = sensor
        self.hold_out = hold_out
        self.draws = draws
        if draws.hint_patterns and hold_out is not None:
            raise ValueError("hints redrawn from ground truth need ground truth, which self-supervision never reads")

    def set_epoch(self, epoch: int) -> None:
        """Select the random draws of ``epoch`` (call before iterating)."""
        self.epoch = epoch

    def __len__(self) -> int:
        return len(self.entries) * self.draws.repeat

    def __getitem__(self, index: int) -> dict[str, torch.Tensor]:
        entry = self.entries[index % len(self.entries)]
        rng = np.random.default_rng([self.seed, self.epoch, index])
        frame = augment(load_frame(entry, with_gt=self.hold_out is None), self.crop, rng, self.augment_config)
        if self.sensor is not None:
            frame = sensor_nuisances(frame, rng, self.sensor)
        frame = self.draws.apply(frame, rng)
        if self.hold_out is None:
            return frame_tensors(frame, entry.focal_baseline)
        visible, hidden = hide_hints(frame.hint, self.hold_out, rng)
        sample = frame_tensors(Frame(frame.left, frame.right, visible, frame.gt_disparity), entry.focal_baseline)
        del sample["gt_disparity"]
        sample["hidden_hint"] = torch.from_numpy(hidden)[None]
        return sample


class ValidationFrames(Dataset):
    """Whole, unaugmented frames; also returns the ground-truth depth ``gt_depth`` ``(1, H, W)`` [m]."""

    def __init__(self, entries: list[ManifestEntry]) -> None:
        self.entries = entries

    def __len__(self) -> int:
        return len(self.entries)

    def __getitem__(self, index: int) -> dict[str, torch.Tensor]:
        entry = self.entries[index]
        sample = frame_tensors(load_frame(entry), entry.focal_baseline)
        sample["gt_depth"] = torch.from_numpy(read_map(entry.gt_depth, kind="depth"))[None]
        return sample
