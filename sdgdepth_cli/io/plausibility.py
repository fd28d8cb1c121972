"""Ranges a stereo rig's numbers must fall in to be believed, and the one check that applies them.

A value that parses is not yet a value to use: JSON's ``true`` reads as 1.0 through ``float``,
and a focal length of 1e308 px or a baseline of 1e-30 m gives depth maps that are constant or
zero. Every calibration source (dataset files, manifests, command-line options) goes through
:func:`plausible`, so the same limits and the same message apply everywhere.
"""

from __future__ import annotations

import math
import numbers
from os import PathLike

from sdgdepth_cli.core.errors import InputError

FOCAL_RANGE_PX = (1.0, 100_000.0)
BASELINE_RANGE_M = (0.001, 10.0)
FOCAL_BASELINE_RANGE = (FOCAL_RANGE_PX[0] * BASELINE_RANGE_M[0], FOCAL_RANGE_PX[1] * BASELINE_RANGE_M[1])


def number(value: object, name: str, where: str | PathLike[str] | None) -> float:
    """``value`` as a finite float; :class:`InputError` for booleans, strings and other non-numbers."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise InputError(where, f"{name} must be a finite number, got {value!r}")
    return float(value)


def plausible(value: object, name: str, unit: str, limits: tuple[float, float],
              where: str | PathLike[str] | None) -> float:
    """``value`` as a float if it is a number within ``limits`` (inclusive), else :class:`InputError`
    naming ``where``, the value and the range."""
    result = number(value, name, where)
    low, high = limits
    if not low <= result <= high:
        raise InputError(where, f"{name} {result:g} {unit} is outside the plausible range {low:g} to {high:g} {unit}")
    return result
