"""Baselines the network must beat, on the held-out synthetic set, with ``sdgdepth score``'s metrics.

Held-out set: frames ``0..N-1`` of seed ``HELDOUT_SEED`` (1000); training sets use seeds below
1000, so no held-out scene is ever trained on. The frames are written by ``sdgdepth synth`` in
the kitti-completion layout (split ``val``) and prepared by ``sdgdepth prepare`` into
``ROOT/prepared/manifest.jsonl``, exactly what the network is evaluated on: the sparse LiDAR
hints are ``proj_depth/velodyne_raw/image_02`` (the raw projection, with KITTI's LiDAR-camera
occlusion artefacts), the ground truth is the semi-dense ``proj_depth/groundtruth/image_02``.

Methods (``sdgdepth_cli.methods.classical``): LiDAR-only nearest-hint and Delaunay-linear
interpolation, and OpenCV SGBM stereo without LiDAR. Scored with the KITTI devkit's semantics
(holes in a prediction are filled the devkit's way), overall and for 0-20 m and 20-100 m::

    python -m benchmarks.bench_baselines                       # 20 frames, 375x1242
    python -m benchmarks.bench_baselines --frames 50 --root /tmp/heldout --json

The figures are also saved in ``benchmarks/results/bench_baselines.json`` (``--results DIR``: elsewhere).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import cv2
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from benchmarks.harness import add_results_option, write_results
from sdgdepth_cli.datasets.options import LayoutOptions
from sdgdepth_cli.datasets.prepare import prepare_dataset
from sdgdepth_cli.evaluation.metrics import METRIC_BY_KEY, DepthRange, score_arrays
from sdgdepth_cli.io.images import read_rgb
from sdgdepth_cli.io.manifest import read_manifest
from sdgdepth_cli.io.maps import read_map
from sdgdepth_cli.methods.classical import lidar_linear, lidar_nearest, sgbm_depth
from sdgdepth_cli.synth.generate import SynthRequest, generate
from sdgdepth_cli.synth.rig import Rig

HELDOUT_SEED = 1000  # training uses seeds < 1000
RANGES = (DepthRange(0, 20), DepthRange(20, 100))
SHOWN = ("mae", "rmse", "imae", "irmse", "abs_rel", "delta1", "epe", "d1")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=20, help="held-out frames (default 20)")
    parser.add_argument("--size", default="375x1242", help="HEIGHTxWIDTH (default 375x1242)")
    parser.add_argument("--root", type=Path, default=Path("/tmp/sdgdepth_heldout"),
                        help="where the held-out set is (re)generated; reused when complete")
    parser.add_argument("--json", action="store_true", help="print the results as JSON")
    add_results_option(parser)
    args = parser.parse_args()
    height, width = (int(v) for v in args.size.lower().split("x"))
    rig = Rig(width=width, height=height)
    cv2.setNumThreads(1)
    generate(SynthRequest(args.root, args.frames, HELDOUT_SEED, rig, "kitti-completion", split="val"))
    summary = prepare_dataset(args.root, args.root / "prepared", "kitti-completion", LayoutOptions(("val",)))
    entries = sorted(read_manifest(summary.manifest), key=lambda e: e.id)[: args.frames]

    methods = {
        "LiDAR nearest": lambda entry, left, right, hints: lidar_nearest(hints),
        "LiDAR linear": lambda entry, left, right, hints: lidar_linear(hints),
        "SGBM stereo": lambda entry, left, right, hints: sgbm_depth(left, right, entry.focal_baseline, hints),
    }
    predictions = {name: [] for name in methods}
    seconds = {name: 0.0 for name in methods}
    gts = []
    for entry in entries:
        left, right = read_rgb(entry.left), read_rgb(entry.right)
        hints = read_map(entry.hint_depth)
        gts.append(read_map(entry.gt_depth))
        for name, method in methods.items():
            start = time.perf_counter()
            predictions[name].append(method(entry, left, right, hints))
            seconds[name] += time.perf_counter() - start

    results = {}
    focal_baselines = [entry.focal_baseline for entry in entries]
    for name in methods:
        score = score_arrays(zip(predictions[name], gts), ranges=RANGES, focal_baselines=focal_baselines)
        results[name] = {"mean": score.mean, "seconds_per_frame": seconds[name] / len(entries)}
    figures = {"seed": HELDOUT_SEED, "frames": args.frames, "size": [height, width], "results": results}
    write_results("bench_baselines", figures, sys.argv[1:], args.results)
    if args.json:
        print(json.dumps(figures, indent=2))
        return
    table = Table(title=f"Baselines, held-out synthetic set: seed {HELDOUT_SEED}, frames 0-{args.frames - 1}, "
                        f"{height}x{width}")
    table.add_column("method", no_wrap=True)
    table.add_column("range", no_wrap=True)
    for key in SHOWN:
        info = METRIC_BY_KEY[key]
        unit = "" if info.unit in ("ratio", "fraction") else f" [{info.unit}]"
        table.add_column(escape(f"{info.label}{unit}"), justify="right", no_wrap=True)
    table.add_column("s/frame", justify="right", no_wrap=True)
    for name, result in results.items():
        for region in ("all", *(r.name for r in RANGES)):
            row = result["mean"][region]
            cells = [f"{row[k]:.3f}" if k in ("abs_rel", "delta1", "epe") else f"{row[k]:.1f}" for k in SHOWN]
            table.add_row(name, region + (" m" if region != "all" else ""), *cells,
                          f"{result['seconds_per_frame']:.2f}" if region == "all" else "")
    Console(width=160).print(table)


if __name__ == "__main__":
    main()
