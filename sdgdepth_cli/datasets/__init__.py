"""Dataset layouts: each turns a folder into a list of :class:`~sdgdepth_cli.datasets.record.FrameRecord`.

Layouts (see each module): ``kitti-completion``, ``ms2``, ``kitti-raw``, ``vkitti2``, ``generic``,
``middlebury``. Every
layout module has ``NAME``, ``SPLITS_HELP``, ``detect(root) -> bool`` and
``list_frames(root, options) -> list[FrameRecord]``; add a layout by writing such a module and
listing it in :data:`LAYOUTS`. :mod:`.prepare` turns a layout's frames into hint maps and a manifest.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.datasets import generic, kitti_completion, kitti_raw, middlebury, ms2, vkitti2
from sdgdepth_cli.datasets.options import LayoutOptions
from sdgdepth_cli.datasets.record import FrameRecord

# Detection order: most specific first (a depth-completion root also holds raw drives). MS2's
# sync_data/<seq>/rgb/img_left matches none of the other layouts' markers. Middlebury comes last: its
# markers are file names (im0.png, view1.png), which another layout's folder may hold too.
LAYOUTS = {module.NAME: module for module in (kitti_completion, ms2, kitti_raw, vkitti2, generic, middlebury)}
AUTO = "auto"


@dataclass(frozen=True)
class OpenedLayout:
    """The frames of a dataset folder, and which layout they were read as."""

    name: str
    detected: bool
    frames: list[FrameRecord]


def _check_root(root: Path) -> Path:
    if not root.is_dir():
        raise InputError(root, "not a folder" if root.exists() else "folder not found")
    return root


def detect_layout(root: str | Path) -> str:
    """The name of the first layout whose folder structure ``root`` has, or :class:`InputError`."""
    root = _check_root(Path(root))
    for name, module in LAYOUTS.items():
        if module.detect(root):
            return name
    raise InputError(
        root,
        "no known dataset layout here (expected KITTI depth completion train/val/val_selection_cropped, "
        "MS2 sync_data/<seq>/rgb/img_left, KITTI raw <date>/<drive>_sync with calib files, "
        "Virtual KITTI 2 Scene*/<variation>/frames, "
        "left/ + right/ + lidar/ + calib.json, or Middlebury scenes im0/im1/disp0GT.pfm or view<N>/disp<N>); "
        "name one with --layout",
    )


def open_layout(root: str | Path, layout: str = AUTO, options: LayoutOptions | None = None) -> OpenedLayout:
    """Enumerate the frames of ``root`` read as ``layout`` (``"auto"``: detected)."""
    root = _check_root(Path(root))
    options = options or LayoutOptions()
    detected = layout == AUTO
    name = detect_layout(root) if detected else layout
    if name not in LAYOUTS:
        raise InputError(None, f"unknown layout '{layout}' (use {AUTO}, {', '.join(LAYOUTS)})")
    return OpenedLayout(name, detected, LAYOUTS[name].list_frames(root, options))
