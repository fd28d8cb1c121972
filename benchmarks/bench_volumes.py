"""Per call: the sampled cost volumes' inference build against the differentiable one, on a preset's own inputs.

Runs one ``predict`` of ``--preset`` on a synthetic frame and keeps the inputs of every
``sampled_volume`` call (one per refinement stage), then builds each volume both ways, alternately,
``--repeats`` times: the median milliseconds of ``inference_ms`` (without autograd: reused buffers, products in
place, the mask on the group means) against ``differentiable_ms`` (the path training takes, which
inference took before), and whether the two volumes are bit for bit equal. One JSON line per call.
Alternating matters: each path then meets a heap that the other has just used, as inside a
forward pass, instead of its own freed blocks of the same sizes (best of a row of calls to one
path hides the page faults of mapping fresh 40 MB blocks).

    python -m benchmarks.bench_volumes --preset official --threads 2
"""

from __future__ import annotations

import json
from collections.abc import Callable

import torch

from benchmarks.bench_model import load_preset, per_call_options, synthetic_frame
from benchmarks.harness import alternating_medians
from sdgdepth_cli.model import cost_volume, network
from sdgdepth_cli.runtime.heap import prefer_huge_pages


def recorded_calls(preset: str, height: int, width: int) -> list[tuple[tuple, dict]]:
    """The arguments of every ``sampled_volume`` call of one ``predict`` of ``preset``."""
    model = load_preset(preset, inference_only=True)
    calls: list[tuple[tuple, dict]] = []

    def record(*args, **kwargs):
        calls.append((args, kwargs))
        return cost_volume.sampled_volume(*args, **kwargs)

    network.sampled_volume = record
    try:
        model.predict(*synthetic_frame(height, width))
    finally:
        network.sampled_volume = cost_volume.sampled_volume
    return calls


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
            medians = alternating_medians({"inference": build, "differentiable": differentiable(build)}, options.repeats,
                                          warmup=1)
        ms = {name: round(1000 * value, 2) for name, value in medians.items()}
        left_gwc, samples = args[0], args[5]
        print(json.dumps({"features": list(left_gwc.shape), "samples": samples.shape[1], "inference_ms": ms["inference"],
                          "differentiable_ms": ms["differentiable"], "identical": identical}))


if __name__ == "__main__":
    main()
