"""Per call: two inference kernels of the network against the paths they replaced, on a preset's
own shapes (one ``predict`` of ``--preset`` on a synthetic frame records them).

- ``transposed-conv3d``: every transposed 3D convolution (``model.layers.ConvTranspose3d``,
  oneDNN's own transposed convolution on a channels-last volume in inference), timed per input
  shape on random contiguous data, best of ``--repeats`` calls: ``ours_ms`` (the layer, its
  conversion to channels-last included) against ``before_ms`` (eight oneDNN convolutions, one per
  output parity, the path autograd keeps).
- ``sampled-volume``: every ``sampled_volume`` call (one per refinement stage), built both ways,
  alternately, ``--repeats`` times: the median milliseconds of ``inference_ms`` (without autograd:
  reused buffers, products in place, the mask on the group means) against ``differentiable_ms``
  (the path training takes, which inference took before), and whether the two volumes are bit for
  bit equal. Alternating matters: each path then meets a heap that the other has just used, as
  inside a forward pass, instead of its own freed blocks of the same sizes.

One JSON line per shape or call, all saved in ``bench_kernels.json`` under ``--results``.

    python -m benchmarks.bench_kernels transposed-conv3d --preset official --threads 2
    python -m benchmarks.bench_kernels sampled-volume --preset official --threads 2
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable

import torch

from benchmarks.common.harness import RESULTS, alternating_medians, seconds, write_results
from benchmarks.common.timing import load_preset, per_call_options, synthetic_frame
from sdgdepth_cli.model import cost_volume, network
from sdgdepth_cli.model.layers import ConvTranspose3d
from sdgdepth_cli.runtime.heap import prefer_huge_pages

KERNELS = ("transposed-conv3d", "sampled-volume")


def transposed_shapes(preset: str, height: int, width: int) -> list[tuple[tuple[int, ...], ConvTranspose3d]]:
    """Each distinct (input shape, layer) among the preset's transposed 3D convolutions."""
    model = load_preset(preset, inference_only=True)
    seen: dict[tuple, ConvTranspose3d] = {}
    layers = [m for m in model.inference_network.modules() if isinstance(m, ConvTranspose3d)]

    def record(layer: ConvTranspose3d, args: tuple[torch.Tensor, ...]) -> None:  # a pre-hook returning None keeps its input
        seen.setdefault((tuple(args[0].shape), layer.out_channels), layer)

    hooks = [layer.register_forward_pre_hook(record) for layer in layers]
    model.predict(*synthetic_frame(height, width))
    for hook in hooks:
        hook.remove()
    return [(key[0], layer) for key, layer in sorted(seen.items(), key=lambda item: item[0])]


def best_ms(call: Callable[[], object], repeats: int) -> float:
    """Milliseconds of the fastest of ``repeats`` calls after one warm-up call."""
    call()
    return round(1000 * min(seconds(call) for _ in range(repeats)), 2)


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


def time_transposed_convolutions(options) -> list[dict[str, object]]:
    """One record per distinct transposed 3D convolution shape of the preset."""
    rows = []
    for shape, layer in transposed_shapes(options.preset, options.height, options.width):
        x = torch.randn(shape)  # contiguous, as the parity path received them
        with torch.no_grad():
            ours = best_ms(lambda: layer(x), options.repeats)
            before = best_ms(lambda: layer._by_parity(x), options.repeats)
        rows.append({"layer": type(layer).__name__, "shape": list(shape), "kernel": list(layer.kernel_size),
                     "out_channels": layer.out_channels, "ours_ms": ours, "before_ms": before})
    return rows


def time_sampled_volumes(options) -> list[dict[str, object]]:
    """One record per ``sampled_volume`` call of one ``predict``."""
    rows = []
    for args, kwargs in recorded_calls(options.preset, options.height, options.width):
        build = lambda: cost_volume.sampled_volume(*args, **kwargs)  # noqa: E731
        with torch.no_grad():
            identical = torch.equal(build(), differentiable(build)())
            medians = alternating_medians({"inference": build, "differentiable": differentiable(build)}, options.repeats,
                                          warmup=1)
        ms = {name: round(1000 * value, 2) for name, value in medians.items()}
        left_gwc, samples = args[0], args[5]
        rows.append({"features": list(left_gwc.shape), "samples": samples.shape[1], "inference_ms": ms["inference"],
                     "differentiable_ms": ms["differentiable"], "identical": identical})
    return rows


def main(argv: list[str] | None = None) -> None:
    prefer_huge_pages()  # the allocator setting of the sdgdepth command, before any tensor
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0] not in KERNELS:
        sys.exit(f"bench_kernels: name the kernel first, one of {', '.join(KERNELS)}")
    options = per_call_options(__doc__, argv[1:], results_default=RESULTS)
    rows = (time_transposed_convolutions if argv[0] == KERNELS[0] else time_sampled_volumes)(options)
    for row in rows:
        print(json.dumps(row))
    write_results("bench_kernels", {"kernel": argv[0], "preset": options.preset, "calls": rows}, argv, options.results,
                  threads=options.threads)


if __name__ == "__main__":
    main()
