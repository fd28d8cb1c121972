"""Throughput of ``prepare`` on a generated KITTI raw drive (real 2011_09_26 calibration, 1242x375).

Run from the repository root::

    python -m benchmarks.prepare_throughput --frames 50

Prints frames per second for a first run (projection of every Velodyne scan, see-through removal,
PNG writing) and for a rerun (every frame already prepared).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from sdgdepth_cli.datasets.prepare import prepare_dataset
from tests.fixtures.datasets import kitti_scan, write_kitti_raw_drive


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=50)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        write_kitti_raw_drive(root / "raw", 1, frames=args.frames)
        points = len(kitti_scan())
        for label in ("first run", "rerun"):
            start = time.perf_counter()
            summary = prepare_dataset(root / "raw", root / "out")
            elapsed = time.perf_counter() - start
            done = len(summary.written) + len(summary.reused)
            print(f"{label}: {done} frames ({points} points each) in {elapsed:.2f} s = {done / elapsed:.1f} frames/s")


if __name__ == "__main__":
    main()
