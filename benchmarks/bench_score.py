"""Benchmark: ``sdgdepth score`` on 1000 KITTI-sized frames (375x1242 16-bit PNGs).

Generates sparse ground truth (~15 % density, as KITTI's) and dense predictions with holes
(see ``synthetic.py``), then times the whole CLI run, reports included, as a user runs it::

    python -m benchmarks.bench_score                 # 1000 frames, all cores
    python -m benchmarks.bench_score --frames 200 --jobs 2 --keep /tmp/bench_score

Prints the wall-clock seconds of the ``score`` run (not of the data generation), its CPU
seconds (all its processes) and the machine's load average, since other work on the same cores
stretches the wall clock.
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks.common.harness import add_results_option, write_results
from benchmarks.common.synthetic import write_frames


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=1000)
    parser.add_argument("--jobs", type=int, default=os.cpu_count())
    parser.add_argument("--keep", type=Path, default=None, help="data folder to reuse between runs")
    add_results_option(parser)
    args = parser.parse_args()

    root = args.keep or Path(tempfile.mkdtemp(prefix="bench_score_"))
    pred_dir, gt_dir, out_dir = root / "pred", root / "gt", root / "report"
    if not (gt_dir.is_dir() and len(list(gt_dir.glob("*.png"))) == args.frames):
        start = time.perf_counter()
        write_frames(pred_dir, gt_dir, args.frames)
        print(f"generated {args.frames} frames in {time.perf_counter() - start:.1f} s", file=sys.stderr)
    command = [sys.executable, "-m", "sdgdepth_cli", "score", str(pred_dir), str(gt_dir),
               "--out", str(out_dir), "--json", "--jobs", str(args.jobs)]
    load = os.getloadavg()[0]
    cpu_before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run(command, check=True, stdout=subprocess.DEVNULL, cwd=Path(__file__).resolve().parents[1])
    seconds = time.perf_counter() - start
    cpu_after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (cpu_after.ru_utime - cpu_before.ru_utime) + (cpu_after.ru_stime - cpu_before.ru_stime)
    print(f"score: {args.frames} frames of 375x1242, {args.jobs} jobs: {seconds:.1f} s wall "
          f"({1000 * seconds / args.frames:.1f} ms/frame), {cpu:.1f} s CPU, load average before {load:.2f} "
          f"on {os.cpu_count()} cores; reports in {out_dir}")
    write_results("bench_score", {"frames": args.frames, "jobs": args.jobs, "wall_s": round(seconds, 2),
                                  "ms_per_frame": round(1000 * seconds / args.frames, 2), "cpu_s": round(cpu, 2),
                                  "load_average_before": round(load, 2)}, sys.argv[1:], args.results)


if __name__ == "__main__":
    main()
