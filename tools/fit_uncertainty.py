"""Fit the constants of ``sdgdepth_cli/inference/uncertainty.py`` to a method's errors on training frames.

    python -m tools.fit_uncertainty --set prep/gen5/manifest.jsonl out/gen5 \\
        [--set MANIFEST PREDICTIONS ...] [--samples 200000] [--out fit.json] [--results DIR]

Each ``--set`` is a prepared manifest of training scenes with ground truth (never an evaluation
set) and the folder of ``sdgdepth infer --format exr`` depth maps of its frames; the sets weigh
the same (``--samples`` pixels each). The fit maximises the likelihood of the depth
errors under a Laplace distribution of standard deviation ``sigma_z`` (heavy-tailed, as completion
errors are: a Gaussian fit inflates every sigma to cover the few gross errors), over the four
constants, on a seeded sample of ground-truth pixels; it prints the constants, the share of
pixels within one and two standard deviations and how much RMSE drops when the 10 % most uncertain
pixels are removed, on the same frames. The fitted constants are then scaled by one factor so that
68 % of the errors lie within one standard deviation, as for a normal distribution
(:func:`calibrated`). The result is also saved in ``benchmarks/results/fit_uncertainty.json``.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict, astuple, replace
from pathlib import Path

import numpy as np

from benchmarks.common.harness import add_results_option, write_results
from sdgdepth_cli.core.geometry import depth_to_disparity
from sdgdepth_cli.inference.support import SIGMA_MARGIN, unsupported_pixels
from sdgdepth_cli.inference.uncertainty import MAX_SIGMA_M, UncertaintyModel, edge_range, feature_sigma, hint_reach
from sdgdepth_cli.io.images import read_rgb
from sdgdepth_cli.io.manifest import read_manifest
from sdgdepth_cli.io.maps import read_map

NORMAL_ONE_SIGMA = 0.6827
"""The share of a normal distribution within one standard deviation."""
START = UncertaintyModel(floor=0.3, edge_gain=0.3, reach_gain=0.05, unsupported_gain=0.3)
"""Where the search starts (any positive constants do: the likelihood has one optimum here)."""


def pixel_samples(manifest: Path, predictions: Path, samples: int, seed: int = 0,
                  stereo_margin: int = SIGMA_MARGIN) -> dict[str, np.ndarray]:
    """Depth errors [m], depths, focal x baselines and the three features at a seeded sample of every
    frame's ground-truth pixels (the unsupported one with the stereo evidence ``stereo_margin`` px
    inside its region)."""
    rng = np.random.default_rng(seed)
    entries = read_manifest(manifest)
    per_frame = max(1, samples // len(entries))
    columns: dict[str, list[np.ndarray]] = {name: [] for name in ("error", "depth", "focal_baseline", "edge", "reach", "unsupported")}
    for entry in entries:
        gt = read_map(entry.gt_depth, "depth")
        depth = read_map(predictions / f"{entry.id}.exr", "depth")
        hint = read_map(entry.hint_disparity, "disparity")
        fb = entry.focal_baseline
        disparity = depth_to_disparity(depth, fb)
        rows, cols = np.nonzero((gt > 0) & (depth > 0))
        pick = rng.choice(len(rows), min(per_frame, len(rows)), replace=False)
        rows, cols = rows[pick], cols[pick]
        columns["error"].append(depth[rows, cols] - gt[rows, cols])
        columns["depth"].append(depth[rows, cols])
        columns["focal_baseline"].append(np.full(len(rows), fb))
        columns["edge"].append(edge_range(disparity)[rows, cols])
        columns["reach"].append(hint_reach(hint)[rows, cols])
        unsupported = unsupported_pixels(depth, read_rgb(entry.left), read_rgb(entry.right), hint, fb,
                                         margin=stereo_margin)
        columns["unsupported"].append(unsupported[rows, cols].astype(np.float32))
    return {name: np.concatenate(parts) for name, parts in columns.items()}


def sigma_of(model: UncertaintyModel, data: dict[str, np.ndarray]) -> np.ndarray:
    """``sigma_z`` [m] at the sampled pixels, as :func:`~sdgdepth_cli.inference.uncertainty.depth_sigma` has it."""
    sigma_d = feature_sigma(model, data["edge"], data["reach"], data["unsupported"]).astype(np.float64)
    return np.minimum(sigma_d * data["depth"] ** 2 / data["focal_baseline"], MAX_SIGMA_M)


def negative_log_likelihood(model: UncertaintyModel, data: dict[str, np.ndarray]) -> float:
    """Mean negative log-likelihood of the errors, Laplace of standard deviation sigma (scale sigma / sqrt 2)."""
    scale = sigma_of(model, data) / np.sqrt(2)
    return float(np.mean(np.log(2 * scale) + np.abs(data["error"]) / scale))


def quality(model: UncertaintyModel, data: dict[str, np.ndarray]) -> dict[str, float]:
    """Within one / two standard deviations, and the RMSE drop when the 10 % most uncertain go."""
    sigma, error = sigma_of(model, data), np.abs(data["error"])
    kept = np.argsort(sigma)[: int(0.9 * len(sigma))]
    return {"within_1_sigma": float(np.mean(error <= sigma)), "within_2_sigma": float(np.mean(error <= 2 * sigma)),
            "rmse_drop_at_10_percent": float(1 - np.sqrt(np.mean(error[kept] ** 2)) / np.sqrt(np.mean(error ** 2)))}


def fit(data: dict[str, np.ndarray], rounds: int = 40) -> UncertaintyModel:
    """The constants of least negative log-likelihood: a coordinate search in log space from
    :data:`START`, each constant scaled up or down by a step that halves when neither helps."""
    model, step = START, 2.0
    best = negative_log_likelihood(model, data)
    for _ in range(rounds):
        improved = False
        for name in ("floor", "edge_gain", "reach_gain", "unsupported_gain"):
            for factor in (step, 1 / step):
                candidate = replace(model, **{name: getattr(model, name) * factor})
                score = negative_log_likelihood(candidate, data)
                if score < best:
                    model, best, improved = candidate, score, True
        if not improved:
            step = np.sqrt(step)
            if step < 1.01:
                break
    return model


def calibrated(model: UncertaintyModel, data: dict[str, np.ndarray], share: float = NORMAL_ONE_SIGMA) -> UncertaintyModel:
    """``model`` with its constants scaled by one factor (its ranking of the pixels kept) so
    that ``share`` of the errors lie within one standard deviation: the likelihood fit alone puts
    94 % there, completion errors being far more peaked than a Laplace's."""
    low, high = 1e-3, 1e3
    for _ in range(60):  # bisection on a log scale: the share grows with the factor
        middle = np.sqrt(low * high)
        scaled = UncertaintyModel(*(middle * v for v in astuple(model)))
        low, high = (middle, high) if quality(scaled, data)["within_1_sigma"] < share else (low, middle)
    return UncertaintyModel(*(low * v for v in astuple(model)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--set", nargs=2, action="append", required=True, type=Path,
                        metavar=("MANIFEST", "PREDICTIONS"), help="training frames and their predictions")
    parser.add_argument("--samples", type=int, default=200_000, help="pixels sampled per set")
    parser.add_argument("--stereo-margin", type=int, default=SIGMA_MARGIN,
                        help="px inside its region that stereo evidence counts (default: the standard deviation's)")
    parser.add_argument("--out", type=Path)
    add_results_option(parser)
    options = parser.parse_args()
    samples = [pixel_samples(manifest, predictions, options.samples, stereo_margin=options.stereo_margin)
               for manifest, predictions in options.set]
    data = {name: np.concatenate([sample[name] for sample in samples]) for name in samples[0]}
    model = calibrated(fit(data), data)
    result = {"model": asdict(model), **quality(model, data),
              "pixels": int(len(data["error"]))}
    print(json.dumps(result))
    if options.out:
        options.out.write_text(json.dumps(result, indent=2) + "\n")
    write_results("fit_uncertainty", result, sys.argv[1:], options.results, module="tools.fit_uncertainty")


if __name__ == "__main__":
    main()
