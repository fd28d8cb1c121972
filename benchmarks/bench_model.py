"""Speed and peak memory of ``DepthModel.predict`` on one 384x1280 frame (KITTI's padded size).

Each precision runs in its own subprocess, so that its peak resident memory is its own. Reports the
median wall time of ``--runs`` calls after one warm-up, CPU seconds per call divided by the thread
count (a load-independent estimate of wall time on an idle machine), the peak RSS, and for bf16 its
deviation from fp32 on the reference fixture.

    python benchmarks/bench_model.py --threads 2 --runs 3
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _measure(precision: str, threads: int, runs: int) -> dict[str, float]:
    import numpy as np
    import torch

    sys.path.insert(0, str(ROOT))
    from sdgdepth_cli.model import load_model
    from tests.model.reference_weights import REFERENCE_DIR, authors_state_dict

    torch.set_num_threads(threads)
    model = load_model(authors_state_dict(), preset="official", device="cpu")
    g = torch.Generator().manual_seed(0)
    left = torch.rand(1, 3, 384, 1280, generator=g) * 255
    right = torch.roll(left, -12, dims=3)
    hint = torch.where(torch.rand(1, 1, 384, 1280, generator=g) < 0.05, torch.full((1, 1, 384, 1280), 12.0), torch.zeros(1))
    model.predict(left, right, hint, 389.0, precision=precision)  # warm-up
    walls, cpus = [], []
    for _ in range(runs):
        wall, cpu = time.perf_counter(), time.process_time()
        model.predict(left, right, hint, 389.0, precision=precision)
        walls.append(time.perf_counter() - wall)
        cpus.append((time.process_time() - cpu) / threads)
    result = {"precision": precision, "median_s": statistics.median(walls), "cpu_per_thread_s": statistics.median(cpus),
              "peak_rss_gb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6}
    if precision != "fp32":  # deviation from fp32 on the fixture's first case
        case = np.load(REFERENCE_DIR / "case0_inputs.npz")
        img = lambda a: torch.from_numpy(a).permute(2, 0, 1)[None].float()  # noqa: E731
        args = (img(case["left"]), img(case["right"]), torch.from_numpy(case["hint_disparity"])[None, None],
                float(case["conversion_rate"]))
        full = model.predict(*args)["depth"]
        low = model.predict(*args, precision=precision)["depth"]
        diff = (low - full).abs()
        result |= {"fixture_depth_max_abs_m": diff.max().item(), "fixture_depth_mean_abs_m": diff.mean().item(),
                   "fixture_depth_rel_mean": (diff / full.clamp(min=1e-3)).mean().item()}
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--precisions", default="fp32,bf16")
    parser.add_argument("--child", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        print(json.dumps(_measure(args.child, args.threads, args.runs)))
        return
    print(f"load average before: {os.getloadavg()[0]:.2f}")
    for precision in args.precisions.split(","):
        out = subprocess.run([sys.executable, __file__, "--child", precision, "--threads", str(args.threads),
                              "--runs", str(args.runs)], check=True, capture_output=True, text=True).stdout
        print(json.dumps(json.loads(out.strip().splitlines()[-1])))
    print(f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
