"""What ``infer`` writes for each frame, where, and in which encoding.

Layout under the output folder ``DIR`` (``<id>`` may contain ``/``, e.g. ``drive/0000000005``):

- ``DIR/<id>.png``: depth, uint16, metres x 256, 0 = no value (KITTI); ``DIR/<id>.exr``:
  float32 metres, channel ``Z``. Exactly the input image's size.
- ``DIR/disparity/<id>.png|.exr``: final disparity of the finest stereo stage, pixels
  (PNG x 256; EXR channel ``D``).
- ``DIR/hint/<id>.png|.exr``: the propagated (semi-dense) hint disparity, pixels, same encoding.
- ``DIR/confidence/<id>.png|.exr``: confidence of the propagated hint, 0..1 (PNG uint16
  x 65535; EXR float32 channel ``Y``).
- ``DIR/uncertainty/<id>.png|.exr``: the depth's standard deviation, metres, in the depth
  maps' encoding (:mod:`~sdgdepth_cli.inference.uncertainty`; at most 255 m, read as "or more").
- ``DIR/preview/<id>.jpg``: the left image beside the colour-mapped depth, for people.
- ``DIR/points/<id>.ply``: the depth as a coloured point cloud of the left camera, binary PLY
  (:mod:`sdgdepth_cli.io.points`); ``DIR/lidar-points/<id>.ply`` the same in the LiDAR's frame
  (frames whose calibration has ``T_cam_lidar``).

Every file is written through :mod:`sdgdepth_cli.io.atomic`, so a file under its final name is
complete; a frame counts as done when all its requested files exist and its record
(``DIR/.sdgdepth/infer/<id>.json``, :mod:`sdgdepth_cli.io.provenance`) says they were made from
the same input files, calibration, weights, preset, precision and scale.

The record also keeps the run's settings (:attr:`OutputSpec.settings`: method, weights, preset,
precision and scale as asked for, formats, extras), so the folder holds one run's maps only: a
frame redone, or kept under other settings, loses the files of the earlier run that this one does
not write (``--format exr`` then ``--format png`` leaves no EXR behind), and frames of another run
that this one does not cover are refused, or removed under ``--overwrite``
(:func:`check_other_runs`). ``score`` scores what the records vouch for, one run at a time.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.inference.frames import Frame, FrameFailure
from sdgdepth_cli.inference.preview import depth_preview
from sdgdepth_cli.io.images import write_image, write_rgb
from sdgdepth_cli.io.manifest import ManifestEntry
from sdgdepth_cli.io.maps import write_exr, write_map
from sdgdepth_cli.io.output_paths import EXTRAS, RESERVED_FOLDERS, frame_output_path
from sdgdepth_cli.io.points import write_point_cloud
from sdgdepth_cli.io.provenance import INFER_RECORDS, Records, as_recorded, differences, stamp

FORMATS = ("png", "exr")
SUFFIX_OF = {"preview": ".jpg", "points": ".ply", "lidar-points": ".ply"}
"""The extras written in one file format whatever ``--format`` is."""
CONFIDENCE_PNG_SCALE = 65535.0
#: Which network output each map comes from (the saved disparity is the final one, after DDC).
NETWORK_OUTPUT = {"depth": "depth", "disparity": "refined_disparity", "hint": "hint",
                  "confidence": "confidence"}


@dataclass(frozen=True)
class OutputSpec:
    """The files requested per frame: depth in ``formats``, plus the ``extras``; and what else the
    run that writes them was asked for (``made_with``), which with them makes its settings."""

    out_dir: Path
    formats: tuple[str, ...] = ("png",)
    extras: frozenset[str] = frozenset()
    made_with: Mapping[str, Any] = field(default_factory=dict)
    """The method, weights, preset, precision and scale the run was asked for (JSON-ready)."""
    max_uncertainty_m: float | None = None
    """Pixels whose depth's standard deviation exceeds this [m] get no value in every map."""
    mask_unsupported: bool = False
    """Pixels neither hints nor stereo support get no value in every map (:mod:`~sdgdepth_cli.inference.support`)."""

    def __post_init__(self) -> None:
        if not self.formats or set(self.formats) - set(FORMATS):
            raise ValueError(f"formats must be a non-empty subset of {FORMATS}, got {self.formats}")
        if set(self.extras) - set(EXTRAS):
            raise ValueError(f"extras must be a subset of {EXTRAS}, got {sorted(self.extras)}")

    @property
    def needs_uncertainty(self) -> bool:
        """Whether the maps need their standard deviation (saved, or masked by it)."""
        return "uncertainty" in self.extras or self.max_uncertainty_m is not None

    @property
    def masks(self) -> bool:
        """Whether pixels are masked (as too uncertain or unsupported)."""
        return self.max_uncertainty_m is not None or self.mask_unsupported

    @property
    def network_outputs(self) -> tuple[str, ...]:
        """The network outputs these files need (the preview needs only the depth)."""
        return ("depth", *(NETWORK_OUTPUT[e] for e in EXTRAS if e in self.extras and e in NETWORK_OUTPUT))

    def paths(self, frame_id: str) -> dict[tuple[str, str], Path]:
        """``{(map name, suffix): path}`` of every file requested for ``frame_id``.

        Raises :class:`InputError` for an id that could escape the output folder or that
        starts with one of :data:`RESERVED_FOLDERS`.
        """
        first = frame_id.split("/")[0]
        if first in RESERVED_FOLDERS and "/" in frame_id:
            raise InputError(None, f"frame id {frame_id!r} starts with '{first}/', a folder "
                                   f"infer uses for its own outputs; rename the frame")
        paths = {("depth", f".{fmt}"): frame_output_path(self.out_dir, frame_id, f".{fmt}")
                 for fmt in self.formats}
        for extra in EXTRAS:
            if extra not in self.extras:
                continue
            suffixes = (SUFFIX_OF[extra],) if extra in SUFFIX_OF else tuple(f".{f}" for f in self.formats)
            for suffix in suffixes:
                paths[(extra, suffix)] = frame_output_path(self.out_dir / extra, frame_id, suffix)
        return paths

    @property
    def settings(self) -> dict[str, Any]:
        """The run's settings as its records keep them: what tells its maps from another run's."""
        return as_recorded({**self.made_with, "formats": list(self.formats), "extras": sorted(self.extras)})

    @property
    def records(self) -> Records:
        """What each frame's files were made from (see :mod:`sdgdepth_cli.io.provenance`)."""
        return Records(self.out_dir, INFER_RECORDS)

    def verdict(self, frame_id: str, made_from: Mapping[str, Any]) -> str | None:
        """None when every requested file of ``frame_id`` exists and was made from ``made_from``;
        else why the frame must be (re)done."""
        return self.records.verdict(frame_id, made_from, self.paths(frame_id).values())

    def keep(self, frame_id: str, made_from: Mapping[str, Any]) -> None:
        """Make a done frame (:meth:`verdict` None) this run's: when its record holds other settings
        (fewer formats, another precision asked for that gave the same maps), remove the files this
        run does not ask for and record the rest under this run's settings."""
        record = self.records.read(frame_id)
        if record is not None and record.settings == self.settings:
            return
        paths = self.paths(frame_id).values()
        self.records.discard(frame_id, keep=paths)
        self.records.record(frame_id, made_from, paths, self.settings)


