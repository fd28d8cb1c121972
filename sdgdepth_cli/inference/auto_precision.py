"""``infer --precision auto``: bf16 only where, on this machine, it is both faster than fp32 and
within :data:`MAX_DRIFT` of its depth; else fp32. A CPU without bf16 kernels
(:func:`~sdgdepth_cli.runtime.precision.has_native_kernels`) keeps fp32 without trying bf16.

Decided once per run, on its first batch: each candidate runs twice and the second (warm) call
is timed, so one-time costs (kernel selection, allocation) count for neither. That batch's
outputs come from the chosen precision.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import torch

from sdgdepth_cli.runtime.precision import has_native_kernels

CANDIDATES = ("fp32", "bf16")
MAX_DRIFT = 0.01
"""Largest mean relative depth difference |bf16 - fp32| / fp32 at which bf16 is taken."""


@dataclass(frozen=True)
class PrecisionChoice:
    """What ``auto`` chose, and from what: warm seconds per forward pass of each candidate (inf
    where it failed) and bf16's mean relative depth difference from fp32."""

    precision: str
    seconds: dict[str, float]
    drift: float

    def describe(self) -> str:
        """One line for the run's summary: ``bf16 (auto: T1 s vs fp32 T2 s, depth within R %)``, with the
        times and the mean relative difference it found."""
        if math.isinf(self.seconds["bf16"]):
            return f"{self.precision} (auto: no usable bf16 on this device; fp32 {self.seconds['fp32']:.3g} s per batch)"
        return (f"{self.precision} (auto: bf16 {self.seconds['bf16']:.3g} s vs fp32 {self.seconds['fp32']:.3g} s "
                f"per batch, bf16 depth {100 * self.drift:.3g} % from fp32)")


def timed_predict(model: Any, inputs: Sequence[torch.Tensor], precision: str) -> tuple[float, dict[str, torch.Tensor]]:
    """Seconds of a warm ``model.predict`` call in ``precision`` (after one untimed call), and its outputs."""
    model.predict(*inputs, precision=precision)
    if model.device.type == "cuda":
        torch.cuda.synchronize(model.device)
    start = time.perf_counter()
    outputs = model.predict(*inputs, precision=precision)
    if model.device.type == "cuda":
        torch.cuda.synchronize(model.device)
    return time.perf_counter() - start, outputs


def depth_drift(reference: torch.Tensor, other: torch.Tensor) -> float:
    """Mean of ``|other - reference| / reference`` over pixels with a reference depth (inf when
    ``other`` is not finite there)."""
    valid = torch.isfinite(reference) & (reference > 0)
    if not bool(valid.any()):
        return 0.0
    relative = ((other - reference).abs() / reference)[valid]
    return float(relative.mean()) if bool(torch.isfinite(relative).all()) else math.inf


def choose_precision(model: Any, inputs: Sequence[torch.Tensor]) -> tuple[PrecisionChoice, dict[str, torch.Tensor]]:
    """Measure fp32 and bf16 on ``inputs`` (one batch of ``predict``'s arguments); returns the
    choice and the outputs of the chosen precision. A bf16 that fails (a GPU without it) loses."""
    seconds: dict[str, float] = {}
    outputs: dict[str, dict[str, torch.Tensor]] = {}
    for precision in CANDIDATES:
        if not has_native_kernels(model.device.type, precision):
            seconds[precision] = math.inf  # minutes per batch, not worth measuring
            continue
        try:
            seconds[precision], outputs[precision] = timed_predict(model, inputs, precision)
        except RuntimeError:
            if precision == "fp32":
                raise
            seconds[precision] = math.inf
    drift = depth_drift(outputs["fp32"]["depth"], outputs["bf16"]["depth"]) if "bf16" in outputs else math.inf
    chosen = "bf16" if seconds["bf16"] < seconds["fp32"] and drift <= MAX_DRIFT else "fp32"
    return PrecisionChoice(chosen, seconds, drift), outputs[chosen]
