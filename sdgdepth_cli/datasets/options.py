"""Options shared by all dataset layouts."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from sdgdepth_cli.core.errors import InputError

ALL_SPLITS = "all"


@dataclass(frozen=True)
class LayoutOptions:
    """How to enumerate a dataset.

    Attributes:
        splits: split names to take (layout-specific, see each layout's ``SPLITS_HELP``);
            empty or ``("all",)`` = everything the layout finds.
        raw_root: where KITTI raw drives live when not under the dataset root (kitti-completion).
        hint_density: fraction of the image's pixels to keep as hints when hints are sampled
            from dense ground truth (vkitti2).
        seed: seed of that sampling.
        hint_sampling: ``"per-frame"`` (seeded by ``seed`` and the frame id) or ``"authors"`` (the
            SDG-Depth authors' draw, to reproduce their inputs exactly); see
            :class:`~sdgdepth_cli.datasets.record.SampledHint`.
        remove_see_through: drop LiDAR points the camera cannot see when projecting raw scans.
        hint_pattern: the pattern of hints drawn from dense ground truth (vkitti2, middlebury):
            ``"uniform"`` or ``"lines"`` (:mod:`~sdgdepth_cli.datasets.simulated_lidar`).
        focal_px, baseline_m: the calibration of Middlebury scenes whose folder has no ``calib.txt``.
        disparity_scale: what a Middlebury scene's PNG/PGM ground truth is divided by to give
            pixels, where its ``calib.txt`` does not say (PFM needs none).
    """

    splits: tuple[str, ...] = ()
    raw_root: Path | None = None
    hint_density: float = 0.05
    seed: int = 0
    remove_see_through: bool = True
    hint_sampling: str = "per-frame"
    hint_pattern: str = "uniform"
    focal_px: float | None = None
    baseline_m: float | None = None
    disparity_scale: float | None = None

    def wants_everything(self) -> bool:
        return not self.splits or ALL_SPLITS in self.splits


def unknown_split(layout: str, split: str, known: str) -> InputError:
    """The error for a ``--split`` value a layout does not know."""
    return InputError(None, f"unknown split '{split}' for layout {layout} (use {known})")