def frame_made_from(entry: ManifestEntry, made_with: Mapping[str, Any]) -> dict[str, Any]:
    """What one frame's outputs depend on: its input files and calibration, and ``made_with``
    (the weights, preset and precision of the run)."""
    made_from = {**made_with, "left": stamp(entry.left), "right": stamp(entry.right),
                 "hint_disparity": stamp(entry.hint_disparity), "focal_px": entry.focal_px,
                 "baseline_m": entry.baseline_m}
    if entry.T_cam_lidar is not None:  # the LiDAR-frame points move with it
        made_from["T_cam_lidar"] = [list(row) for row in entry.T_cam_lidar]
    return made_from


def check_outputs(spec: OutputSpec, entries: Sequence[ManifestEntry]) -> None:
    """Before any work: every id must make safe output names, and no output may be one of the
    run's own input files (an id ``hints/x_depth`` with ``--out`` the prepared folder would
    overwrite a hint). Raises :class:`InputError` naming the frame and the file."""
    if "lidar-points" in spec.extras:
        lacking = [entry.id for entry in entries if entry.T_cam_lidar is None]
        if lacking:
            raise InputError(None, f"--save lidar-points needs each frame's T_cam_lidar; frame {lacking[0]!r} "
                                   f"({len(lacking)} of {len(entries)}) has none (its calibration gives no LiDAR)")
    inputs: dict[Path, str] = {}
    for entry in entries:
        for path in (entry.left, entry.right, entry.hint_depth, entry.hint_disparity, entry.gt_depth):
            if path is not None:
                inputs.setdefault(Path(path).resolve(), entry.id)
    for entry in entries:
        for path in spec.paths(entry.id).values():
            if path.resolve() in inputs:
                raise InputError(path, f"output of frame {entry.id!r} would overwrite an input of frame "
                                       f"{inputs[path.resolve()]!r}; choose another --out")


def check_other_runs(spec: OutputSpec, entries: Sequence[ManifestEntry], overwrite: bool) -> list[str]:
    """Frames the folder holds maps of that no entry of this run is, made with other settings:
    with ``overwrite`` their files and records are removed and their ids returned; otherwise
    :class:`InputError` naming the folder (their maps would stay beside this run's)."""
    records = spec.records
    ours = {entry.id for entry in entries}
    others: dict[str, dict[str, Any]] = {}
    for frame_id in records.ids():
        if frame_id in ours:
            continue
        try:
            record = records.read(frame_id)
        except ValueError:
            record = None
        settings = record.settings if record is not None and isinstance(record.settings, dict) else {}
        if settings != spec.settings:
            others[frame_id] = settings
    if others and not overwrite:
        first, settings = next(iter(others.items()))
        raise InputError(spec.out_dir, f"holds the maps of {len(others)} other frame(s) of another infer run "
                                       f"({differences(settings, spec.settings)}; e.g. {first!r}); --overwrite "
                                       f"removes them, or choose another --out")
    for frame_id in others:
        records.discard(frame_id)
    return list(others)


