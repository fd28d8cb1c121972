"""Which scale each frame runs at: the user's request, the memory limit, the hinted disparities.

Decided per image size before the first frame (``--scale F``, ``--max-width W`` and, for
``--scale auto``, the largest scale whose estimated peak fits the memory limit); ``auto`` then
lowers a frame's scale further until its largest hinted disparity lies inside the network's
disparity range. A fixed scale is never changed: frames whose hints exceed the range are
counted, and the first one is reported once per run.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.inference.memory import estimate_peak_mib, largest_fitting_scale
from sdgdepth_cli.inference.scaling import SCALE_STEP, range_scale, scaled_size

Size = tuple[int, int]  # (height, width) px


def usable_disparity(max_disparity: int) -> int:
    """Largest disparity [px, at the size the network runs] a preset can return: its finest stage
    searches whole pixels at 1/2 resolution up to ``max_disparity / 2 - 1``."""
    return max_disparity - 2


@dataclass(frozen=True)
class ScaleRequest:
    """``infer --scale/--max-width``: ``scale`` in (0, 1], or None for ``auto``; ``max_width`` px."""

    scale: float | None = 1.0
    max_width: int | None = None

    def __post_init__(self) -> None:
        if self.scale is not None and not 0 < self.scale <= 1:
            raise ValueError(f"scale must be in (0, 1] or auto, got {self.scale}")
        if self.max_width is not None and self.max_width < 1:
            raise ValueError(f"max width must be at least 1 px, got {self.max_width}")

    @property
    def auto(self) -> bool:
        return self.scale is None

    def upper(self, width: int) -> float:
        """The scale asked for at ``width``: ``scale`` (1 for auto), lowered to keep ``max_width``."""
        scale = 1.0 if self.scale is None else self.scale
        if self.max_width is not None and width > self.max_width:
            scale = min(scale, self.max_width / width)
        return scale


@dataclass(frozen=True)
class ScalePlan:
    """The scale of every image size of a run and how frames may lower it (``auto``)."""

    request: ScaleRequest
    by_size: dict[Size, float]
    usable_disparity: int | None = None  # None: a method without a disparity range

    def record(self, size: Size) -> dict[str, object]:
        """What a frame's provenance records of its scale: nothing at scale 1 (as before scaling
        existed, so earlier outputs stay valid), else the scale and whether ``auto`` chose it."""
        scale = self.by_size[size]
        if self.request.auto:
            return {"scale": {"auto": True, "at_most": scale}}
        return {} if scale == 1 else {"scale": scale}

    def frame_scale(self, size: Size, hint_disparity: np.ndarray) -> tuple[float, float]:
        """``(scale to run at, scale that would bring the frame's hints inside the range)``."""
        scale = self.by_size[size]
        if self.usable_disparity is None or not np.any(hint_disparity > 0):
            return scale, 1.0
        fits = range_scale(float(hint_disparity.max()), self.usable_disparity)
        return (min(scale, fits) if self.request.auto else scale), fits


def plan_scales(request: ScaleRequest, sizes: Iterable[Size], preset: str | None, batch_size: int,
                limit_mib: float | None, max_disparity: int | None = None) -> ScalePlan:
    """Each size's scale: the request's; for ``auto`` the largest that fits ``limit_mib`` too
    (the smallest step where none does: :func:`check_memory` refuses it)."""
    by_size = {}
    for height, width in set(sizes):
        scale = request.upper(width)
        if request.auto and limit_mib is not None:
            scale = largest_fitting_scale(preset, height, width, batch_size, limit_mib, scale) or SCALE_STEP
        by_size[(height, width)] = scale
    return ScalePlan(request, by_size, None if max_disparity is None else usable_disparity(max_disparity))


def check_memory(plan: ScalePlan, sizes: Iterable[Size], preset: str | None, batch_size: int,
                 limit_mib: float | None) -> None:
    """Refuse, before the first frame, a run whose estimated peak for one batch of any of ``sizes``
    exceeds ``limit_mib``: :class:`InputError` naming the size and a ``--scale`` that fits."""
    if limit_mib is None:
        return
    for height, width in sorted(set(sizes)):
        scale = plan.by_size[(height, width)]
        estimate = estimate_peak_mib(preset, *scaled_size(height, width, scale), batch_size)
        if estimate is None or estimate <= limit_mib:
            continue
        fits = largest_fitting_scale(preset, height, width, batch_size, limit_mib, scale)
        advice = (f"--scale {fits:g} fits" if fits is not None
                  else "no --scale fits; lower --batch-size or raise --memory-limit")
        raise InputError("--scale", f"one batch of {batch_size} {height}x{width} frame(s) at scale {scale:g} needs "
                                    f"about {estimate / 1024:.2f} GiB with preset {preset}, more than the "
                                    f"{limit_mib / 1024:.2f} GiB available; {advice}")
