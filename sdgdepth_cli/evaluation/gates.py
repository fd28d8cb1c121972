"""Accuracy gates for CI: conditions such as ``rmse>700`` or ``irmse@20-100>=3.5`` on summary metrics.

A condition names a metric key of :data:`sdgdepth_cli.evaluation.metrics.METRICS` (in its summary unit,
e.g. mm for ``rmse``), optionally ``@<range>`` for a ``--ranges`` entry, a comparison
(``> >= < <= == !=``) and a number. A condition that *holds* is a failure ("fail if ...").
"""

from __future__ import annotations

import math
import operator
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass

from sdgdepth_cli.evaluation.metrics import ALL_PIXELS, METRIC_BY_KEY, METRIC_KEYS

_OPERATORS: dict[str, Callable[[float, float], bool]] = {
    ">=": operator.ge,
    "<=": operator.le,
    "==": operator.eq,
    "!=": operator.ne,
    ">": operator.gt,
    "<": operator.lt,
}
_CONDITION = re.compile(r"^\s*([a-z0-9_]+)(?:@([0-9.]+-[0-9.]+))?\s*(>=|<=|==|!=|>|<)\s*([-+0-9.eE]+)\s*$")


@dataclass(frozen=True)
class Gate:
    """One parsed ``--fail-if`` condition."""

    text: str
    metric: str
    region: str
    op: str
    threshold: float

    def value_in(self, means: Mapping[str, Mapping[str, float]]) -> float:
        """The summary value this gate looks at (NaN when undefined, e.g. EPE without calibration)."""
        return means.get(self.region, {}).get(self.metric, math.nan)

    def fails(self, means: Mapping[str, Mapping[str, float]]) -> bool:
        """True when the condition holds. An undefined value fails too: a gate must not pass silently."""
        value = self.value_in(means)
        return math.isnan(value) or _OPERATORS[self.op](value, self.threshold)

    def explain(self, means: Mapping[str, Mapping[str, float]]) -> str:
        value = self.value_in(means)
        unit = METRIC_BY_KEY[self.metric].unit
        where = "" if self.region == ALL_PIXELS else f" over {self.region} m"
        shown = "undefined" if math.isnan(value) else f"{value:.6g} {unit}"
        return f"--fail-if {self.text}: {self.metric}{where} is {shown}"


def parse_gate(text: str, regions: tuple[str, ...] = (ALL_PIXELS,)) -> Gate:
    """Parse ``metric[@lo-hi] op number``; raises ValueError with a message for the user.

    >>> parse_gate("rmse>700")
    Gate(text='rmse>700', metric='rmse', region='all', op='>', threshold=700.0)
    """
    match = _CONDITION.match(text)
    if not match:
        raise ValueError(f"cannot parse {text!r}; expected e.g. 'rmse>700' or 'irmse@20-100>=3.5'")
    metric, region, op, number = match.groups()
    if metric not in METRIC_BY_KEY:
        raise ValueError(f"unknown metric {metric!r} in {text!r}; choose from {', '.join(METRIC_KEYS)}")
    region = region or ALL_PIXELS
    if region != ALL_PIXELS:
        lo, hi = region.split("-")
        region = f"{float(lo):g}-{float(hi):g}"
        if region not in regions:
            raise ValueError(f"range {region} in {text!r} is not one of --ranges ({', '.join(regions[1:]) or 'none'})")
    try:
        threshold = float(number)
    except ValueError:
        raise ValueError(f"bad number {number!r} in {text!r}") from None
    return Gate(text.strip(), metric, region, op, threshold)
