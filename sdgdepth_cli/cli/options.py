"""Option definitions that several commands share, so they read, check and document alike.

The ``*_field`` functions make fields of option groups (:mod:`sdgdepth_cli.cli.groups`), the
``*_option`` ones options a command takes on its own (those with no default to keep).
The methods and layouts are literal here so that ``sdgdepth --help`` imports neither torch nor the
dataset code; tests check them against the baselines and the layouts. Presets and precisions come
from :mod:`sdgdepth_cli.model.config` and :mod:`sdgdepth_cli.runtime.precision`, which import no torch.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Iterable
from dataclasses import MISSING, dataclass
from pathlib import Path
from typing import Any

import click

from sdgdepth_cli.cli.groups import F, option
from sdgdepth_cli.model.config import PRESETS
from sdgdepth_cli.runtime.precision import PRECISIONS

METHOD_CHOICES = ("network", "lidar-nearest", "lidar-linear", "lidar-morphological", "image-guided", "stereo-guided",
                  "sgbm")
"""``infer --method``: the network, or a classical method of :data:`sdgdepth_cli.methods.classical.METHODS`."""
LAYOUT_CHOICES = ("auto", "kitti-completion", "ms2", "kitti-raw", "vkitti2", "generic", "middlebury")
HINT_PATTERNS = ("uniform", "lines")
"""``datasets.simulated_lidar.HINT_PATTERNS``, literal: ``--help`` imports no dataset code (a test checks)."""
CROP_MULTIPLE = 128
"""What a training crop's sides must be multiples of: the padding multiple of the network
(``ModelConfig.size_multiple``, itself a multiple of 128), known here without importing torch."""
_DEVICE = re.compile(r"^(auto|cpu|cuda|cuda:\d+)$")
_FOLDER = click.Path(file_okay=False, path_type=Path)


class FiniteFloat(click.FloatRange):
    """``click.FloatRange`` that also refuses NaN and infinities (exit 2): NaN passes every range
    comparison, so ``--focal-baseline nan`` or ``--lr nan`` would otherwise reach the work."""

    name = "finite float"

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        number = super().convert(value, param, ctx)
        if number is not None and not math.isfinite(number):
            self.fail(f"{value!r} is not a finite number", param, ctx)
        return number


def out_folder_option(help: str, name: str) -> Callable[[F], F]:
    """``--out DIR``: the folder a command writes into, its parameter ``name``."""
    return click.option("--out", name, required=True, default=None, type=_FOLDER, help=help)


def out_field(help: str, required: bool = True) -> Any:
    """``--out DIR``: the folder a command writes into (None when not given, where not ``required``)."""
    return option("out", default=MISSING if required else None, type=_FOLDER, help=help)


def seed_field(help: str) -> Any:
    """``--seed N``: a non-negative seed, 0 by default."""
    return option("seed", type=click.IntRange(min=0), default=0, help=help)


def workers_field() -> Any:
    """``--workers N``: the data-loading worker processes of a training run (0: none)."""
    return option("workers", type=click.IntRange(min=0), default=0, help="Data-loading worker processes.")


def jobs_option(help: str) -> Callable[[F], F]:
    """``--jobs N``: worker processes (None: one per core)."""
    return click.option("--jobs", type=click.IntRange(min=1), default=None, help=help)


def json_option(help: str = "Print a JSON summary on stdout; no progress bar.") -> Callable[[F], F]:
    return click.option("--json", "as_json", is_flag=True, help=help)


def _split_names(_ctx: click.Context, _param: click.Parameter, values: tuple[str, ...]) -> tuple[str, ...]:
    return tuple(part.strip() for value in values for part in value.split(",") if part.strip())


def split_field(help: str) -> Any:
    """``--split NAME``, repeatable and comma-separated: a tuple of names (empty: all)."""
    return option("split", default=(), multiple=True, metavar="NAME", callback=_split_names, help=help)


def layout_field(help: str) -> Any:
    """``--layout NAME``: a dataset layout, ``auto`` by default."""
    return option("layout", type=click.Choice(LAYOUT_CHOICES), default="auto", help=help)


def _check_device(_ctx: click.Context, _param: click.Parameter, value: str) -> str:
    if not _DEVICE.match(value):
        raise click.BadParameter(f"{value!r} is not a device; use auto, cpu, cuda or cuda:N")
    return value


def device_field(help: str = "auto, cpu, cuda or cuda:N; auto picks this process's GPU if there is one.") -> Any:
    """``--device``: auto, cpu, cuda or cuda:N."""
    return option("device", default="auto", callback=_check_device, help=help)


def _use_threads(_ctx: click.Context, _param: click.Parameter, value: int | None) -> None:
    from sdgdepth_cli.runtime.threads import use_threads

    used = use_threads(value)
    if value is not None and used < value:
        click.echo(f"warning: --threads {value} is more than the {used} cores this process may use; "
                   f"computing with {used}", err=True)


def threads_option() -> Callable[[F], F]:
    """``--threads N``: the CPU threads of torch and OpenCV, set as soon as the option is parsed."""
    return click.option("--threads", type=click.IntRange(min=1), default=None, expose_value=False, callback=_use_threads,
                        metavar="N", help="CPU threads to compute with (default: the cores this process may use).")


def precision_field(help: str, choices: tuple[str, ...] = PRECISIONS) -> Any:
    """``--precision``: one of ``choices``, fp32 by default."""
    return option("precision", type=click.Choice(choices), default="fp32", help=help)


def preset_field(help: str, default: str | None = None) -> Any:
    """``--preset NAME``: a network preset (None: the checkpoint's, where ``default`` is None)."""
    return option("preset", type=click.Choice(tuple(PRESETS)), default=default, help=help)


@dataclass(frozen=True, kw_only=True)
class DatasetFolder:
    """How a dataset folder given as INPUT is read: as ``sdgdepth prepare`` would, into the output folder."""

    layout: str = layout_field("Dataset folder INPUT: its layout (as `sdgdepth prepare --layout`).")
    splits: tuple[str, ...] = split_field("Dataset folder INPUT: part(s) to take, as `sdgdepth prepare --split`.")


def size_text(size: tuple[int, int]) -> str:
    """``(height, width)`` as the command line writes it: ``HEIGHTxWIDTH``."""
    return f"{size[0]}x{size[1]}"


def parse_size(ctx: click.Context, param: click.Parameter, value: str) -> tuple[int, int]:
    """A ``--size HEIGHTxWIDTH`` callback: ``(height, width)``, each within what the commands handle."""
    match = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", value)
    if not match:
        raise click.BadParameter(f"{value!r} is not HEIGHTxWIDTH, e.g. 375x1242")
    height, width = int(match.group(1)), int(match.group(2))
    if not (16 <= height <= 4096 and 16 <= width <= 8192):
        raise click.BadParameter(f"{height}x{width} is out of range (16..4096 x 16..8192)")
    return height, width


def parse_crop(_ctx: click.Context, _param: click.Parameter, text: str | None) -> tuple[int, int] | None:
    """A ``--crop HEIGHTxWIDTH`` callback (train, adapt): ``(height, width)``, both positive multiples
    of :data:`CROP_MULTIPLE`; None when not given."""
    if text is None:
        return None
    h, sep, w = text.lower().partition("x")
    try:
        crop = (int(h), int(w))
    except ValueError:
        crop = (0, 0)
    if not sep or min(crop) <= 0:
        raise click.BadParameter(f"expected HEIGHTxWIDTH in pixels, e.g. 256x512, got {text!r}")
    if crop[0] % CROP_MULTIPLE or crop[1] % CROP_MULTIPLE:
        raise click.BadParameter(f"height {crop[0]} and width {crop[1]} must both be multiples of "
                                 f"{CROP_MULTIPLE}, e.g. 256x512")
    return crop


def names_text(names: Iterable[object]) -> str:
    """Names (or numbers) as the command line writes them: comma-separated."""
    return ",".join(map(str, names))
