"""Per call shape: the 3D convolutions' inference paths against the ones they replaced, on a preset's own volumes.

Runs one ``predict`` of ``--preset`` on a synthetic frame to record the input shape of every
1x1x1 and single-output-channel 3D convolution (the two shapes ``model.layers.Conv3d`` routes
its own way in inference) and of every transposed one (``model.layers.ConvTranspose3d``), then
times each shape on random contiguous data, best of ``--repeats`` calls in milliseconds:
``ours_ms`` (the layer) against ``before_ms`` (1x1x1: ``F.conv3d``; single channel: oneDNN on
the contiguous volume; transposed: eight oneDNN convolutions, one per output parity). Prints one
JSON line per shape.

    PYTHONPATH=. python benchmarks/bench_conv3d_paths.py --preset official --threads 2
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from pathlib import Path

import torch
import torch.nn.functional as F

ROOT = Path(__file__).resolve().parents[1]
for path in (ROOT, ROOT / "benchmarks"):
    if str(path) not in sys.path:
        sys.path.insert(0, str(path))

from bench_model import _frame, _load  # noqa: E402
from sdgdepth_cli.model.layers import Conv3d, ConvTranspose3d  # noqa: E402


Routed = Conv3d | ConvTranspose3d


def routed_shapes(preset: str, height: int, width: int) -> list[tuple[tuple[int, ...], Routed]]:
    """Each distinct (input shape, layer) among the preset's 1x1x1 and single-channel Conv3d calls
    and its transposed convolutions."""
    model = _load(preset, inference_only=True)
    seen: dict[tuple, Routed] = {}
    layers = [m for m in model.inference_network.modules() if isinstance(m, ConvTranspose3d)
              or (isinstance(m, Conv3d) and (m.kernel_size == (1, 1, 1) or m.out_channels == 1))]

    def record(layer: Routed, args: tuple[torch.Tensor, ...]) -> None:  # a pre-hook returning None keeps its input
        seen.setdefault((tuple(args[0].shape), type(layer).__name__, layer.kernel_size, layer.out_channels), layer)

    hooks = [layer.register_forward_pre_hook(record) for layer in layers]
    model.predict(*_frame(height, width))
    for hook in hooks:
        hook.remove()
    return [(key[0], layer) for key, layer in sorted(seen.items(), key=lambda item: item[0])]


def previous_path(layer: Routed, x: torch.Tensor) -> torch.Tensor:
    """What ``layer`` ran on a contiguous ``x`` before its inference paths: the parity
    convolutions for a transposed layer, PyTorch's own 1x1x1 convolution, else oneDNN on the
    contiguous volume."""
    if isinstance(layer, ConvTranspose3d):
        return layer._by_parity(x)
    if layer.kernel_size == (1, 1, 1):
        return F.conv3d(x, layer.weight, layer.bias)
    return torch.mkldnn_convolution(x, layer.weight, layer.bias, layer.padding, layer.stride, layer.dilation,
                                    layer.groups)


def best_ms(call: Callable[[], object], repeats: int) -> float:
    call()
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        call()
        best = min(best, time.perf_counter() - start)
    return round(1000 * best, 2)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--preset", default="official", choices=("official", "lite", "guided"))
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--height", type=int, default=384)
    parser.add_argument("--width", type=int, default=1280)
    parser.add_argument("--repeats", type=int, default=5)
    options = parser.parse_args(argv)
    torch.set_num_threads(options.threads)
    for shape, layer in routed_shapes(options.preset, options.height, options.width):
        x = torch.randn(shape)  # contiguous, as these volumes reach the layer
        with torch.no_grad():
            ours = best_ms(lambda: layer(x), options.repeats)
            before = best_ms(lambda: previous_path(layer, x), options.repeats)
        print(json.dumps({"layer": type(layer).__name__, "shape": list(shape), "kernel": list(layer.kernel_size),
                          "out_channels": layer.out_channels, "ours_ms": ours, "before_ms": before}))


if __name__ == "__main__":
    main()
