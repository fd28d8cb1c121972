"""Adaptation without ground truth: the default network before and after ``sdgdepth adapt``.

    python -m benchmarks.eval_adapt aloe [--minutes 10] [--work runs/eval_adapt]
    python -m benchmarks.eval_adapt new-rig --photos DIR [--minutes 20] [--frames 30 --held-out 16]

``aloe``: Middlebury's Aloe pair with its two simulated hint patterns (``eval_real``), adapted
on its own images and hints, then scored against its ground truth; this is what a user does with
a recording, and the ground truth is read only by ``score``. ``new-rig``: synthetic frames of a
kind the bundle never saw in training: flying objects textured with real photographs
(``synth --scenes flying``) on a narrower camera (384x640, so another focal length), with
LiDAR-like hints of 32 scan lines simulated from the ground truth instead of the 64-beam scan;
adapted on ``--frames`` unlabelled frames and scored on ``--held-out`` others of the same rig.
Every step goes through the CLI (``synth``, ``prepare``, ``adapt``, ``infer``, ``score``); prints
one Markdown table and, with ``--out``, the JSON figures; they are also saved in
``eval_adapt.json`` under ``--results DIR`` (default: outside the checkout; the committed one is ``benchmarks/results/eval_adapt.json``).
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

from benchmarks.common.aloe import ALOE_FILES, PATTERNS, fetch_aloe, scan_line_hint_depth, write_dataset
from benchmarks.common.harness import BenchmarkError, add_results_option, report, sdgdepth
from sdgdepth_cli.io.maps import read_map, write_map

NEW_RIG_SIZE = "384x640"
NEW_RIG_LINES = 32
NEW_RIG_SEEDS = (40, 41)
"""Synth seeds of the adaptation frames and of the held-out frames."""


def infer_and_score(manifest: Path, out: Path, weights: Path | None) -> dict[str, float]:
    """``infer --scale auto`` (the bundled weights, or ``weights``) and ``score``: RMSE / MAE mm."""
    options = ["--weights", str(weights)] if weights else []
    sdgdepth("infer", str(manifest), "--out", str(out), "--scale", "auto", "--overwrite", *options)
    metrics = sdgdepth("score", str(out), "--manifest", str(manifest))["metrics"]["all"]
    return {"rmse": float(metrics["rmse"]), "mae": float(metrics["mae"])}


def adapt_and_score(train: Path, test: Path, work: Path, minutes: float) -> dict[str, object]:
    """Score the bundle on ``test``, adapt it on ``train`` for ``minutes``, score the adapted weights."""
    before = infer_and_score(test, work / "before", None)
    report = sdgdepth("adapt", str(train), "--out", str(work / "adapted"), "--minutes", str(minutes))
    after = infer_and_score(test, work / "after", work / "adapted" / "model.pt")
    return {"before": before, "after": after, "steps": report["steps"],
            "hold_out_before": report["hold_out_before"], "hold_out_after": report["hold_out_after"]}


def aloe(work: Path, frames: Path, minutes: float) -> dict[str, dict[str, object]]:
    """Per hint pattern, Aloe adapted on itself (its images and hints only)."""
    results = {}
    for pattern in PATTERNS:
        dataset = write_dataset(work / pattern / "data", frames, pattern)
        sdgdepth("prepare", str(dataset), "--layout", "generic", "--out", str(work / pattern / "prepared"), "--overwrite")
        manifest = work / pattern / "prepared" / "manifest.jsonl"
        results[pattern] = adapt_and_score(manifest, manifest, work / pattern, minutes)
        print(json.dumps({pattern: results[pattern]}), file=sys.stderr, flush=True)
    return results


def new_rig_dataset(folder: Path, photos: Path, seed: int, count: int) -> Path:
    """``count`` flying frames of the new rig (rendered into ``folder/synth``) as a generic dataset
    ``folder/data`` whose ``lidar/`` holds :data:`NEW_RIG_LINES` scan lines drawn from the ground
    truth (depth maps) instead of the rendered 64-beam scan."""
    rendered, dataset = folder / "synth", folder / "data"
    sdgdepth("synth", str(rendered), "-n", str(count), "--size", NEW_RIG_SIZE, "--seed", str(seed), "--layout", "generic",
             "--scenes", "flying", "--photos", str(photos))
    for sub in ("left", "right", "gt", "lidar"):
        (dataset / sub).mkdir(parents=True, exist_ok=True)
    shutil.copyfile(rendered / "calib.json", dataset / "calib.json")
    for gt_path in sorted((rendered / "gt").glob("*.png")):
        for sub in ("left", "right", "gt"):
            shutil.copyfile(rendered / sub / gt_path.name, dataset / sub / gt_path.name)
        gt = read_map(gt_path, "depth")
        write_map(dataset / "lidar" / f"{gt_path.stem}.exr", scan_line_hint_depth(gt, NEW_RIG_LINES, seed=seed), "depth")
    return dataset


def new_rig(work: Path, photos: Path, minutes: float, frames: int, held_out: int) -> dict[str, dict[str, object]]:
    """The new rig: adapt on ``frames`` unlabelled frames, score ``held_out`` others."""
    manifests = []
    for name, seed, count in (("train", NEW_RIG_SEEDS[0], frames), ("test", NEW_RIG_SEEDS[1], held_out)):
        dataset = new_rig_dataset(work / name, photos, seed, count)
        sdgdepth("prepare", str(dataset), "--layout", "generic", "--out", str(work / name / "prepared"), "--overwrite")
        manifests.append(work / name / "prepared" / "manifest.jsonl")
    return {"new-rig": adapt_and_score(*manifests, work, minutes)}


def markdown_table(results: dict[str, dict[str, object]]) -> str:
    """One row per situation: RMSE / MAE before and after, their change, steps, hold-out hint MAE."""
    lines = ["| situation | before RMSE / MAE | after RMSE / MAE | change | steps | hold-out hint MAE before / after |",
             "|---|---|---|---|---|---|"]
    for name, row in results.items():
        b, a = row["before"], row["after"]
        change = f"{100 * (a['rmse'] / b['rmse'] - 1):+.1f} % / {100 * (a['mae'] / b['mae'] - 1):+.1f} %"
        lines.append(f"| {name} | {b['rmse']:.0f} / {b['mae']:.0f} | {a['rmse']:.0f} / {a['mae']:.0f} | {change} | "
                     f"{row['steps']} | {row['hold_out_before']['mae_mm']:.0f} / {row['hold_out_after']['mae_mm']:.0f} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("situation", choices=("aloe", "new-rig"))
    parser.add_argument("--work", type=Path, default=Path("runs/eval_adapt"))
    parser.add_argument("--minutes", type=float, default=None, help="adaptation time (default 10 for aloe, 20 new-rig)")
    parser.add_argument("--aloe", type=Path, help=f"folder with {', '.join(ALOE_FILES)} (default: fetch them)")
    parser.add_argument("--photos", type=Path, help="new-rig: photographs for the flying scenes")
    parser.add_argument("--frames", type=int, default=30)
    parser.add_argument("--held-out", type=int, default=16)
    parser.add_argument("--out", type=Path)
    add_results_option(parser)
    args = parser.parse_args()
    report("eval_adapt", lambda: measured(args), markdown_table, args)


def measured(args: argparse.Namespace) -> dict:
    """The command line's situation, adapted and scored."""
    if args.situation == "aloe":
        return aloe(args.work, args.aloe or fetch_aloe(args.work / "source"), args.minutes or 10.0)
    if args.photos is None:
        raise BenchmarkError("new-rig needs --photos DIR (python -m tools.fetch_photographs makes one)")
    return new_rig(args.work, args.photos, args.minutes or 20.0, args.frames, args.held_out)


if __name__ == "__main__":
    main()
