"""How far reduced precision moves trained weights' depth from fp32, and how fast it runs, on
prepared frames (the accuracy half of ``infer --precision auto``'s decision).

    PYTHONPATH=. python benchmarks/precision_drift.py --manifest runs/sample/prepared/manifest.jsonl \\
        [--weights run/model.pt] [--precisions bf16] [--threads 2]

Without ``--weights`` the bundled default weights are used. Per precision: the mean over frames of
``depth_drift`` (mean relative depth difference from fp32, what ``auto`` compares with 1 %), the
largest per-frame drift, and the median warm seconds per frame of each precision, side by side.
"""

from __future__ import annotations

import argparse
import json
import statistics

import torch

from sdgdepth_cli.inference.auto_precision import depth_drift, timed_predict
from sdgdepth_cli.io.images import read_rgb
from sdgdepth_cli.io.maps import read_map
from sdgdepth_cli.manifest import read_manifest
from sdgdepth_cli.model import load_model


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--manifest", required=True)
    parser.add_argument("--weights", default=None)
    parser.add_argument("--preset", default=None)
    parser.add_argument("--precisions", default="bf16", help="comma-separated, compared with fp32")
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    model = load_model(args.weights, preset=args.preset, device="cpu")
    others = args.precisions.split(",")
    seconds: dict[str, list[float]] = {p: [] for p in ("fp32", *others)}
    drifts: dict[str, list[float]] = {p: [] for p in others}
    for entry in read_manifest(args.manifest):
        image = lambda path: torch.from_numpy(read_rgb(path)).permute(2, 0, 1)[None].float()  # noqa: E731
        hint = torch.from_numpy(read_map(entry.hint_disparity, "disparity"))[None, None]
        inputs = (image(entry.left), image(entry.right), hint, entry.focal_baseline)
        wall, reference = timed_predict(model, inputs, "fp32")
        seconds["fp32"].append(wall)
        for precision in others:
            wall, outputs = timed_predict(model, inputs, precision)
            seconds[precision].append(wall)
            drifts[precision].append(depth_drift(reference["depth"], outputs["depth"]))
    print(json.dumps({
        "preset": model.preset, "frames": len(seconds["fp32"]),
        "median_s": {p: round(statistics.median(s), 3) for p, s in seconds.items()},
        "drift_mean": {p: round(statistics.fmean(d), 5) for p, d in drifts.items()},
        "drift_max": {p: round(max(d), 5) for p, d in drifts.items()},
    }))


if __name__ == "__main__":
    main()
