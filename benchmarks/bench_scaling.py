"""Time and peak memory of ``predict`` against image size, and what ``--scale 0.5`` costs in quality.

Each (preset, size) runs in its own process, so its peak resident memory (``VmHWM``) is that
one forward pass's and no earlier one's: load the model, one ``predict`` on a generated frame,
report. ``official`` runs the reference fixture's stand-in weights (the authors' network and
cost, meaningless values), ``lite`` and ``guided`` their bundled weights, each loaded as ``infer``
loads it (the folded network alone). ``--fit`` fits the per-preset linear
memory model of :mod:`sdgdepth_cli.inference.memory` to the measured peaks and prints it.

    python -m benchmarks.bench_scaling --threads 1                       # the table, both presets
    python -m benchmarks.bench_scaling --threads 1 --sizes 256x512,384x1280 --fit
    python -m benchmarks.bench_scaling --threads 1 --quality --frames 2  # scale 0.5 against 1 at 750x2484

The quality part renders ``sdgdepth synth --size 750x2484`` frames, runs ``infer`` (default
preset) at scale 1 and 0.5 and scores both at the full size with ``sdgdepth score``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks.common.harness import add_results_option, write_results
from sdgdepth_cli.runtime.heap import prefer_huge_pages

DEFAULT_SIZES = "256x512,384x1280,768x1280,1152x1920"
PRESETS = ("official", "lite", "guided")
SCORED = ("mae", "rmse", "abs_rel", "delta1", "d1")
"""Metrics of ``sdgdepth score`` the quality part reports (all pixels; mm, mm, ratio, fraction, %)."""


def parse_size(text: str) -> tuple[int, int]:
    height, width = (int(v) for v in text.lower().split("x"))
    return height, width


def measure_here(preset: str, height: int, width: int) -> dict[str, float]:
    """One ``predict`` at ``height x width`` in this process, the model loaded as ``infer`` loads it:
    seconds, RSS before and peak [MiB]."""
    from benchmarks.common.timing import load_preset, synthetic_frame
    from sdgdepth_cli.inference.memory import current_rss_mib, peak_rss_mib

    model = load_preset(preset, inference_only=True)
    frame = synthetic_frame(height, width)
    loaded_mib = current_rss_mib()
    tick = time.perf_counter()
    model.predict(*frame)
    return {"seconds": time.perf_counter() - tick, "loaded_rss_mib": loaded_mib, "peak_rss_mib": peak_rss_mib()}


def measure(preset: str, height: int, width: int, threads: int) -> dict[str, float]:
    """:func:`measure_here` in a fresh process with ``threads`` threads."""
    env = {**os.environ, "OMP_NUM_THREADS": str(threads), "MKL_NUM_THREADS": str(threads)}
    command = [sys.executable, "-m", "benchmarks.bench_scaling", "--measure-one", preset, f"{height}x{width}"]
    done = subprocess.run(command, capture_output=True, text=True, env=env, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def fit(rows: list[dict]) -> dict[str, tuple[float, float]]:
    """Least-squares ``peak MiB = base + per_mpx * padded megapixels`` per preset."""
    from sdgdepth_cli.inference.memory import padded_megapixels
    from sdgdepth_cli.model.config import PRESETS as CONFIGS

    models = {}
    for preset in {r["preset"] for r in rows}:
        mine = [r for r in rows if r["preset"] == preset]
        multiple = CONFIGS[preset].size_multiple
        x = np.array([padded_megapixels(r["height"], r["width"], multiple) for r in mine])
        y = np.array([r["peak_rss_mib"] for r in mine])
        per_mpx, base = np.polyfit(x, y, 1) if len(mine) > 1 else (0.0, float(y[0]))
        models[preset] = (round(float(base)), round(float(per_mpx)))
    return models


def sdgdepth(*args: str, threads: int) -> dict:
    """Run one ``sdgdepth`` command with ``--json``; its summary, or exit with its error line."""
    done = subprocess.run([sys.executable, "-c", "from sdgdepth_cli.cli.main import main; main()", *args, "--json"],
                          capture_output=True, text=True, env={**os.environ, "OMP_NUM_THREADS": str(threads)})
    if done.returncode != 0:
        sys.exit(f"sdgdepth {args[0]} failed: {done.stderr.strip()}")
    return json.loads(done.stdout)


def quality(frames: int, size: str, threads: int) -> dict[str, dict]:
    """Score ``infer`` (default preset) at scale 1 and 0.5 on synthetic frames of ``size``, at the full size."""
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        manifest = str(root / "prepared" / "manifest.jsonl")
        sdgdepth("synth", str(root / "synth"), "--frames", str(frames), "--size", size, "--layout", "kitti-completion",
                 "--jobs", "1", threads=threads)
        sdgdepth("prepare", str(root / "synth"), "--out", str(root / "prepared"), threads=threads)
        for scale in ("1", "0.5"):
            out = str(root / f"scale{scale}")
            infer = sdgdepth("infer", manifest, "--out", out, "--scale", scale, "--io-threads", "1", threads=threads)
            scored = sdgdepth("score", out, "--manifest", manifest, "--jobs", "1", threads=threads)
            results[scale] = {"network_s_per_frame": round(infer["network_seconds_per_frame"], 2),
                              "peak_rss_mib": round(infer["peak_rss_mib"]),
                              **{key: round(scored["metrics"]["all"][key], 4) for key in SCORED}}
    return results


def main() -> None:
    prefer_huge_pages()  # the allocator setting of the sdgdepth command, before any tensor
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sizes", default=DEFAULT_SIZES, help="comma-separated HEIGHTxWIDTH list")
    parser.add_argument("--presets", default=",".join(PRESETS))
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--fit", action="store_true", help="also print the fitted memory model")
    parser.add_argument("--quality", action="store_true", help="only the quality cost of --scale 0.5")
    parser.add_argument("--frames", type=int, default=2, help="--quality: synthetic frames to score")
    parser.add_argument("--quality-size", default="750x2484", help="--quality: HEIGHTxWIDTH of the frames")
    parser.add_argument("--measure-one", nargs=2, metavar=("PRESET", "SIZE"), help=argparse.SUPPRESS)
    add_results_option(parser)
    args = parser.parse_args()

    if args.measure_one:
        print(json.dumps(measure_here(args.measure_one[0], *parse_size(args.measure_one[1]))))
        return
    if args.quality:
        print(json.dumps(quality(args.frames, args.quality_size, args.threads)))
        return
    from sdgdepth_cli.inference.memory import estimate_peak_mib

    rows = []
    for preset in args.presets.split(","):
        for size in args.sizes.split(","):
            height, width = parse_size(size)
            row = {"preset": preset, "height": height, "width": width,
                   **measure(preset, height, width, args.threads)}
            row["estimated_peak_mib"] = estimate_peak_mib(preset, height, width)
            rows.append(row)
            print(f"{preset:9s} {height:5d}x{width:<5d} {row['seconds']:8.2f} s  peak {row['peak_rss_mib']:7.0f} MiB"
                  f"  (loaded {row['loaded_rss_mib']:5.0f}, model estimate {row['estimated_peak_mib'] or 0:7.0f})",
                  flush=True)
    figures = {"threads": args.threads, "rows": rows, "load_average": os.getloadavg()[0]}
    print(json.dumps(figures))
    if args.fit:
        figures["fit_base_mib_per_megapixel"] = fit(rows)
        print(json.dumps({"fit_base_mib_per_megapixel": figures["fit_base_mib_per_megapixel"]}))
    write_results("bench_scaling", figures, sys.argv[1:], args.results, threads=args.threads)


if __name__ == "__main__":
    main()
