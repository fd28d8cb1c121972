"""Conversions ``sdgdepth convert`` performs: map formats, disparity <-> depth, checkpoints.

Map conversions take one file or a whole folder (searched recursively, layout mirrored in the
output folder). A bad file is reported and the others are still converted; every output is
written atomically.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from typing import Literal

import numpy as np

from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.io.files import check_regular_file
from sdgdepth_cli.io.manifest import ManifestEntry
from sdgdepth_cli.io.maps import MAP_SUFFIXES, MapKind, read_map, write_map
from sdgdepth_cli.io.output_paths import RESERVED_FOLDERS

WRITABLE_SUFFIXES = (".png", ".exr", ".npy")
Direction = Literal["disparity-to-depth", "depth-to-disparity"]


@dataclass
class ConvertResult:
    """Files written, files that failed (path, one-line reason), and hidden input files left
    unconverted (see :func:`map_files`)."""

    written: list[Path] = field(default_factory=list)
    failures: list[tuple[Path, str]] = field(default_factory=list)
    hidden: list[Path] = field(default_factory=list)


@dataclass(frozen=True)
class ConversionPlan:
    """The (input, output) pairs to convert, and the hidden map files that will not be."""

    pairs: list[tuple[Path, Path]]
    hidden: list[Path] = field(default_factory=list)


def map_files(root: Path) -> tuple[list[Path], list[Path]]:
    """Map files under ``root`` (any of :data:`MAP_SUFFIXES`, whatever the kind of file: a FIFO
    or a folder so named fails naming itself), sorted, and apart from them the hidden ones (a
    part of the path starts with a dot, as the temporaries of an interrupted write do), which are
    not converted but reported. The top-level folders ``infer`` keeps its other
    outputs in (``disparity/``, ``hint/``, ``confidence/``, ``preview/``, ``prepared/``) are
    left out: converting an ``infer`` output folder converts its depth maps; give
    ``DIR/disparity`` itself (``--kind disparity``) to convert those."""
    visible, hidden = [], []
    for path in sorted(root.rglob("*")):
        parts = path.relative_to(root).parts
        if path.suffix.lower() not in MAP_SUFFIXES or (len(parts) > 1 and parts[0] in RESERVED_FOLDERS):
            continue
        (hidden if any(part.startswith(".") for part in parts) else visible).append(path)
    return visible, hidden


def plan_conversion(source: Path, target: Path, to: str | None,
                    writable: tuple[str, ...] | None = None) -> ConversionPlan:
    """The (input, output) pairs. A file goes to ``target`` (its suffix picks the format) or,
    if ``target`` is a folder, into it; a folder's maps go to the same relative paths under
    ``target`` with the ``to`` suffix (default: unchanged). Outputs must end with one of
    ``writable`` (default: :data:`WRITABLE_SUFFIXES`). Raises InputError when a pair cannot be formed."""
    writable = writable or WRITABLE_SUFFIXES
    names = ", ".join(s.lstrip(".") for s in writable)
    suffix = None if to is None else "." + to.lstrip(".").lower()
    if suffix is not None and suffix not in writable:
        raise InputError(None, f"cannot write '{suffix}' files here (use {names})")
    if source.is_file():
        if target.is_dir() or not target.suffix:
            out_suffix = suffix or source.suffix.lower()
            target = target / (source.stem + out_suffix)
        elif suffix is not None and target.suffix.lower() != suffix:
            raise InputError(target, f"output suffix disagrees with --to {to}")
        if target.suffix.lower() not in writable:
            raise InputError(target, f"cannot write '{target.suffix}' files here (use {names})")
        if target.resolve() == source.resolve():
            raise InputError(target, f"is the input file {source} itself; write to another file")
        return ConversionPlan([(source, target)])
    if not source.is_dir():
        if source.exists():
            check_regular_file(source, "map file")  # a FIFO or a device: named as such
        raise InputError(source, "no such file or folder")
    if target.resolve().is_relative_to(source.resolve()):
        raise InputError(target, f"lies inside the input folder {source}: a rerun would convert its own outputs; "
                                 "write to a folder outside it")
    files, hidden = map_files(source)
    if not files:
        found = f" (only {len(hidden)} hidden ones, whose names start with a dot)" if hidden else ""
        raise InputError(source, f"no map files ({', '.join(MAP_SUFFIXES)}) in this folder{found}")
    pairs, inputs_of = [], {}
    for path in files:
        out_suffix = suffix or path.suffix.lower()
        if out_suffix not in writable:
            raise InputError(path, f"cannot write '{out_suffix}' files here; pass --to {names.replace(', ', ' or ')}")
        output = target / path.relative_to(source).with_suffix(out_suffix)
        if output in inputs_of:
            raise InputError(output, f"both {inputs_of[output]} and {path} would be written to this file; "
                                   "convert one of them on its own")
        inputs_of[output] = path
        pairs.append((path, output))
    return ConversionPlan(pairs, hidden)


def _convert(plan: ConversionPlan, read_kind: MapKind, write_kind: MapKind,
             transform: Callable[[Path, np.ndarray], np.ndarray] | None = None) -> ConvertResult:
    """Each pair's map read as ``read_kind``, transformed, written as ``write_kind``."""
    def one(source: Path, target: Path) -> None:
        values = read_map(source, read_kind)
        write_map(target, values if transform is None else transform(source, values), write_kind)

    return _convert_each(plan, one)