def write_confidence(path: Path, confidence: np.ndarray) -> None:
    """Write a 0..1 confidence map atomically: PNG uint16 x 65535, or EXR float32 channel ``Y``."""
    values = np.clip(np.nan_to_num(np.asarray(confidence, np.float32)), 0.0, 1.0)
    if path.suffix == ".png":
        write_image(path, np.rint(values * CONFIDENCE_PNG_SCALE).astype(np.uint16))
    else:
        write_exr(path, "Y", values)


def _finish_and_write(spec: OutputSpec, frame: Frame, maps: dict[str, np.ndarray], made_from: Mapping[str, Any],
                      finish: Callable[[dict[str, np.ndarray]], Any] | None) -> Any:
    """One background job of :class:`OutputWriter`: ``finish(maps)``, then the frame's files; what ``finish`` returned."""
    finished = None if finish is None else finish(maps)
    write_frame_outputs(spec, frame, maps, made_from)
    return finished


def write_frame_outputs(spec: OutputSpec, frame: Frame, maps: dict[str, np.ndarray],
                        made_from: Mapping[str, Any]) -> None:
    """Write the requested files of one frame; ``maps`` holds float32 ``(H, W)`` network outputs
    by name (``depth`` m, ``disparity`` and ``hint`` px, ``confidence`` 0..1, and ``uncertainty`` m
    where :attr:`OutputSpec.needs_uncertainty`). The depth files
    are written last, so a frame whose depth exists has all its extras too; then the frame's
    record vouches for them as made from ``made_from`` by this run. The files of an earlier run
    of the frame that this one does not rewrite are removed first."""
    expected = (frame.entry.height, frame.entry.width)
    for name, values in maps.items():
        if values.shape != expected:
            raise RuntimeError(f"network output {name} has shape {values.shape}, expected {expected}")
    paths = spec.paths(frame.entry.id)
    spec.records.discard(frame.entry.id, keep=paths.values())
    for (name, suffix), path in sorted(paths.items(), key=lambda kv: kv[0][0] == "depth"):
        if name == "preview":
            write_rgb(path, depth_preview(frame.left, maps["depth"]))
        elif name == "confidence":
            write_confidence(path, maps["confidence"])
        elif name in ("points", "lidar-points"):
            transform = frame.entry.T_cam_lidar if name == "lidar-points" else None
            write_point_cloud(path, maps["depth"], frame.left, frame.entry.focal_px, frame.entry.principal_point,
                              None if transform is None else np.array(transform))
        elif name == "uncertainty":
            write_map(path, maps["uncertainty"], "depth")
        else:
            write_map(path, maps[NETWORK_OUTPUT[name]], "depth" if name == "depth" else "disparity")
    spec.records.record(frame.entry.id, made_from, paths.values(), spec.settings)


class OutputWriter:
    """Finish and write frames' outputs in background threads, at most ``max_pending`` frames
    queued, so the work after the network (the uncertainty and mask, encoding, disk writes)
    overlaps with the next batch's forward pass. ``on_done`` is called (from the calling thread, in
    submission order) with the frame id, a failure or None, and what the frame's ``finish`` returned."""

    def __init__(self, spec: OutputSpec, on_done: Callable[[str, FrameFailure | None, Any], None],
                 workers: int = 2, max_pending: int = 8) -> None:
        self._spec = spec
        self._on_done = on_done
        self._max_pending = max(1, max_pending)
        self._pending: deque[tuple[str, Future[None]]] = deque()
        self._pool = ThreadPoolExecutor(max_workers=max(1, workers),
                                        thread_name_prefix="sdgdepth-write")

    def submit(self, frame: Frame, maps: dict[str, np.ndarray], made_from: Mapping[str, Any],
               finish: Callable[[dict[str, np.ndarray]], Any] | None = None) -> None:
        """Queue one frame's files, ``finish(maps)`` (which may change the maps) run first in the
        same background job; blocks while ``max_pending`` frames are still being written."""
        self._pending.append((frame.entry.id, self._pool.submit(_finish_and_write, self._spec, frame, maps, made_from,
                                                                finish)))
        while len(self._pending) > self._max_pending:
            self._finish_oldest()
        while self._pending and self._pending[0][1].done():
            self._finish_oldest()

    def _finish_oldest(self) -> None:
        frame_id, future = self._pending.popleft()
        try:
            finished = future.result()
        except (InputError, OSError, RuntimeError, ValueError) as exc:
            self._on_done(frame_id, FrameFailure(frame_id, f"writing outputs failed: {exc}"), None)
        else:
            self._on_done(frame_id, None, finished)

    def finish(self) -> None:
        """Wait for every queued frame and report it."""
        while self._pending:
            self._finish_oldest()

    def close(self) -> None:
        """Stop: frames being written are completed (atomically), queued ones are dropped."""
        self._pool.shutdown(wait=True, cancel_futures=True)
