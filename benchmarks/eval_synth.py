"""Held-out quality: a model against LiDAR-only linear interpolation and SGBM, overall and by range.

    PYTHONPATH=. python benchmarks/eval_synth.py --manifest prepared/val/manifest.jsonl \\
        [--weights run/model.pt] [--preset lite] [--out report.json]

Without ``--weights`` the bundled ``lite`` weights are used. Scores with ``sdgdepth score``'s
devkit protocol (holes filled, every ground-truth pixel), mean over frames, RMSE/MAE in mm.
"""

from __future__ import annotations

import argparse
import json
import time

import torch

from sdgdepth_cli.baselines import lidar_linear, sgbm_depth
from sdgdepth_cli.io.images import read_rgb
from sdgdepth_cli.io.maps import read_map
from sdgdepth_cli.manifest import read_manifest
from sdgdepth_cli.metrics import DepthRange, score_arrays
from sdgdepth_cli.model import DepthModel, load_model

RANGES = (DepthRange(0, 20), DepthRange(20, 100))
KEYS = ("rmse", "mae", "irmse", "imae")


def evaluate(model: DepthModel, manifest: str, baselines: bool = True) -> dict:
    """Mean RMSE/MAE [mm], iRMSE/iMAE [1/km] per method, overall and per range."""
    preds: dict[str, list] = {"model": []} | ({"lidar_linear": [], "sgbm": []} if baselines else {})
    gts, seconds = [], 0.0
    for entry in read_manifest(manifest):
        left, right = read_rgb(entry.left), read_rgb(entry.right)
        hint_disp = read_map(entry.hint_disparity, "disparity")
        as_tensor = lambda x: torch.from_numpy(x).permute(2, 0, 1)[None].float()  # noqa: E731
        start = time.perf_counter()
        out = model.predict(as_tensor(left), as_tensor(right), torch.from_numpy(hint_disp)[None, None], entry.focal_baseline)
        seconds += time.perf_counter() - start
        preds["model"].append(out["depth"][0].numpy())
        if baselines:
            preds["lidar_linear"].append(lidar_linear(read_map(entry.hint_depth, "depth")))
            preds["sgbm"].append(sgbm_depth(left, right, entry.focal_baseline))
        gts.append(read_map(entry.gt_depth, "depth"))
    report = {"frames": len(gts), "model_seconds_per_frame": round(seconds / max(len(gts), 1), 3), "methods": {}}
    for name, maps in preds.items():
        result = score_arrays(zip(maps, gts), ranges=RANGES)
        report["methods"][name] = {region: {k: round(result.mean[region][k], 1) for k in KEYS} for region in result.mean}
    return report


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--manifest", required=True)
    parser.add_argument("--weights", default=None)
    parser.add_argument("--preset", default="lite")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    report = evaluate(load_model(args.weights, preset=args.preset, device="cpu"), args.manifest)
    text = json.dumps(report, indent=2)
    if args.out:
        with open(args.out, "w", encoding="utf-8") as f:
            f.write(text + "\n")
    print(text)


if __name__ == "__main__":
    main()
