"""``sdgdepth convert``: depth <-> disparity, map formats, and checkpoints."""

from __future__ import annotations

import json
from contextlib import AbstractContextManager, nullcontext
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import click

from sdgdepth_cli.cli.exit_codes import ExitCode, SomeFailed, exit_status_help
from sdgdepth_cli.cli.groups import option, option_group
from sdgdepth_cli.cli.options import FiniteFloat, json_option, preset_field
from sdgdepth_cli.io.plausibility import BASELINE_RANGE_M, FOCAL_RANGE_PX

if TYPE_CHECKING:  # imported lazily at run time, so that `sdgdepth --help` stays fast
    from sdgdepth_cli.convert.files import ConversionPlan, ConvertResult

MAP_FORMATS = ["png", "exr", "npy"]


@click.group(epilog=exit_status_help(ExitCode.SOME_FAILED))
def convert() -> None:
    """Convert maps between formats and units, and checkpoints between layouts.

    Map conversions take a file or a folder (converted recursively, layout mirrored); a bad
    file is reported and the others are converted (exit status 3 when some failed). Examples:

    \b
        sdgdepth convert format depth/ depth_exr/ --to exr
        sdgdepth convert depth-to-disparity depth/ disparity/ --manifest prepared/manifest.jsonl
        sdgdepth convert checkpoint model_kitti.pth weights/kitti.pt
    """


def _report(result: ConvertResult, as_json: bool) -> None:
    """Failures and hidden files left unconverted on stderr, the counts (or JSON) on stdout;
    :class:`SomeFailed` when some files failed."""
    for path, reason in result.failures:
        click.echo(f"{path}: {reason}", err=True)
    for path in result.hidden:
        click.echo(f"{path}: not converted: its name or a folder's starts with a dot (hidden); "
                   "rename it to convert it", err=True)
    if as_json:
        click.echo(json.dumps({"written": len(result.written), "failed": len(result.failures),
                               "hidden": len(result.hidden),
                               "failures": [{"path": str(p), "reason": r} for p, r in result.failures],
                               "hidden_files": [str(p) for p in result.hidden]}))
    else:
        hidden = f", {len(result.hidden)} hidden not converted" if result.hidden else ""
        click.echo(f"{len(result.written)} written, {len(result.failures)} failed{hidden}")
    if result.failures:
        raise SomeFailed(len(result.failures))


def _plan(source: Path, target: Path, to: str | None, writable: tuple[str, ...] | None = None) -> ConversionPlan:
    """The conversion plan; a target folder is made ready first (writable, no stale
    temporaries), and so is a single file's folder (a file in its way is fatal, not a failed file)."""
    from sdgdepth_cli.convert.files import plan_conversion
    from sdgdepth_cli.io.atomic import output_folder

    plan = plan_conversion(source, target, to, writable)
    if source.is_dir():
        output_folder(target)
    else:
        output_folder(plan.pairs[0][1].parent, clean_temporaries=False)  # the user's folder: leave its files alone
    return plan


def _locked(source: Path, target: Path) -> AbstractContextManager[object]:
    """While converting a folder, the target folder's lock, so that a second conversion into it
    fails at once; a single file's conversion writes one file atomically and locks nothing."""
    from sdgdepth_cli.io.folder_lock import folder_lock

    return folder_lock(target) if source.is_dir() else nullcontext()


_source = click.argument("source", type=click.Path(exists=True, path_type=Path))
_target = click.argument("target", type=click.Path(path_type=Path))

_json = json_option("Print a JSON summary on stdout.")


def _geometry_command(direction: str) -> click.Command:
    """The `disparity-to-depth` or `depth-to-disparity` subcommand (same options, opposite maps)."""
    kind_in, kind_out = direction.split("-to-")

    @click.command(direction, epilog=exit_status_help(ExitCode.SOME_FAILED), help=f"Convert {kind_in} maps (file or folder) to {kind_out} maps: "
                                   f"depth [m] = focal [px] x baseline [m] / disparity [px]. "
                                   f"Calibration from --manifest (per frame: a file's path below "
                                   f"SOURCE without suffix is its frame id) or --focal/--baseline.")
    @_source
    @_target
    @click.option("--manifest", type=click.Path(exists=True, dir_okay=False, path_type=Path),
                  help="manifest.jsonl of the frames (from sdgdepth prepare).")
    @click.option("--focal", type=FiniteFloat(*FOCAL_RANGE_PX), help="Focal length in pixels.")
    @click.option("--baseline", type=FiniteFloat(*BASELINE_RANGE_M), help="Stereo baseline in metres.")
    @click.option("--to", type=click.Choice(MAP_FORMATS), default=None,
                  help="Output format for folders (default: each input's); a file's TARGET suffix decides.")
    @_json
    def command(source: Path, target: Path, manifest: Path | None, focal: float | None,
                baseline: float | None, to: str | None, as_json: bool) -> None:
        from sdgdepth_cli.convert.files import Calibration, convert_geometry
        from sdgdepth_cli.io.manifest import read_manifest

        if (manifest is None) == (focal is None or baseline is None):
            raise click.UsageError("give either --manifest or both --focal and --baseline")
        if manifest is not None:
            calibration = Calibration(entries=read_manifest(manifest), root=source if source.is_dir() else None)
        else:
            calibration = Calibration(focal_baseline=focal * baseline)
        with _locked(source, target):
            _report(convert_geometry(_plan(source, target, to), direction, calibration), as_json)

    return command


