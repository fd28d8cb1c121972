"""The classical priors of the ``guided`` preset under several joint bilateral settings, against
LiDAR linear interpolation, on held-out frames (no network involved).

    python -m benchmarks.eval_prior --manifest prep/val/manifest.jsonl \\
        --settings 4:9:12,2:8:4,2:8:4:10 [--frames 8] [--hints uniform --hint-density 0.05 --max-depth 100]

Each setting is ``spatial_sigma:radius:colour_sigma[:photometric_scale]`` (the last: the stereo
check against the right image, ``PriorConfig.photometric_scale``). For each it scores the hints' depth average
and their disparity average, the two candidates the fusion starts from (``dense_prior``; the depth
average is the ``image_guided`` baseline), with
``score``'s devkit protocol; prints one JSON line per method, RMSE/MAE in mm overall and by range.
"""

from __future__ import annotations

import argparse
import json
import sys
from itertools import islice

import numpy as np
import torch

from benchmarks.common.harness import add_results_option, write_results
from benchmarks.common.held_out import RANGES, held_out_frames
from sdgdepth_cli.evaluation.metrics import score_arrays
from sdgdepth_cli.methods.classical import lidar_linear
from sdgdepth_cli.model.config import PriorConfig
from sdgdepth_cli.model.prior import dense_prior


def parse_setting(text: str) -> PriorConfig:
    """``"2:6:4"`` -> PriorConfig(spatial_sigma=2, radius=6, colour_sigma=4); ``"2:8:4:10"`` also
    sets photometric_scale=10."""
    sigma, radius, colour, *photometric = text.split(":")
    return PriorConfig(radius=int(radius), spatial_sigma=float(sigma), colour_sigma=float(colour),
                       photometric_scale=float(photometric[0]) if photometric else None)


def both_averages(hint_disparity: np.ndarray, left: np.ndarray, right: np.ndarray, focal_baseline: float,
                  config: PriorConfig) -> tuple[np.ndarray, np.ndarray]:
    """Depths (H, W) of the network's two priors (``dense_prior``): the hints' disparity average
    and their depth average (the latter is ``image_guided``, or ``stereo_guided`` with the check)."""
    image = lambda rgb: torch.from_numpy(rgb.astype(np.float32)).permute(2, 0, 1)[None]  # noqa: E731
    with torch.no_grad():
        priors, _ = dense_prior(torch.from_numpy(hint_disparity)[None, None], image(left), torch.tensor([focal_baseline]),
                                config, image(right))
    depths = [np.where(p > 0, focal_baseline / np.maximum(p, 1e-6), 0).astype(np.float32) for p in priors[0].numpy()]
    return depths[0], depths[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--manifest", required=True)
    parser.add_argument("--settings", default="4:9:12,2:8:4,2:8:4:10",
                        help="comma-separated spatial_sigma:radius:colour_sigma[:photometric_scale]")
    parser.add_argument("--frames", type=int, default=None, help="only the first N frames")
    parser.add_argument("--hints", choices=("prepared", "uniform"), default="prepared")
    parser.add_argument("--hint-density", type=float, default=0.05)
    parser.add_argument("--max-depth", type=float, default=None)
    parser.add_argument("--threads", type=int, default=2)
    add_results_option(parser)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    settings = {text: parse_setting(text) for text in args.settings.split(",")}
    preds: dict[str, list] = {"lidar_linear": []}
    gts = []
    frames = held_out_frames(args.manifest, args.hints, args.hint_density, args.max_depth)
    for entry, left, right, gt, hint_depth, hint_disparity in islice(frames, args.frames):
        preds["lidar_linear"].append(lidar_linear(hint_depth))
        for text, config in settings.items():
            by_disparity, by_depth = both_averages(hint_disparity, left, right, entry.focal_baseline, config)
            preds.setdefault(f"depth_average {text}", []).append(by_depth)
            preds.setdefault(f"disparity_average {text}", []).append(by_disparity)
        gts.append(gt)
    rows = []
    for name, maps in preds.items():
        result = score_arrays(zip(maps, gts), ranges=RANGES)
        rows.append({"method": name, "frames": len(gts),
                     **{region: {k: round(result.mean[region][k], 1) for k in ("rmse", "mae")} for region in result.mean}})
        print(json.dumps(rows[-1]))
    write_results("eval_prior", {"rows": rows}, sys.argv[1:], args.results, threads=args.threads)


if __name__ == "__main__":
    main()
