"""Throughput of ``infer`` (decode ahead, predict, write behind) against ``predict`` in a loop.

Both run in one process on the same generated frames with the same loaded model, after one
warm-up forward pass. The loop is what a user would write by hand: read the three files, call
``predict``, write the depth PNG, next frame. ``infer`` should approach the network's own time
per frame, the decoding and writing hidden behind the forward passes.

    python -m benchmarks.bench_infer                       # 20 frames of 375x1242, official preset
    python -m benchmarks.bench_infer --frames 4 --preset lite --json

The figures are also saved in ``bench_infer.json`` under ``--results DIR`` (default: outside the checkout; the committed one is ``benchmarks/results/bench_infer.json``).

Weights: ``--weights FILE``, else the reference fixture's deterministic stand-in for the
authors' weights (same network, same cost; the depth values are meaningless).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from benchmarks.common.harness import add_results_option, write_results
from benchmarks.common.synthetic import synthetic_dataset
from sdgdepth_cli.inference import OutputSpec, RunOptions, run_inference
from sdgdepth_cli.inference.memory import peak_rss_mib
from sdgdepth_cli.io.images import read_rgb
from sdgdepth_cli.io.manifest import read_manifest
from sdgdepth_cli.io.maps import read_map, write_map
from sdgdepth_cli.io.output_paths import frame_output_path
from sdgdepth_cli.model import load_model
from sdgdepth_cli.runtime.heap import prefer_huge_pages


def read_inputs(entry) -> tuple[torch.Tensor, ...]:
    """One frame's network inputs, read the plain way: left, right, hint, focal x baseline."""
    left = torch.from_numpy(read_rgb(entry.left)).permute(2, 0, 1)[None].float()
    right = torch.from_numpy(read_rgb(entry.right)).permute(2, 0, 1)[None].float()
    hint = torch.from_numpy(read_map(entry.hint_disparity, "disparity"))[None, None]
    return left, right, hint, torch.tensor([entry.focal_baseline], dtype=torch.float32)


def predict_loop(model, entries, out_dir: Path) -> tuple[float, float]:
    """Sequential read -> predict -> write; returns (total seconds, seconds inside predict)."""
    network = 0.0
    start = time.perf_counter()
    for entry in entries:
        inputs = read_inputs(entry)
        tick = time.perf_counter()
        depth = model.predict(*inputs)["depth"][0].cpu().numpy()
        network += time.perf_counter() - tick
        write_map(frame_output_path(out_dir, entry.id, ".png"), depth, "depth")
    return time.perf_counter() - start, network


def main() -> None:
    prefer_huge_pages()  # the allocator setting of the sdgdepth command, before any tensor
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=int, default=20)
    parser.add_argument("--height", type=int, default=375)
    parser.add_argument("--width", type=int, default=1242)
    parser.add_argument("--preset", default="official")
    parser.add_argument("--weights", type=Path, default=None)
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--batch-size", type=int, default=1)
    parser.add_argument("--workers", type=int, default=2, help="decode and write threads (infer --io-threads)")
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    add_results_option(parser)
    args = parser.parse_args()

    if args.weights is None:
        from benchmarks.common.reference import authors_state_dict

        weights = authors_state_dict()
    else:
        weights = args.weights
    tick = time.perf_counter()
    model = load_model(weights, preset=args.preset, device=args.device)
    load_s = time.perf_counter() - tick

    load_before = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        entries = read_manifest(synthetic_dataset(root, args.frames, f"{args.height}x{args.width}"))
        model.predict(*read_inputs(entries[0]))  # warm-up: first-call allocations
        loop_s, loop_network_s = predict_loop(model, entries, root / "loop")
        summary = run_inference(model, entries, OutputSpec(root / "infer", ("png",)),
                                RunOptions(batch_size=args.batch_size, io_threads=args.workers))
        differences = np.concatenate([np.abs(read_map(root / "loop" / f"{e.id}.png") - read_map(root / "infer" / f"{e.id}.png")).ravel()
                                      for e in entries])

    figures = {
        "frames": args.frames, "size": f"{args.width}x{args.height}", "preset": args.preset,
        "device": str(model.device),
        "threads": torch.get_num_threads(), "batch_size": args.batch_size, "workers": args.workers,
        "model_load_s": round(load_s, 2),
        "loop_s_per_frame": round(loop_s / args.frames, 3),
        "loop_network_s_per_frame": round(loop_network_s / args.frames, 3),
        "loop_io_s_per_frame": round((loop_s - loop_network_s) / args.frames, 3),
        "infer_s_per_frame": round(summary.wall_s / max(summary.written, 1), 3),
        "infer_network_s_per_frame": round(summary.network_s / max(summary.written, 1), 3),
        "infer_failed": summary.failed,
        "speedup": round(loop_s / summary.wall_s, 3),
        # Same frames, same model: only the inputs' memory layout differs between the two paths,
        # which changes float rounding inside the network (amplified at a few pixels).
        "max_depth_difference_m": float(differences.max()),
        "share_of_pixels_differing_over_1cm": float((differences > 0.01).mean()),
        "peak_rss_mib": round(peak_rss_mib(), 1),
        # Other processes on the machine skew both timings; the 1-minute load average says how much.
        "load_average_before_after": [round(load_before, 2), round(os.getloadavg()[0], 2)],
    }
    if args.json:
        print(json.dumps(figures))
    else:
        for key, value in figures.items():
            print(f"{key:28s} {value}")
    write_results("bench_infer", figures, sys.argv[1:], args.results, threads=figures["threads"])


if __name__ == "__main__":
    main()
