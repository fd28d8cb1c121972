"""Time ``DepthModel.predict`` of a preset on one 384x1280 frame, fp32, on a fixed number of CPU threads.

The ``lite`` preset's target: median <= 1.0 s on 2 cores. Rerun with::

    python -m benchmarks.bench_lite --preset lite --threads 2 --repeats 5

``--set field=value`` (repeatable) times a variant of the preset, e.g. ``--set num_groups=8``;
tuples are written with commas: ``--set encoder_channels=16,24,32,48,64``; a field of a nested
config after a dot: ``--set prior.photometric_scale=None`` (``guided`` without the prior's stereo
check). ``--weights`` times
trained weights instead of random ones (``bundled``: the preset's bundled weights); random
weights can be several times slower (denormal numbers in untrained activations). The JSON line is
also saved in ``bench_lite.json`` under ``--results DIR`` (default: outside the checkout; the committed one is ``benchmarks/results/bench_lite.json``).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys

import torch

from benchmarks.common.harness import add_results_option, seconds, write_results
from benchmarks.common.overrides import parse_override, with_overrides
from sdgdepth_cli.model import DepthModel, SDGDepthNet, bundled_weights, get_preset
from sdgdepth_cli.model.checkpoints import load_state, read_checkpoint
from sdgdepth_cli.runtime.heap import prefer_huge_pages


def main() -> None:
    prefer_huge_pages()  # the allocator setting of the sdgdepth command, before any tensor
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="lite")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--height", type=int, default=384)
    parser.add_argument("--width", type=int, default=1280)
    parser.add_argument("--weights", default=None, help="checkpoint, or 'bundled' (default: random weights)")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="FIELD=VALUE")
    add_results_option(parser)
    args = parser.parse_args()

    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    try:
        config = with_overrides(get_preset(args.preset), args.overrides)
    except ValueError as exc:
        parser.error(str(exc))
    model = DepthModel(SDGDepthNet(config), args.preset, torch.device("cpu"))
    if args.weights is not None:
        path = bundled_weights(args.preset) if args.weights == "bundled" else args.weights
        load_state(model.network, read_checkpoint(path)[0], str(path))
    parameters = sum(p.numel() for p in model.network.parameters())

    h, w = args.height, args.width
    left = torch.randint(0, 256, (1, 3, h, w)).float()
    right = torch.roll(left, -20, dims=-1)
    hint = torch.zeros(1, 1, h, w)
    rows = torch.arange(h // 2, h, 4)
    hint[0, 0, rows[:, None], torch.arange(0, w, 3)[None, :]] = 20.0  # LiDAR-like scan lines
    model.predict(left, right, hint, 380.0)  # warm-up: allocator and thread pool
    times = [seconds(lambda: model.predict(left, right, hint, 380.0)) for _ in range(args.repeats)]
    figures = {
        "preset": args.preset, "weights": args.weights, "overrides": dict(parse_override(o) for o in args.overrides),
        "threads": args.threads, "size": [h, w], "parameters": parameters,
        "median_s": round(statistics.median(times), 3), "times_s": [round(t, 3) for t in times],
    }
    print(json.dumps(figures))
    write_results("bench_lite", figures, sys.argv[1:], args.results, threads=args.threads)


if __name__ == "__main__":
    main()
