"""Per call: the sampled cost volumes' inference build against the differentiable one, on a preset's own inputs.

Runs one ``predict`` of ``--preset`` on a synthetic frame and keeps the inputs of every
``sampled_volume`` call (one per refinement stage), then builds each volume both ways, alternately,
``--repeats`` times: the median milliseconds of ``inference_ms`` (without autograd: reused buffers, products in
place, the mask on the group means) against ``differentiable_ms`` (the path training takes, which
inference took before), and whether the two volumes are bit for bit equal. One JSON line per call.
Alternating matters: each path then meets a heap that the other has just used, as inside a
forward pass, instead of its own freed blocks of the same sizes (best of a row of calls to one
path hides the page faults of mapping fresh 40 MB blocks).

    PYTHONPATH=. python benchmarks/bench_volumes.py --preset official --threads 2
"""

from __future__ import annotations

import json
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
for path in (ROOT, ROOT / "benchmarks"):
    if str(path) not in sys.path:
        sys.path.insert(0, str(path))

from bench_model import _frame, _load, per_call_options  # noqa: E402
from sdgdepth_cli.model import cost_volume, network  # noqa: E402
from sdgdepth_cli.heap import prefer_huge_pages  # noqa: E402


def recorded_calls(preset: str, height: int, width: int) -> list[tuple[tuple, dict]]:
    """The arguments of every ``sampled_volume`` call of one ``predict`` of ``preset``."""
    model = _load(preset, inference_only=True)
    calls: list[tuple[tuple, dict]] = []

    def record(*args, **kwargs):
        calls.append((args, kwargs))
        return cost_volume.sampled_volume(*args, **kwargs)

    network.sampled_volume = record
    try:
        model.predict(*_frame(height, width))
    finally:
        network.sampled_volume = cost_volume.sampled_volume
    return calls


def alternate_ms(calls: dict[str, Callable[[], object]], repeats: int) -> dict[str, float]:
    """Median milliseconds of each call, the calls made in turn ``repeats`` times after one warm-up round."""
    times: dict[str, list[float]] = {name: [] for name in calls}
    for round_ in range(repeats + 1):
        for name, call in calls.items():
            start = time.perf_counter()
            call()
            if round_:
                times[name].append(time.perf_counter() - start)
    return {name: round(1000 * statistics.median(t), 2) for name, t in times.items()}


def differentiable(build: Callable[[], torch.Tensor]) -> Callable[[], torch.Tensor]:
    """``build`` with autograd on; the inputs need no gradient, so no graph, only that path."""
    def call() -> torch.Tensor:
        with torch.enable_grad():
            return build()
    return call


def main(argv: list[str] | None = None) -> None:
    prefer_huge_pages()  # the allocator setting of the sdgdepth command, before any tensor
    options = per_call_options(__doc__, argv)
    for args, kwargs in recorded_calls(options.preset, options.height, options.width):
        build = lambda: cost_volume.sampled_volume(*args, **kwargs)  # noqa: E731
        with torch.no_grad():
            identical = torch.equal(build(), differentiable(build)())
            ms = alternate_ms({"inference": build, "differentiable": differentiable(build)}, options.repeats)
        left_gwc, samples = args[0], args[5]
        print(json.dumps({"features": list(left_gwc.shape), "samples": samples.shape[1], "inference_ms": ms["inference"],
                          "differentiable_ms": ms["differentiable"], "identical": identical}))


if __name__ == "__main__":
    main()
