"""Soak: ``infer`` over many synthetic frames with the default network, watching memory and time.

    python -m benchmarks.bench_soak --frames 500            # 375x1242, the bundled guided weights
    python -m benchmarks.bench_soak --frames 20 --size 128x384 --checkpoints 5,10,20

Generates the frames once with ``sdgdepth synth`` (KITTI raw layout) and prepares them, then runs
batch inference as ``sdgdepth infer`` does (decode ahead, write behind) in this process, recording
after every frame the peak resident memory so far (``getrusage``) and the time since the frame
before. Reports the peak RSS at each ``--checkpoints`` frame count and its growth from the first
checkpoint to the last (a leak grows it), the spread of the per-frame times (median, 5th and 95th
percentiles, slowest), and that every frame was written exactly once: the run's count, the
observer's count and the depth files on disk all equal ``--frames``. Saved as ``bench_soak.json``
under ``--results``.
"""

from __future__ import annotations

import argparse
import resource
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks.common.harness import add_results_option, write_results
from benchmarks.common.synthetic import synthetic_dataset
from sdgdepth_cli.inference import OutputSpec, RunOptions, run_inference
from sdgdepth_cli.io.manifest import read_manifest
from sdgdepth_cli.model import load_model
from sdgdepth_cli.runtime.heap import prefer_huge_pages


class FrameClock:
    """An observer of ``run_inference`` that stamps every frame done: the time since the one
    before and the peak resident memory so far [MiB]."""

    def __init__(self) -> None:
        self.seconds: list[float] = []
        self.peak_mib: list[float] = []
        self._last = time.perf_counter()

    def stage(self, name: str, total: int | None = None, done: int = 0) -> None:
        self._last = time.perf_counter()

    def advance(self, items: int = 1, **status: str) -> None:
        now = time.perf_counter()
        for _ in range(items):
            self.seconds.append((now - self._last) / items)
            self.peak_mib.append(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)  # KiB on Linux
        self._last = now

    def say(self, line: str) -> None:
        print(line, file=sys.stderr)


def soak_figures(clock: FrameClock, checkpoints: list[int], written: int, files: int, frames: int) -> dict:
    """The report: peak RSS at each checkpoint and its growth, the per-frame time spread, the counts."""
    peaks = {str(n): round(clock.peak_mib[n - 1], 1) for n in checkpoints}
    first, last = clock.peak_mib[checkpoints[0] - 1], clock.peak_mib[checkpoints[-1] - 1]
    seconds = np.asarray(clock.seconds[1:])  # the first frame also waits for the first decode
    return {
        "frames": frames, "peak_rss_mib_at": peaks,
        "peak_rss_growth_percent": round(100 * (last / first - 1), 2),
        "seconds_per_frame": {"median": round(float(np.median(seconds)), 3),
                              "p05": round(float(np.percentile(seconds, 5)), 3),
                              "p95": round(float(np.percentile(seconds, 95)), 3),
                              "slowest": round(float(seconds.max()), 3)},
        "written_by_run": written, "frames_seen_by_observer": len(clock.seconds), "depth_files": files,
        "every_frame_written_once": written == len(clock.seconds) == files == frames,
    }


def main() -> None:
    prefer_huge_pages()  # the allocator setting of the sdgdepth command, before any tensor
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=500)
    parser.add_argument("--size", default="375x1242", help="HEIGHTxWIDTH of the synthetic frames")
    parser.add_argument("--checkpoints", default="50,250,500", help="frame counts to report the peak RSS at")
    parser.add_argument("--work", type=Path, default=None, help="folder to keep the frames in (default: temporary)")
    add_results_option(parser)
    args = parser.parse_args()
    checkpoints = sorted(int(n) for n in args.checkpoints.split(","))
    if not checkpoints or checkpoints[0] < 2 or checkpoints[-1] > args.frames:
        sys.exit(f"bench_soak: --checkpoints must lie within 2..--frames ({args.frames}), got {args.checkpoints}")
    with tempfile.TemporaryDirectory() as tmp:
        work = args.work or Path(tmp)
        entries = read_manifest(synthetic_dataset(work, args.frames, args.size))
        model = load_model(None, device="cpu", inference_only=True)
        clock = FrameClock()
        out = work / "depth"
        summary = run_inference(model, entries, OutputSpec(out, ("png",)), RunOptions(), clock)
        files = len(list(out.rglob("*.png")))
    figures = soak_figures(clock, checkpoints, summary.written, files, len(entries))
    for key, value in figures.items():
        print(f"{key:28s} {value}")
    write_results("bench_soak", figures, sys.argv[1:], args.results, threads=summary.threads)


if __name__ == "__main__":
    main()
