"""How well ``infer --save uncertainty`` tells the pixels to trust: sparsification, AUSE, coverage.

    python -m benchmarks.eval_uncertainty --synthetic prep/valgen/manifest.jsonl \\
        [--semi-dense prep/val/manifest.jsonl] [--work runs/uncertainty] [--frames DIR] [--weights W] [--method M]
        [--out report.json] [--results DIR]

Sets: the synthetic held-out frames of ``--synthetic`` (a prepared generic folder with ground
truth: its LiDAR scan lines, and the same frames with 5 % of the ground-truth pixels as uniform
hints), and Middlebury's Aloe with both hint patterns (as ``benchmarks/eval_real.py`` builds and
fetches them; evaluation only). Each set runs through the command line, ``sdgdepth infer --scale
auto --format exr --save uncertainty``, and is scored on every ground-truth pixel of its frames
together:

- the sparsification curve (Ilg et al., ECCV 2018): RMSE of the pixels left after removing the
  fraction f with the largest standard deviation, f = 0, 0.05, ..., 0.95, relative to all pixels;
  the oracle removes the largest errors instead; AUSE is the mean gap between the two curves;
- the RMSE drop at f = 0.1;
- the shares of ground-truth pixels within one and two standard deviations;
- what ``infer --max-uncertainty M`` would mask, for M in :data:`THRESHOLDS_M`: the share of the
  pixels without ground truth (the sky of the synthetic scenes; on Aloe, its unknown pixels) and
  the share of the ground-truth pixels;
- what ``infer --mask-unsupported`` masks (a second run): the same two shares, and the RMSE of the
  ground-truth pixels it keeps and of those it masks (their depth in the first run);
- the ranking and the mask's share again on the ground truth within the hint rows (from the first
  to the last image row with a hint: a LiDAR's vertical field of view, where KITTI's ground truth
  lies), apart from what lies above and below a scan pattern; with ``--semi-dense``, the same
  scan-line frames with ground truth as KITTI has it (semi-dense, where an accumulated LiDAR sees:
  the kitti-completion layout of the same seed), the share of that ground truth the mask blanks.
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

import numpy as np

from benchmarks.common.aloe import PATTERNS, UNIFORM_DENSITY, fetch_aloe, write_dataset
from benchmarks.common.harness import BenchmarkError, add_results_option, report, sdgdepth
from benchmarks.common.held_out import uniform_hint_depth
from benchmarks.common.support_truth import supported_pixels
from sdgdepth_cli.core.geometry import depth_to_disparity
from sdgdepth_cli.inference.support import hint_rows
from sdgdepth_cli.io.images import read_rgb
from sdgdepth_cli.io.manifest import read_manifest
from sdgdepth_cli.io.maps import read_map, write_map

FRACTIONS = np.round(np.arange(0, 1, 0.05), 2)
OFF_PX = 1.0
"""A depth is wrong where its disparity is more than this from the truth's [px]."""
THRESHOLDS_M = (2.0, 5.0, 10.0)


def uniform_dataset(folder: Path, manifest: Path) -> Path:
    """A generic dataset of ``manifest``'s frames with uniform hints drawn from their ground truth."""
    entries = read_manifest(manifest)
    for index, entry in enumerate(entries):
        stem = entry.id.replace("/", "_")
        gt = read_map(entry.gt_depth, "depth")
        for sub, image in (("left", entry.left), ("right", entry.right)):
            (folder / sub).mkdir(parents=True, exist_ok=True)
            shutil.copyfile(image, folder / sub / f"{stem}{Path(image).suffix}")
        write_map(folder / "gt" / f"{stem}.exr", gt, "depth")
        write_map(folder / "lidar" / f"{stem}.exr", uniform_hint_depth(gt, UNIFORM_DENSITY, index), "depth")
    calibration = {"fx": entries[0].focal_px, "baseline": entries[0].baseline_m}
    if any((e.focal_px, e.baseline_m) != (calibration["fx"], calibration["baseline"]) for e in entries):
        raise BenchmarkError(f"{manifest}: frames of several calibrations (one calib.json is written)")
    (folder / "calib.json").write_text(json.dumps(calibration) + "\n", encoding="utf-8")
    return folder


def in_hint_rows(hint_disparity: np.ndarray) -> np.ndarray:
    """``(H, W)`` bool: the pixels of :func:`~sdgdepth_cli.inference.support.hint_rows`."""
    within = np.zeros(hint_disparity.shape, bool)
    within[hint_rows(hint_disparity)] = True
    return within


