"""How much a per-pixel choice between the prior and another method could gain on Aloe, and what
photometric evidence picks when it makes that choice.

    python -m benchmarks.eval_headroom [--work runs/real] [--out headroom.json] [--results DIR]

Reads what ``python -m benchmarks.eval_real --work WORK`` wrote (each method's depth
``WORK/PATTERN/METHOD/aloe.png`` and the ground truth under ``WORK/source/``) and reports, per hint
pattern, RMSE / MAE [mm]:

- ``target``: 10 % below the best classical method, the real-photograph bar for the default;
- where the prior (``stereo-guided``) errs: the share of its squared depth error in pixels more than
  2 px off, and the share of pixels those are;
- ``oracle:M``: every pixel takes the prior or method M, whichever is nearer the ground truth. No
  selector can do better with those two candidates; a fusion of them that misses this bar cannot
  reach it by learning;
- ``photometric:K``: every pixel takes, among the prior, SGBM and LiDAR-linear, the candidate whose
  disparity best explains the right image (the least 1 - zero-mean normalised cross-correlation of
  a K x K window of the grey images; OpenCV's remap and box filter); ``+margin`` switches away
  from the prior only when the gain exceeds a tenth of the prior's mean cost. This is the evidence
  a fusion can see without ground truth.

The ground truth is read here for evaluation only; nothing is fitted to it. The figures are saved
in ``eval_headroom.json`` under ``--results DIR`` (default: outside the checkout; the committed one is ``benchmarks/results/eval_headroom.json``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np

from benchmarks.common.aloe import ALOE_BASELINE_M, ALOE_FILES, ALOE_FOCAL_PX, FRAME_ID, PATTERNS, ground_truth_depth
from benchmarks.common.harness import NETWORK, BenchmarkError, add_results_option, names_from, report
from benchmarks.common.real_scenes import oracle, scores
from sdgdepth_cli.core.geometry import depth_to_disparity
from sdgdepth_cli.evaluation.hole_filling import fill_holes_like_devkit
from sdgdepth_cli.io.maps import read_map
from sdgdepth_cli.methods.classical import METHODS

PRIOR = "stereo-guided"
PHOTOMETRIC_CANDIDATES = (PRIOR, "sgbm", "lidar-linear")
WINDOWS = (5, 9)
MARGIN_SHARE = 0.1
FAR_OFF_PX = 2.0
TARGET_SHARE = 0.9


def zncc_cost(left: np.ndarray, right: np.ndarray, disparity: np.ndarray, window: int) -> np.ndarray:
    """``1 - ZNCC`` of each pixel's ``window`` x ``window`` neighbourhood of the grey ``left`` image
    against the grey ``right`` image read at ``x - disparity`` (0 = a perfect match, up to 2)."""
    height, width = left.shape
    xs, ys = np.meshgrid(np.arange(width, dtype=np.float32), np.arange(height, dtype=np.float32))
    warped = cv2.remap(right, xs - disparity.astype(np.float32), ys, cv2.INTER_LINEAR,
                       borderMode=cv2.BORDER_REPLICATE)
    mean = lambda image: cv2.boxFilter(image, -1, (window, window))  # noqa: E731
    mean_left, mean_warped = mean(left), mean(warped)
    covariance = mean(left * warped) - mean_left * mean_warped
    variances = (mean(left * left) - mean_left**2) * (mean(warped * warped) - mean_warped**2)
    return 1.0 - covariance / np.sqrt(np.maximum(variances, 1e-3))


def photometric_choice(depths: np.ndarray, left: np.ndarray, right: np.ndarray, window: int,
                       margin: bool) -> tuple[np.ndarray, float]:
    """Among ``depths`` ``(N, H, W)`` [m] (the prior first), each pixel's candidate of least
    :func:`zncc_cost`, and the share of pixels moved off the prior. With ``margin`` a pixel leaves
    the prior only when the gain exceeds :data:`MARGIN_SHARE` of the prior's mean cost."""
    disparities = depth_to_disparity(depths, ALOE_FOCAL_PX * ALOE_BASELINE_M)
    costs = np.stack([zncc_cost(left, right, disparity, window) for disparity in disparities])
    best = costs.argmin(axis=0)
    if margin:
        best = np.where(costs[0] - costs.min(axis=0) > MARGIN_SHARE * float(costs[0].mean()), best, 0)
    return np.take_along_axis(depths, best[None], axis=0)[0], float((best != 0).mean())


