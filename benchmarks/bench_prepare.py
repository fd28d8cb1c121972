"""Throughput of ``prepare`` on a generated KITTI raw drive (``sdgdepth synth``, 1242x375).

Run from the repository root::

    python -m benchmarks.bench_prepare --frames 50

Prints frames per second for a first run (projection of every Velodyne scan, see-through removal,
PNG writing) and for a rerun (every frame already prepared), and saves them in
``bench_prepare.json`` under ``--results``.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

from benchmarks.common.harness import add_results_option, sdgdepth, write_results
from sdgdepth_cli.datasets.prepare import prepare_dataset

VELODYNE_POINT_BYTES = 16
"""x, y, z, reflectance as float32: one point of a KITTI ``velodyne_points`` file."""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=50)
    add_results_option(parser)
    args = parser.parse_args()
    figures = {"frames": args.frames}
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        sdgdepth("synth", str(root / "raw"), "-n", str(args.frames), "--layout", "kitti-raw")
        scans = sorted((root / "raw").rglob("velodyne_points/data/*.bin"))
        figures["points_per_scan"] = round(sum(p.stat().st_size for p in scans) / VELODYNE_POINT_BYTES / len(scans))
        for label in ("first_run", "rerun"):
            start = time.perf_counter()
            summary = prepare_dataset(root / "raw", root / "out")
            elapsed = time.perf_counter() - start
            done = len(summary.written) + len(summary.reused)
            figures[f"{label}_frames_per_s"] = round(done / elapsed, 2)
            print(f"{label}: {done} frames ({figures['points_per_scan']} points each) in {elapsed:.2f} s "
                  f"= {done / elapsed:.1f} frames/s")
    write_results("bench_prepare", figures, sys.argv[1:], args.results)


if __name__ == "__main__":
    main()
