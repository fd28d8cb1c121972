"""Per call shape: the transposed 3D convolutions' inference path against the one it replaced, on a preset's own volumes.

Runs one ``predict`` of ``--preset`` on a synthetic frame to record the input shape of every
transposed 3D convolution (``model.layers.ConvTranspose3d``, oneDNN's own transposed convolution
on a channels-last volume in inference), then times each shape on random contiguous data, best of
``--repeats`` calls in milliseconds: ``ours_ms`` (the layer, its conversion to channels-last
included) against ``before_ms`` (eight oneDNN convolutions, one per output parity, the path
autograd keeps). Prints one JSON line per shape.

    python -m benchmarks.bench_conv3d_paths --preset official --threads 2
"""

from __future__ import annotations

import json
from collections.abc import Callable

import torch

from benchmarks.bench_model import load_preset, per_call_options, synthetic_frame
from benchmarks.harness import seconds
from sdgdepth_cli.model.layers import ConvTranspose3d
from sdgdepth_cli.runtime.heap import prefer_huge_pages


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


def main(argv: list[str] | None = None) -> None:
    prefer_huge_pages()  # the allocator setting of the sdgdepth command, before any tensor
    options = per_call_options(__doc__, argv)
    for shape, layer in transposed_shapes(options.preset, options.height, options.width):
        x = torch.randn(shape)  # contiguous, as the parity path received them
        with torch.no_grad():
            ours = best_ms(lambda: layer(x), options.repeats)
            before = best_ms(lambda: layer._by_parity(x), options.repeats)
        print(json.dumps({"layer": type(layer).__name__, "shape": list(shape), "kernel": list(layer.kernel_size),
                          "out_channels": layer.out_channels, "ours_ms": ours, "before_ms": before}))


if __name__ == "__main__":
    main()