def headroom(work: Path, pattern: str) -> dict[str, dict[str, float]]:
    """The rows of one hint pattern (see the module's docstring)."""
    truth = ground_truth_depth(work / "source" / ALOE_FILES[2])
    depths = {}
    for method in (NETWORK, *METHODS):
        path = work / pattern / method / f"{FRAME_ID}.png"
        if not path.is_file():
            raise BenchmarkError(f"{path}: missing (run python -m benchmarks.eval_real --work {work} first)")
        depths[method] = fill_holes_like_devkit(read_map(path, "depth"))  # as score fills them
    prior = depths[PRIOR]
    scored = {method: scores(depth, truth) for method, depth in depths.items()}
    best = {key: min(scored[m][key] for m in METHODS) for key in ("rmse", "mae")}
    rows = {"target": {key: TARGET_SHARE * value for key, value in best.items()}, **scored}
    fb = ALOE_FOCAL_PX * ALOE_BASELINE_M
    valid = truth > 0
    far_off = valid & (np.abs(depth_to_disparity(prior, fb) - depth_to_disparity(truth, fb)) > FAR_OFF_PX)
    squared = np.where(valid, (prior - truth) ** 2, 0)
    rows["prior far off"] = {"squared_error_share": float(squared[far_off].sum() / squared.sum()),
                             "pixel_share": float(far_off.sum() / valid.sum())}
    for method, depth in depths.items():
        if method != PRIOR:
            rows[f"oracle:{method}"] = scores(oracle(prior, depth, truth), truth)
    grey = [cv2.imread(str(work / "source" / name), cv2.IMREAD_GRAYSCALE).astype(np.float32) for name in ALOE_FILES[:2]]
    candidates = np.stack([depths[m] for m in PHOTOMETRIC_CANDIDATES])
    for window in WINDOWS:
        for margin in (False, True):
            chosen, moved = photometric_choice(candidates, *grey, window, margin)
            rows[f"photometric:{window}{'+margin' if margin else ''}"] = {**scores(chosen, truth), "moved_share": moved}
    return rows


def markdown_table(results: dict[str, dict[str, dict[str, float]]]) -> str:
    """One row per entry and pattern."""
    lines = ["| pattern | row | RMSE | MAE | note |", "|---|---|---|---|---|"]
    for pattern, rows in results.items():
        for name, row in rows.items():
            if "squared_error_share" in row:
                lines.append(f"| {pattern} | {name} | | | {100 * row['squared_error_share']:.1f} % of the squared error "
                             f"in {100 * row['pixel_share']:.1f} % of the pixels |")
                continue
            note = f"{100 * row['moved_share']:.1f} % of the pixels off the prior" if "moved_share" in row else ""
            lines.append(f"| {pattern} | {name} | {row['rmse']:.0f} | {row['mae']:.1f} | {note} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", type=Path, default=Path("runs/real"), help="eval_real.py's working folder")
    parser.add_argument("--patterns", default=",".join(PATTERNS), help="hint patterns, comma separated")
    parser.add_argument("--out", type=Path, help="write the results as JSON here")
    add_results_option(parser)
    args = parser.parse_args()
    report("eval_headroom", lambda: {pattern: headroom(args.work, pattern)
                                     for pattern in names_from(args.patterns, PATTERNS, "--patterns")}, markdown_table, args)


if __name__ == "__main__":
    main()