@dataclass(frozen=True, kw_only=True)
class MapEncoding:
    """What the maps hold, and the format they are written in."""

    kind: str = option("kind", type=click.Choice(["depth", "disparity"]), default="depth",
                       help="What the maps hold (picks the EXR channel: Z for depth, D for disparity).")
    to: str | None = option("to", type=click.Choice(MAP_FORMATS), default=None,
                            help="Output format; needed for a folder (no default), for a file TARGET's suffix decides.")


@click.command("format", epilog=exit_status_help(ExitCode.SOME_FAILED))
@_source
@_target
@option_group(MapEncoding, "encoding")
@_json
def format_(source: Path, target: Path, encoding: MapEncoding, as_json: bool) -> None:
    """Re-encode depth or disparity maps: 16-bit PNG (x256) <-> float32 EXR <-> NPY.

    SOURCE is a map file (.png/.exr/.npy/.pfm) or a folder of them; TARGET is a file whose
    suffix picks the format, or a folder (then give --to).
    """
    from sdgdepth_cli.convert.files import convert_format

    if source.is_dir() and encoding.to is None:
        raise click.UsageError("converting a folder needs --to png, exr or npy")
    with _locked(source, target):
        _report(convert_format(_plan(source, target, encoding.to), encoding.kind), as_json)


@dataclass(frozen=True, kw_only=True)
class PointClouds:
    """The frames the clouds are made for, and the axes their points are given in."""

    manifest: Path = option("manifest", type=click.Path(exists=True, dir_okay=False, path_type=Path),
                            help="manifest.jsonl of the frames: focal length, principal point and the left image of each.")
    points_frame: str = option(
        "frame", type=click.Choice(("camera", "lidar")), default="camera",
        help="camera: the rectified left camera's axes; lidar: the LiDAR's, with each frame's T_cam_lidar from the "
             "manifest (prepare keeps it where the calibration has one).")


@click.command("depth-to-points", epilog=exit_status_help(ExitCode.SOME_FAILED))
@_source
@_target
@option_group(PointClouds, "clouds")
@_json
def depth_to_points(source: Path, target: Path, clouds: PointClouds, as_json: bool) -> None:
    """Turn depth maps (file or folder) into coloured point clouds, binary PLY (x, y, z in metres
    in the left camera: x right, y down, z forward; RGB from the left image; no point where the
    depth has no value). A file's path below SOURCE without suffix is its frame id. Without a
    principal point in the manifest the image centre is taken, and the file's header says so.

    \b
        sdgdepth convert depth-to-points depth/ clouds/ --manifest prepared/manifest.jsonl
    """
    from sdgdepth_cli.convert.files import convert_points
    from sdgdepth_cli.io.manifest import read_manifest

    entries = read_manifest(clouds.manifest)
    plan = _plan(source, target, "ply" if source.is_dir() else None, (".ply",))
    _report(convert_points(plan, entries, source if source.is_dir() else None, clouds.points_frame == "lidar"), as_json)


@dataclass(frozen=True, kw_only=True)
class CheckpointLayout:
    """The checkpoint written: our format with the preset it records, or the authors'."""

    preset: str | None = preset_field("Network configuration to record; default: the one in SOURCE, else 'official'.")
    to: str = option("to", type=click.Choice(["sdgdepth", "authors"]), default="sdgdepth",
                     help="sdgdepth: our format (preset recorded, infer needs no --preset); authors: {'model': "
                          "state_dict} as the authors save.")


@click.command("checkpoint", epilog=exit_status_help(ExitCode.SOME_FAILED))
@click.argument("source", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@_target
@option_group(CheckpointLayout, "layout")
def checkpoint(source: Path, target: Path, layout: CheckpointLayout) -> None:
    """Convert a checkpoint (the authors' .pth or ours) into our format, or back."""
    from sdgdepth_cli.convert.files import convert_checkpoint

    done = convert_checkpoint(source, target, layout.preset, layout.to)
    click.echo(f"{target}: {layout.to} checkpoint, preset {done.preset}, {done.tensors} tensors")
    if done.note:
        click.echo(f"note: {done.note}", err=True)


convert.add_command(_geometry_command("disparity-to-depth"))
convert.add_command(_geometry_command("depth-to-disparity"))
convert.add_command(format_)
convert.add_command(depth_to_points)
convert.add_command(checkpoint)
