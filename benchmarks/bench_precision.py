"""How far reduced precision moves trained weights' depth from fp32, and how fast it runs, on
prepared frames (the accuracy half of ``infer --precision auto``'s decision).

    python -m benchmarks.bench_precision --manifest runs/sample/prepared/manifest.jsonl \\
        [--weights run/model.pt] [--precisions bf16] [--scale 0.34] [--no-timing] [--threads 2] [--results DIR]

Without ``--weights`` the bundled default weights are used. Frames are resized by ``--scale`` the
way ``infer --scale`` resizes them. Per precision: the mean over frames of ``depth_drift`` (mean
relative depth difference from fp32, what ``auto`` compares with 1 %), the largest per-frame
drift, the sizes the frames ran at, and the median warm seconds per frame of each precision, side
by side. ``--no-timing`` runs each precision once per frame and reports no times: for CPUs
without bf16 kernels, where one warm-up and one timed call of ``official`` would take an hour per
full-size frame. The report is also saved in ``benchmarks/results/bench_precision.json``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys

import torch

from benchmarks.common.harness import add_results_option, write_results
from sdgdepth_cli.inference.auto_precision import depth_drift, timed_predict
from sdgdepth_cli.inference.frames import load_frame
from sdgdepth_cli.inference.runner import stack_frames
from sdgdepth_cli.io.manifest import read_manifest
from sdgdepth_cli.model import load_model


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--manifest", required=True)
    parser.add_argument("--weights", default=None)
    parser.add_argument("--preset", default=None)
    parser.add_argument("--precisions", default="bf16", help="comma-separated, compared with fp32")
    parser.add_argument("--scale", type=float, default=1.0, help="resize frames by this factor first (0 < s <= 1)")
    parser.add_argument("--no-timing", dest="timing", action="store_false",
                        help="one call per precision and frame, no times")
    parser.add_argument("--threads", type=int, default=2)
    add_results_option(parser)
    args = parser.parse_args()
    if not 0 < args.scale <= 1:
        parser.error(f"--scale must be in (0, 1], got {args.scale}")
    torch.set_num_threads(args.threads)
    model = load_model(args.weights, preset=args.preset, device="cpu")
    others = args.precisions.split(",")
    seconds: dict[str, list[float]] = {p: [] for p in ("fp32", *others)}
    drifts: dict[str, list[float]] = {p: [] for p in others}
    sizes: set[tuple[int, int]] = set()
    for entry in read_manifest(args.manifest):
        inputs = stack_frames([load_frame(entry)], model.device, args.scale)
        sizes.add(tuple(inputs[0].shape[-2:]))

        def run(precision: str) -> dict[str, torch.Tensor]:
            if not args.timing:
                return model.predict(*inputs, precision=precision)
            wall, outputs = timed_predict(model, inputs, precision)
            seconds[precision].append(wall)
            return outputs

        reference = run("fp32")
        for precision in others:
            drifts[precision].append(depth_drift(reference["depth"], run(precision)["depth"]))
    report = {"preset": model.preset, "frames": len(drifts[others[0]]), "sizes": sorted(sizes)}
    if args.timing:
        report["median_s"] = {p: round(statistics.median(s), 3) for p, s in seconds.items()}
    report["drift_mean"] = {p: round(statistics.fmean(d), 5) for p, d in drifts.items()}
    report["drift_max"] = {p: round(max(d), 5) for p, d in drifts.items()}
    print(json.dumps(report))
    write_results("bench_precision", report, sys.argv[1:], args.results, threads=args.threads)


if __name__ == "__main__":
    main()
