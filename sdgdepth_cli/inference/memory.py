"""How much memory one batch will take, estimated before the first frame, and how much there is.

The estimate is the whole process's peak resident memory [MiB] while the network predicts one
batch on the CPU: ``base + per_megapixel * padded megapixels * batch``. The network runs on the
input padded to its preset's size multiple (``ModelConfig.size_multiple``, see
:mod:`sdgdepth_cli.model.predictor`), so the padded size is what costs memory. Each preset has a fitted model; a preset without one gets no estimate.
"""

from __future__ import annotations

import os
import resource
from dataclasses import dataclass

from sdgdepth_cli.inference.scaling import SCALE_STEP, scaled_size
from sdgdepth_cli.model.config import PRESETS


@dataclass(frozen=True)
class MemoryModel:
    """Peak RSS ``base_mib + per_megapixel_mib * padded megapixels * batch`` of one forward pass."""

    base_mib: float
    per_megapixel_mib: float


# Fitted with ``python -m benchmarks.bench_scaling --threads 1 --fit`` (CPU, fp32, huge pages on as the
# ``sdgdepth`` command sets them, the model loaded as ``infer`` loads it): one ``predict`` per size
# in a fresh process, peak from :func:`peak_rss_mib` (VmHWM), a least-squares line through the peaks against the padded
# megapixels; the peaks are in ``benchmarks/results/bench_scaling.json`` (earlier fits' in
# ``docs/lab/benchmarks-log.md``). Refit
# whenever the inference path changes what it holds.
MEMORY_MODELS: dict[str, MemoryModel] = {
    "official": MemoryModel(base_mib=655.0, per_megapixel_mib=1234.0),
    "lite": MemoryModel(base_mib=296.0, per_megapixel_mib=279.0),
    "guided": MemoryModel(base_mib=352.0, per_megapixel_mib=283.0),
}


def padded_megapixels(height: int, width: int, multiple: int) -> float:
    """Pixels of ``height x width`` padded up to ``multiple``, in millions.

    >>> padded_megapixels(375, 1242, 128)  # KITTI: 384 x 1280
    0.49152
    """
    return (-(-height // multiple) * multiple) * (-(-width // multiple) * multiple) / 1e6


def estimate_peak_mib(preset: str | None, height: int, width: int, batch_size: int = 1) -> float | None:
    """Estimated peak RSS [MiB] of one batch of ``height x width`` frames (the size the network
    runs at), or None for a preset without a fitted model."""
    model = MEMORY_MODELS.get(preset or "")
    if model is None:
        return None
    padded = padded_megapixels(height, width, PRESETS[preset].size_multiple)
    return model.base_mib + model.per_megapixel_mib * padded * batch_size


def largest_fitting_scale(preset: str | None, height: int, width: int, batch_size: int,
                          limit_mib: float, upper: float = 1.0) -> float | None:
    """The largest scale, a multiple of :data:`SCALE_STEP` up to ``upper``, at which one batch of
    ``height x width`` frames is estimated to fit in ``limit_mib``; None when none does.

    >>> largest_fitting_scale("guided", 1200, 1920, 1, limit_mib=2048.0)
    1.0
    >>> largest_fitting_scale("guided", 1200, 1920, 1, limit_mib=1024.0)
    0.96
    """
    steps = round(upper / SCALE_STEP)
    for step in range(steps, 0, -1):
        scale = round(step * SCALE_STEP, 6)
        estimate = estimate_peak_mib(preset, *scaled_size(height, width, scale), batch_size)
        if estimate is None or estimate <= limit_mib:
            return scale
    return None


def available_mib() -> float:
    """Memory this process may grow to [MiB]: what it holds now plus the system's MemAvailable
    (``/proc/meminfo``; free physical pages where that file is missing)."""
    try:
        with open("/proc/meminfo", encoding="ascii") as handle:
            fields = dict(line.split(":", 1) for line in handle)
        free_mib = int(fields["MemAvailable"].split()[0]) / 1024
    except (OSError, KeyError, ValueError):
        free_mib = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE") / 2**20
    return current_rss_mib() + free_mib


def current_rss_mib() -> float:
    """Resident memory of this process now [MiB] (``/proc/self/statm``; 0 where it is missing)."""
    try:
        with open("/proc/self/statm", encoding="ascii") as handle:
            return int(handle.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError, IndexError):
        return 0.0


def peak_rss_mib() -> float:
    """Peak resident memory of this process so far, in MiB.

    Linux: ``VmHWM`` of ``/proc/self/status``, the high-water mark of this process's own memory.
    ``ru_maxrss`` is not used there: on exec it keeps the peak of the process image replaced, so
    a small program started by a large one (a test runner, a notebook) reports the parent's peak.
    Elsewhere ``ru_maxrss`` (macOS reports bytes).
    """
    try:
        with open("/proc/self/status", encoding="ascii") as handle:
            for line in handle:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024  # kB
    except OSError:
        pass
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / (1024 * 1024) if os.uname().sysname == "Darwin" else peak / 1024
