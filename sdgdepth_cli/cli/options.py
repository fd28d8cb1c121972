"""Option definitions that several commands share, so they read, check and document alike.

The methods and layouts are literal here so that ``sdgdepth --help`` imports neither torch nor the
dataset code; tests check them against the baselines and the layouts. Presets and precisions come
from :mod:`sdgdepth_cli.model.config` and :mod:`sdgdepth_cli.runtime.precision`, which import no torch.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import click

from sdgdepth_cli.model.config import PRESETS
from sdgdepth_cli.runtime.precision import PRECISIONS

F = TypeVar("F", bound=Callable[..., Any])

METHOD_CHOICES = ("network", "lidar-nearest", "lidar-linear", "lidar-morphological", "image-guided", "stereo-guided",
                  "sgbm")
"""``infer --method``: the network, or a classical method of :data:`sdgdepth_cli.methods.classical.METHODS`."""
LAYOUT_CHOICES = ("auto", "kitti-completion", "ms2", "kitti-raw", "vkitti2", "generic", "middlebury")
_DEVICE = re.compile(r"^(auto|cpu|cuda|cuda:\d+)$")


class FiniteFloat(click.FloatRange):
    """``click.FloatRange`` that also refuses NaN and infinities (exit 2): NaN passes every range
    comparison, so ``--focal-baseline nan`` or ``--lr nan`` would otherwise reach the work."""

    name = "finite float"

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        number = super().convert(value, param, ctx)
        if number is not None and not math.isfinite(number):
            self.fail(f"{value!r} is not a finite number", param, ctx)
        return number


def out_folder_option(help: str, name: str = "out_dir", required: bool = True) -> Callable[[F], F]:
    """``--out DIR``: the folder a command writes into (the parameter ``name``; optional where
    ``required`` is False, then None when not given)."""
    return click.option("--out", name, required=required, default=None,
                        type=click.Path(file_okay=False, path_type=Path), help=help)


def seed_option(help: str) -> Callable[[F], F]:
    """``--seed N``: a non-negative seed, 0 by default."""
    return click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True, help=help)


def json_option(help: str = "Print a JSON summary on stdout; no progress bar.") -> Callable[[F], F]:
    return click.option("--json", "as_json", is_flag=True, help=help)


def _split_names(_ctx: click.Context, _param: click.Parameter, values: tuple[str, ...]) -> tuple[str, ...]:
    return tuple(part.strip() for value in values for part in value.split(",") if part.strip())


def split_option(help: str) -> Callable[[F], F]:
    """``--split NAME``, repeatable and comma-separated; the command receives a tuple of names."""
    return click.option("--split", "splits", multiple=True, metavar="NAME", callback=_split_names, help=help)


def layout_option(help: str) -> Callable[[F], F]:
    return click.option("--layout", type=click.Choice(LAYOUT_CHOICES), default="auto", show_default=True, help=help)


def _check_device(_ctx: click.Context, _param: click.Parameter, value: str) -> str:
    if not _DEVICE.match(value):
        raise click.BadParameter(f"{value!r} is not a device; use auto, cpu, cuda or cuda:N")
    return value


def device_option(help: str = "auto, cpu, cuda or cuda:N; auto picks this process's GPU if there is one."
                  ) -> Callable[[F], F]:
    return click.option("--device", default="auto", show_default=True, callback=_check_device, help=help)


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


def precision_option(help: str, choices: tuple[str, ...] = PRECISIONS) -> Callable[[F], F]:
    return click.option("--precision", type=click.Choice(choices), default="fp32", show_default=True, help=help)


def preset_option(help: str, default: str | None = None) -> Callable[[F], F]:
    return click.option("--preset", type=click.Choice(tuple(PRESETS)), default=default,
                        show_default=default is not None, help=help)


def parse_size(ctx: click.Context, param: click.Parameter, value: str) -> tuple[int, int]:
    """A ``--size HEIGHTxWIDTH`` callback: ``(height, width)``, each within what the commands handle."""
    match = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", value)
    if not match:
        raise click.BadParameter(f"{value!r} is not HEIGHTxWIDTH, e.g. 375x1242")
    height, width = int(match.group(1)), int(match.group(2))
    if not (16 <= height <= 4096 and 16 <= width <= 8192):
        raise click.BadParameter(f"{height}x{width} is out of range (16..4096 x 16..8192)")
    return height, width