def _convert_each(plan: ConversionPlan, one: Callable[[Path, Path], None]) -> ConvertResult:
    """``one(source, target)`` for every pair of ``plan``; a pair that fails is reported and the
    others go on."""
    result = ConvertResult(hidden=list(plan.hidden))
    for source, target in plan.pairs:
        if source.resolve() == target.resolve():
            result.failures.append((source, "input and output are the same file"))
            continue
        try:
            one(source, target)
        except (InputError, OSError) as exc:
            result.failures.append((source, exc.problem if isinstance(exc, InputError) else str(exc)))
        else:
            result.written.append(target)
    return result


def convert_format(plan: ConversionPlan, kind: MapKind) -> ConvertResult:
    """Re-encode maps of ``kind`` (values unchanged up to each format's precision)."""
    return _convert(plan, kind, kind)


class Calibration:
    """focal [px] x baseline [m] for each file: one value for all, or per frame from a manifest
    (a file's id is its path below the input folder without suffix, as ``infer`` writes it)."""

    def __init__(self, focal_baseline: float | None = None,
                 entries: Sequence[ManifestEntry] | None = None, root: Path | None = None) -> None:
        if (focal_baseline is None) == (entries is None):
            raise ValueError("give either focal_baseline or manifest entries")
        if focal_baseline is not None and not focal_baseline > 0:
            raise InputError(None, f"focal x baseline must be positive, got {focal_baseline}")
        self._fixed = focal_baseline
        self._entries = list(entries or ())
        self._root = root

    def __call__(self, path: Path) -> float:
        if self._fixed is not None:
            return self._fixed
        entry = frame_of(path, self._entries, self._root)
        if entry is not None:
            return entry.focal_baseline
        if len({e.focal_baseline for e in self._entries}) == 1:
            return self._entries[0].focal_baseline
        raise InputError(path, "no frame of the manifest matches this file; name it <id>.<ext> "
                               "or give --focal and --baseline")


def frame_of(path: Path, entries: Sequence[ManifestEntry], root: Path | None) -> ManifestEntry | None:
    """The manifest entry a map file belongs to: the one whose id is the file's path below
    ``root`` without suffix (as ``infer`` writes it), else the only one whose id ends with the
    file's stem; None when neither finds one."""
    if root is not None and path.is_relative_to(root):
        frame_id = PurePosixPath(*path.relative_to(root).with_suffix("").parts).as_posix()
        exact = [e for e in entries if e.id == frame_id]
        if exact:
            return exact[0]
    matches = [e for e in entries if PurePosixPath(e.id).name == path.stem]
    return matches[0] if len(matches) == 1 else None


def convert_geometry(plan: ConversionPlan, direction: Direction, calibration: Calibration) -> ConvertResult:
    """Disparity maps (px) to depth maps (m) or back, with ``depth = focal x baseline / disparity``."""
    from sdgdepth_cli.core.geometry import depth_to_disparity, disparity_to_depth

    if direction == "disparity-to-depth":
        return _convert(plan, "disparity", "depth",
                        lambda path, values: disparity_to_depth(values, calibration(path)))
    return _convert(plan, "depth", "disparity",
                    lambda path, values: depth_to_disparity(values, calibration(path)))


CheckpointTarget = Literal["sdgdepth", "authors"]
#: Our files converted from the authors' keep the shapes of the published tensors our network
#: does not use, so that converting back gives a file the research code loads strictly.
UNUSED_SHAPES_KEY = "authors_unused_shapes"