def pooled_pixels(manifest: Path, out: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Absolute depth errors and standard deviations [m] at every ground-truth pixel of the set,
    the standard deviations at the pixels without ground truth, and which ground-truth pixels lie
    in the hint rows (:func:`in_hint_rows`)."""
    errors, sigmas, unknown, in_rows = [], [], [], []
    for entry in read_manifest(manifest):
        gt = read_map(entry.gt_depth, "depth")
        depth = read_map(out / f"{entry.id}.exr", "depth")
        sigma = read_map(out / "uncertainty" / f"{entry.id}.exr", "depth")
        valid = (gt > 0) & (depth > 0)
        errors.append(np.abs(depth - gt)[valid])
        sigmas.append(sigma[valid])
        unknown.append(sigma[gt <= 0])
        in_rows.append(in_hint_rows(read_map(entry.hint_disparity, "disparity"))[valid])
    return tuple(np.concatenate(parts) for parts in (errors, sigmas, unknown, in_rows))


def sparsification(errors: np.ndarray, order: np.ndarray) -> np.ndarray:
    """RMSE of the pixels left after removing each of :data:`FRACTIONS` first in ``order``,
    relative to the RMSE of all."""
    squared = errors[order] ** 2
    left = np.cumsum(squared[::-1])[::-1]  # left[i]: sum of the squared errors from position i on
    counts = len(squared) - np.arange(len(squared))
    starts = (FRACTIONS * len(squared)).astype(int)
    return np.sqrt(left[starts] / counts[starts]) / np.sqrt(squared.mean())


def uncertainty_quality(errors: np.ndarray, sigmas: np.ndarray,
                        unknown_sigmas: np.ndarray | None = None) -> dict[str, object]:
    """The figures of the module docstring for one set (the masking ones with ``unknown_sigmas``)."""
    curve = sparsification(errors, np.argsort(-sigmas, kind="stable"))
    oracle = sparsification(errors, np.argsort(-errors, kind="stable"))
    tenth = int(np.flatnonzero(FRACTIONS == 0.1)[0])
    return {"ause": float(np.mean(curve - oracle)), "rmse_drop_at_10_percent": float(1 - curve[tenth]),
            "within_1_sigma": float(np.mean(errors <= sigmas)), "within_2_sigma": float(np.mean(errors <= 2 * sigmas)),
            "pixels": int(len(errors)), "sparsification": [round(float(v), 4) for v in curve],
            "oracle": [round(float(v), 4) for v in oracle],
            "masked": {f"{m:g}": {"without_gt": float(np.mean(unknown_sigmas > m)) if len(unknown_sigmas) else None,
                                  "ground_truth": float(np.mean(sigmas > m))}
                       for m in THRESHOLDS_M} if unknown_sigmas is not None else {}}


def ranking_in_hint_rows(errors: np.ndarray, sigmas: np.ndarray, in_rows: np.ndarray) -> dict[str, float]:
    """:func:`uncertainty_quality`'s ranking figures on the ground-truth pixels ``in_rows`` alone
    (none without such pixels)."""
    if not in_rows.any():
        return {}
    quality = uncertainty_quality(errors[in_rows], sigmas[in_rows])
    return {key: quality[key] for key in ("rmse_drop_at_10_percent", "within_1_sigma", "ause", "pixels")}


def mask_quality(manifest: Path, plain: Path, masked: Path) -> dict[str, float]:
    """What the run in ``masked`` (``--mask-unsupported``) blanked, against the run in ``plain``: the
    shares of the pixels without and with ground truth, and the RMSE [mm] of the ground-truth pixels
    kept and of those masked (their depth in ``plain``); then against what the inputs really support
    (:mod:`benchmarks.common.support_truth`): the shares of the unsupported pixels (the sky included) and of
    the supported ones masked, and of the supported ones masked, the share where ``plain``'s disparity
    is more than :data:`OFF_PX` from the truth (the mask dropped a wrong value); the share of the
    ground truth the inputs do not support (what a right mask removes of it), and the share of the
    ground truth in the hint rows (:func:`in_hint_rows`) masked."""
    counts = dict.fromkeys(("no_gt", "no_gt_masked", "gt", "gt_masked", "unsupported", "unsupported_masked",
                            "supported", "supported_masked", "supported_masked_off", "gt_in_rows",
                            "gt_in_rows_masked", "gt_unsupported"), 0)
    squared = {"kept": [], "masked": []}
    for entry in read_manifest(manifest):
        gt = read_map(entry.gt_depth, "depth")
        depth = read_map(plain / f"{entry.id}.exr", "depth")
        blank = read_map(masked / f"{entry.id}.exr", "depth") <= 0
        hints = read_map(entry.hint_disparity, "disparity")
        supported = supported_pixels(gt, hints, read_rgb(entry.left), read_rgb(entry.right), entry.focal_baseline)
        off = np.abs(depth_to_disparity(depth, entry.focal_baseline) - depth_to_disparity(gt, entry.focal_baseline)) > OFF_PX
        for name, region in (("no_gt", gt <= 0), ("gt", gt > 0), ("unsupported", ~supported), ("supported", supported),
                             ("gt_in_rows", (gt > 0) & in_hint_rows(hints))):
            counts[name] += int(region.sum())
            counts[f"{name}_masked"] += int((region & blank).sum())
        counts["supported_masked_off"] += int((supported & blank & off).sum())
        counts["gt_unsupported"] += int(((gt > 0) & ~supported).sum())
        squared["kept"].append(((depth - gt) ** 2)[(gt > 0) & ~blank])
        squared["masked"].append(((depth - gt) ** 2)[(gt > 0) & blank])
    rmse = {key: float(np.sqrt(np.concatenate(values).mean()) * 1000) if sum(map(len, values)) else None
            for key, values in squared.items()}
    share = lambda part, whole: counts[part] / counts[whole] if counts[whole] else None  # noqa: E731
    return {"without_gt": share("no_gt_masked", "no_gt"), "ground_truth": share("gt_masked", "gt"),
            "rmse_kept_mm": rmse["kept"], "rmse_masked_mm": rmse["masked"],
            "unsupported": share("unsupported_masked", "unsupported"), "supported": share("supported_masked", "supported"),
            "supported_masked_off": share("supported_masked_off", "supported_masked"),
            "ground_truth_unsupported": share("gt_unsupported", "gt"),
            "ground_truth_in_hint_rows": share("gt_in_rows_masked", "gt_in_rows")}


def infer_options(weights: Path | None, method: str) -> list[str]:
    """The options of every infer run of the benchmark."""
    return ["--format", "exr", "--scale", "auto", "--method", method, *(["--weights", str(weights)] if weights else [])]


def semi_dense_masked(manifest: Path, masked: Path, options: list[str]) -> float:
    """The share of the ground-truth pixels of ``manifest`` that ``infer --mask-unsupported`` (run
    into ``masked``) blanks."""
    sdgdepth("infer", str(manifest), "--out", str(masked), "--mask-unsupported", *options)
    gt_pixels = blank = 0
    for entry in read_manifest(manifest):
        if entry.gt_depth is None:
            raise BenchmarkError(f"{manifest}: frame '{entry.id}' has no ground truth")
        gt = read_map(entry.gt_depth, "depth") > 0
        gt_pixels += int(gt.sum())
        blank += int((gt & (read_map(masked / f"{entry.id}.exr", "depth") <= 0)).sum())
    if gt_pixels == 0:
        raise BenchmarkError(f"{manifest}: no ground-truth pixel in any frame")
    return blank / gt_pixels


def evaluate(sets: dict[str, Path], work: Path, weights: Path | None, method: str) -> dict[str, dict[str, object]]:
    """Run infer on each prepared set (plain, and with ``--mask-unsupported``) and score its
    uncertainty and its mask."""
    results = {}
    options = infer_options(weights, method)
    for name, manifest in sets.items():
        out, masked = work / "out" / name, work / "masked" / name
        sdgdepth("infer", str(manifest), "--out", str(out), "--save", "uncertainty", *options)
        sdgdepth("infer", str(manifest), "--out", str(masked), "--mask-unsupported", *options)
        errors, sigmas, unknown, in_rows = pooled_pixels(manifest, out)
        results[name] = uncertainty_quality(errors, sigmas, unknown)
        results[name]["in_hint_rows"] = ranking_in_hint_rows(errors, sigmas, in_rows)
        results[name]["mask_unsupported"] = mask_quality(manifest, out, masked)
        print(json.dumps({name: {k: v for k, v in results[name].items() if k not in ("sparsification", "oracle")}}),
              flush=True)
    return results


def prepared(dataset: Path, out: Path) -> Path:
    sdgdepth("prepare", str(dataset), "--out", str(out))
    return out / "manifest.jsonl"


def markdown_table(results: dict[str, dict[str, object]]) -> str:
    masks = " | ".join(f"masked at {m:g} m: no GT / GT" for m in THRESHOLDS_M)
    rows = [f"| set | RMSE drop, 10 % most uncertain removed | AUSE | within 1 sigma | within 2 sigma | {masks} |",
            "|---|---|---|---|---|" + "---|" * len(THRESHOLDS_M)]
    for name, r in results.items():
        shares = " | ".join(_shares(r["masked"].get(f"{m:g}")) for m in THRESHOLDS_M)
        rows.append(f"| {name} | {100 * r['rmse_drop_at_10_percent']:.1f} % | {r['ause']:.3f} | "
                    f"{100 * r['within_1_sigma']:.1f} % | {100 * r['within_2_sigma']:.1f} % | {shares} |")
    rows += ["", "| set | --mask-unsupported masks: no GT / GT | RMSE of the GT pixels kept / masked [mm] | "
                 "unsupported / supported masked | of the supported masked, wrong by > 1 px |", "|---|---|---|---|---|"]
    for name, r in results.items():
        mask = r.get("mask_unsupported")
        if mask:
            masked_rmse = "-" if mask["rmse_masked_mm"] is None else f"{mask['rmse_masked_mm']:.0f}"
            rows.append(f"| {name} | {_shares(mask)} | {mask['rmse_kept_mm']:.0f} / {masked_rmse} | "
                        f"{_percent(mask['unsupported'])} / {_percent(mask['supported'])} | "
                        f"{_percent(mask['supported_masked_off'])} |")
    rows += ["", "| set | GT the inputs do not support | semi-dense GT masked | in the hint rows: GT masked | "
                 "RMSE drop, 10 % most uncertain removed | within 1 sigma |", "|---|---|---|---|---|---|"]
    for name, r in results.items():
        mask, within = r.get("mask_unsupported") or {}, r.get("in_hint_rows") or {}
        rows.append(f"| {name} | {_percent(mask.get('ground_truth_unsupported'))} | "
                    f"{_percent(mask.get('ground_truth_semi_dense'))} | {_percent(mask.get('ground_truth_in_hint_rows'))} | "
                    f"{_percent(within.get('rmse_drop_at_10_percent'))} | {_percent(within.get('within_1_sigma'))} |")
    return "\n".join(rows)


def _percent(share: float | None) -> str:
    return "-" if share is None else f"{100 * share:.1f} %"


def _shares(masked: dict[str, float | None] | None) -> str:
    if not masked:
        return "-"
    unknown = "-" if masked["without_gt"] is None else f"{100 * masked['without_gt']:.1f} %"
    return f"{unknown} / {100 * masked['ground_truth']:.1f} %"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--synthetic", type=Path, required=True, help="prepared held-out manifest with ground truth")
    parser.add_argument("--semi-dense", type=Path, help="the same frames with KITTI's semi-dense ground truth")
    parser.add_argument("--work", type=Path, default=Path("runs/uncertainty"))
    parser.add_argument("--frames", type=Path, help="folder with Aloe's files (default: fetch them)")
    parser.add_argument("--weights", type=Path)
    parser.add_argument("--method", default="network")
    parser.add_argument("--out", type=Path)
    add_results_option(parser)
    options = parser.parse_args()
    report("eval_uncertainty", lambda: measured(options), markdown_table, options)


def measured(options: argparse.Namespace) -> dict[str, dict[str, object]]:
    """:func:`evaluate` on the command line's sets (and the semi-dense share with ``--semi-dense``)."""
    for manifest in (options.synthetic, options.semi_dense):
        if manifest is not None and not manifest.is_file():
            raise BenchmarkError(f"{manifest}: no such manifest (sdgdepth prepare writes one)")
    sets = {"synthetic, scan lines": options.synthetic,
            "synthetic, uniform 5 %": prepared(uniform_dataset(options.work / "synthetic_uniform", options.synthetic),
                                               options.work / "prepared" / "synthetic_uniform")}
    frames = options.frames or fetch_aloe(options.work / "source")
    for pattern in PATTERNS:
        dataset = write_dataset(options.work / f"aloe_{pattern}", frames, pattern)
        sets[f"Aloe, {pattern}"] = prepared(dataset, options.work / "prepared" / f"aloe_{pattern}")
    results = evaluate(sets, options.work, options.weights, options.method)
    if options.semi_dense:
        results["synthetic, scan lines"]["mask_unsupported"]["ground_truth_semi_dense"] = semi_dense_masked(
            options.semi_dense, options.work / "masked" / "semi-dense", infer_options(options.weights, options.method))
    return results


if __name__ == "__main__":
    main()
