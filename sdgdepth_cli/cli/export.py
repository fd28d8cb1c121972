"""``sdgdepth export``: the network as an ONNX or TorchScript file for one frame size, checked against PyTorch."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import click

from sdgdepth_cli.cli.exit_codes import exit_status_help
from sdgdepth_cli.cli.groups import option, option_group
from sdgdepth_cli.cli.options import json_option, parse_size, preset_field, size_text

EXPORT_FORMATS = ("onnx", "torchscript")  # sdgdepth_cli.methods.exported.FORMATS, literal so --help imports no torch


def check_frames(manifest: Path, size: tuple[int, int]) -> list[tuple[Any, ...]]:
    """The frames of ``manifest`` as ``predict`` arguments; a frame of another size than ``size``
    raises :class:`~sdgdepth_cli.core.errors.InputError` naming it."""
    import torch

    from sdgdepth_cli.core.errors import InputError
    from sdgdepth_cli.inference.frames import load_frame
    from sdgdepth_cli.inference.runner import network_inputs
    from sdgdepth_cli.io.manifest import read_manifest

    frames = []
    for entry in read_manifest(manifest):
        if (entry.height, entry.width) != size:
            raise InputError(manifest, f"frame {entry.id} is {entry.height}x{entry.width}, the export "
                                       f"{size[0]}x{size[1]} (--size)")
        frame = load_frame(entry)
        frames.append(network_inputs([frame.left], [frame.right], [frame.hint_disparity],
                                     [entry.focal_baseline], torch.device("cpu"), 1.0))
    return frames


@dataclass(frozen=True, kw_only=True)
class ExportedNetwork:
    """The network exported: its weights and preset."""

    weights: Path | None = option("weights", type=click.Path(dir_okay=False, exists=True, path_type=Path),
                                  default=None, help="Checkpoint to export (default: the bundled weights of --preset).")
    preset: str | None = preset_field("Network configuration; default: the one recorded in the checkpoint, else "
                                      "'official' ('guided' without --weights), as for infer.")


@dataclass(frozen=True, kw_only=True)
class ExportFile:
    """The file written: its format, the frame size it takes, its name (whose suffix is the format's)."""

    fmt: str = option("format", type=click.Choice(EXPORT_FORMATS),
                      help="onnx (for onnxruntime, TensorRT; needs the onnx extra) or torchscript (C++, ROS nodes).")
    size: tuple[int, int] = option(
        "size", default=(375, 1242), text=size_text, callback=parse_size,
        help="Frame size HEIGHTxWIDTH the file takes; the graph pads it to the network's multiple of 128 (edge "
             "pixels repeated) and crops the maps back.")
    out_path: Path = option("out", type=click.Path(dir_okay=False, path_type=Path), help="File to write (.onnx or .pt).")

    def __post_init__(self) -> None:
        from sdgdepth_cli.methods.exported import SUFFIXES

        if self.out_path.suffix != SUFFIXES[self.fmt]:
            raise click.BadParameter(f"{self.fmt} files end in {SUFFIXES[self.fmt]}, not "
                                     f"{self.out_path.suffix or 'nothing'}", param_hint="'--out'")


@click.command(epilog=exit_status_help())
@option_group(ExportFile, "target")
@option_group(ExportedNetwork, "network")
@click.option("--check", "check_manifest", type=click.Path(dir_okay=False, exists=True, path_type=Path), default=None,
              help="Also compare on the frames of this manifest (from `sdgdepth prepare`; frames of --size).")
@json_option("Print a JSON summary on stdout.")
def export(target: ExportFile, network: ExportedNetwork, check_manifest: Path | None, as_json: bool) -> None:
    """Export the network for frames of --size as one file, run it once on a random frame (and on
    the frames of --check) beside PyTorch, and print the largest depth difference. A file that
    differs from PyTorch by more than 1 mm on more than 0.1 % of the pixels is not kept (exit 1).
    Run it with `sdgdepth infer --engine onnxruntime|torchscript --weights FILE`.

    \b
        sdgdepth prepare sample_data/kitti --out prepared
        sdgdepth export --format onnx --size 375x1242 --out guided.onnx --check prepared/manifest.jsonl
    """
    from sdgdepth_cli.cli.progress import DeferredProgress, ProgressObserver
    from sdgdepth_cli.convert.export import export_checked

    fmt, size, out_path = target.fmt, target.size, target.out_path
    frames = check_frames(check_manifest, size) if check_manifest is not None else []
    with DeferredProgress("frames", enabled=not as_json) as display:
        report = export_checked(network.weights, network.preset, size, fmt, out_path, frames, ProgressObserver(display))
    if as_json:
        click.echo(json.dumps(report.to_json()))
        return
    checked = f"a random frame and {len(frames)} of {check_manifest}" if frames else "a random frame"
    click.echo(f"{out_path}: {fmt}, preset {report.preset}, {size[0]}x{size[1]} frames, outputs {', '.join(report.outputs)}")
    click.echo(f"against PyTorch on {checked}: largest depth difference {report.largest_m:.2e} m, "
               f"{100 * report.share_within:.3f} % of the pixels within 1 mm")