@dataclass(frozen=True)
class CheckpointConversion:
    """What :func:`convert_checkpoint` wrote."""

    preset: str
    tensors: int
    note: str | None = None


def _unused_shapes(source: Path) -> dict[str, tuple[int, ...]]:
    """Shapes of the published-but-unused tensors in ``source`` (an authors' file, or ours
    converted from one); empty when the file has none."""
    import torch

    from sdgdepth_cli.model.checkpoints import UNUSED_AUTHORS_PREFIXES

    raw = torch.load(source, map_location="cpu", weights_only=True, mmap=True)
    if not isinstance(raw, dict):
        return {}
    if UNUSED_SHAPES_KEY in raw:
        return {key: tuple(shape) for key, shape in raw[UNUSED_SHAPES_KEY].items()}
    state = raw.get("model", raw.get("state_dict", raw))
    if not isinstance(state, dict):
        return {}
    return {key.removeprefix("module."): tuple(value.shape) for key, value in state.items()
            if key.removeprefix("module.").startswith(UNUSED_AUTHORS_PREFIXES) and hasattr(value, "shape")}


def convert_checkpoint(source: Path, target: Path, preset: str | None = None,
                       to: CheckpointTarget = "sdgdepth") -> CheckpointConversion:
    """Convert a checkpoint (ours, or the authors' ``.pth`` in any of its variants) to our
    format, recording the network's config and preset so ``infer`` needs no ``--preset``, or
    back to the authors' layout ``{"model": state_dict}``. The weights are checked by building
    the network from them first; :class:`InputError` for unusable weights."""
    import torch

    from sdgdepth_cli.io.atomic import atomic_path
    from sdgdepth_cli.model.checkpoints import (
        load_state,
        network_config,
        read_checkpoint,
        save_checkpoint,
        to_authors_state_dict,
    )
    from sdgdepth_cli.model.network import SDGDepthNet

    if source.resolve() == target.resolve():
        raise InputError(target, "output would overwrite the input checkpoint")
    checkpoint = read_checkpoint(source)
    name, config = network_config(checkpoint, preset, str(source))
    state = checkpoint.state
    load_state(SDGDepthNet(config), state, str(source))  # InputError if they do not fit
    unused = _unused_shapes(source)
    if to == "sdgdepth":
        save_checkpoint(target, state, config, name, {UNUSED_SHAPES_KEY: {k: list(v) for k, v in unused.items()}}
                        if unused else None)
        return CheckpointConversion(name, len(state))
    authors = to_authors_state_dict(state, unused)
    with atomic_path(target) as tmp:
        torch.save({"model": authors}, tmp)
    note = None if unused else ("the modules the network never uses (sparse_convolution, ...) are "
                                "not in this file; the research code loads it with --strict_resume 0")
    return CheckpointConversion(name, len(authors), note)


def convert_points(plan: ConversionPlan, entries: Sequence[ManifestEntry], root: Path | None,
                   in_lidar_frame: bool = False) -> ConvertResult:
    """Depth maps to coloured point clouds (binary PLY, :mod:`sdgdepth_cli.io.points`): focal
    length and principal point from each file's manifest entry (:func:`frame_of`), colours from
    its left image; in the LiDAR's frame with ``in_lidar_frame`` (the entry's ``T_cam_lidar``; a
    frame without one fails naming its file)."""
    from sdgdepth_cli.io.images import read_rgb
    from sdgdepth_cli.io.points import write_point_cloud

    def one(source: Path, target: Path) -> None:
        entry = frame_of(source, entries, root)
        if entry is None:
            raise InputError(source, "no frame of the manifest matches this file; name it <id>.<ext>")
        depth = read_map(source, "depth")
        left = read_rgb(entry.left)
        if left.shape[:2] != depth.shape:
            raise InputError(source, f"size {depth.shape[1]}x{depth.shape[0]} differs from frame {entry.id}'s "
                                     f"left image {left.shape[1]}x{left.shape[0]} (width x height)")
        transform = None
        if in_lidar_frame:
            if entry.T_cam_lidar is None:
                raise InputError(source, f"frame {entry.id} has no T_cam_lidar in the manifest (its calibration "
                                         f"gives no LiDAR): no LiDAR frame to put its points in")
            transform = np.array(entry.T_cam_lidar)
        write_point_cloud(target, depth, left, entry.focal_px, entry.principal_point, transform)

    return _convert_each(plan, one)
