"""Real photographs, many scenes: the default network against every classical method and the
prior-or-SGBM oracle on Middlebury scene folders, each scene scored with weights that never saw it.

    python -m benchmarks.eval_real_scenes --scenes runs/middlebury [--work runs/real_scenes] \\
        [--weights W | --held-out-weights DIR] [--patterns uniform,scan-lines] [--methods M,...] \\
        [--out report.json] [--results DIR]

``--scenes`` is a folder of Middlebury scenes (``python -m tools.middlebury_scenes`` writes
the named ones). Per hint pattern the folder is prepared as a user prepares it (``sdgdepth prepare
--layout middlebury --hints uniform|lines``; 5 % uniform pixels, or scan lines holding 4 % of the
pixels, seed 0), and every method runs through ``sdgdepth infer --scale auto``. The network runs
with ``--weights`` (default: the bundled ones), or, with ``--held-out-weights DIR``, scene ``S``
with ``DIR/S.pt``: the leave-one-scene-out checkpoint trained without ``S``
(``python -m tools.train_real``). Each map is read back from infer's PNG, holes filled as
``score`` fills them, and scored against the scene's dense ground truth (RMSE / MAE [mm]).

Per scene and pattern: every classical method, the network, and the oracle (each pixel the prior,
``stereo-guided``, or SGBM, whichever is nearer the truth: no selector of the two does better).
Per pattern: the geometric mean over scenes of the network's RMSE and MAE divided by the best
classical method's, and the worst scene's ratio. Saved in ``eval_real_scenes.json`` under ``--results DIR`` (default: outside the checkout; the committed one is ``benchmarks/results/eval_real_scenes.json``).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from benchmarks.common.harness import NETWORK, BenchmarkError, add_results_option, names_from, report, sdgdepth
from benchmarks.common.real_scenes import oracle, scene_file_name, scores
from sdgdepth_cli.evaluation.hole_filling import fill_holes_like_devkit
from sdgdepth_cli.io.manifest import read_manifest, write_manifest
from sdgdepth_cli.io.maps import read_map
from sdgdepth_cli.methods.classical import METHODS

PATTERNS = {"uniform": ("uniform", 0.05), "scan-lines": ("lines", 0.04)}
"""Each pattern's ``prepare --hints`` and ``--hint-density``."""
HINT_SEED = 0
PRIOR, PARTNER = "stereo-guided", "sgbm"
ORACLE = "oracle"


def prepared(scenes: Path, folder: Path, pattern: str) -> Path:
    """``scenes`` prepared with ``pattern``'s hints into ``folder``; its manifest."""
    hints, density = PATTERNS[pattern]
    sdgdepth("prepare", str(scenes), "--layout", "middlebury", "--hints", hints, "--hint-density", str(density),
             "--seed", str(HINT_SEED), "--out", str(folder), "--overwrite")
    return folder / "manifest.jsonl"


def scene_manifests(manifest: Path) -> dict[str, Path]:
    """One manifest per scene under ``manifest``'s folder, by frame id."""
    out = {}
    for entry in read_manifest(manifest):
        path = manifest.parent / "scenes" / f"{scene_file_name(entry.id)}.jsonl"
        path.parent.mkdir(parents=True, exist_ok=True)
        write_manifest(path, [entry])
        out[entry.id] = path
    return out


def network_runs(manifest: Path, out: Path, weights: Path | None, held_out: Path | None) -> dict[str, Path]:
    """The network's depth folders by scene: one run over every scene with ``weights``, or one run
    per scene with its held-out checkpoint ``held_out/<scene>.pt``."""
    ids = [entry.id for entry in read_manifest(manifest)]
    if held_out is None:
        sdgdepth("infer", str(manifest), "--out", str(out), "--scale", "auto", "--overwrite",
                 *(["--weights", str(weights)] if weights else []))
        return {scene: out for scene in ids}
    folders = {}
    for scene, scene_manifest in scene_manifests(manifest).items():
        checkpoint = held_out / f"{scene_file_name(scene)}.pt"
        if not checkpoint.is_file():
            raise BenchmarkError(f"{checkpoint}: no held-out checkpoint for scene {scene!r}")
        folders[scene] = out / scene_file_name(scene)
        sdgdepth("infer", str(scene_manifest), "--out", str(folders[scene]), "--scale", "auto", "--overwrite",
                 "--weights", str(checkpoint))
    return folders


def read_depth(folder: Path, scene: str) -> np.ndarray:
    """infer's depth of ``scene`` in ``folder``, holes filled as ``score`` fills them."""
    return fill_holes_like_devkit(read_map(folder / f"{scene}.png", "depth"))


def evaluate_pattern(scenes: Path, work: Path, pattern: str, methods: tuple[str, ...], weights: Path | None,
                     held_out: Path | None) -> dict[str, dict[str, dict[str, float]]]:
    """Per scene, per method (and the oracle), the scores of one hint pattern."""
    manifest = prepared(scenes, work / pattern / "prepared", pattern)
    entries = {entry.id: entry for entry in read_manifest(manifest)}
    folders = {method: {scene: work / pattern / method for scene in entries} for method in methods if method != NETWORK}
    for method in folders:
        sdgdepth("infer", str(manifest), "--out", str(work / pattern / method), "--scale", "auto", "--overwrite",
                 "--method", method)
    if NETWORK in methods:
        folders[NETWORK] = network_runs(manifest, work / pattern / NETWORK, weights, held_out)
    results = {}
    for scene, entry in entries.items():
        truth = read_map(entry.gt_depth)
        depths = {method: read_depth(by_scene[scene], scene) for method, by_scene in folders.items()}
        rows = {method: scores(depth, truth) for method, depth in depths.items()}
        if PRIOR in depths and PARTNER in depths:
            rows[ORACLE] = scores(oracle(depths[PRIOR], depths[PARTNER], truth), truth)
        results[scene] = rows
        print(json.dumps({pattern: {scene: rows}}), file=sys.stderr, flush=True)
    return results


def standing(results: dict[str, dict[str, dict[str, float]]]) -> dict[str, float]:
    """Over scenes: the geometric mean and the largest of network / best classical, RMSE and MAE."""
    out = {}
    for key in ("rmse", "mae"):
        ratios = [rows[NETWORK][key] / min(rows[m][key] for m in METHODS if m in rows) for rows in results.values()]
        out[f"{key}_geometric_mean"] = math.exp(sum(map(math.log, ratios)) / len(ratios))
        out[f"{key}_worst"] = max(ratios)
    return out


def markdown_table(figures: dict) -> str:
    """Per pattern and scene: RMSE / MAE of the best classical method, the network and the oracle;
    then the standing per pattern."""
    lines = ["| pattern | scene | best classical | network | oracle prior-or-SGBM |", "|---|---|---|---|---|"]
    for pattern, by_scene in figures["scenes"].items():
        for scene, rows in by_scene.items():
            classical = [m for m in METHODS if m in rows]
            best = {key: min(rows[m][key] for m in classical) for key in ("rmse", "mae")} if classical else None
            cell = lambda row: f"{row['rmse']:.0f} / {row['mae']:.0f}" if row else ""  # noqa: E731
            lines.append(f"| {pattern} | {scene} | {cell(best)} | {cell(rows.get(NETWORK))} | {cell(rows.get(ORACLE))} |")
    lines += ["", "| pattern | RMSE ratio (geo. mean) | MAE ratio (geo. mean) | worst RMSE | worst MAE |", "|---|---|---|---|---|"]
    for pattern, row in figures.get("standing", {}).items():
        lines.append(f"| {pattern} | {row['rmse_geometric_mean']:.3f} | {row['mae_geometric_mean']:.3f} | "
                     f"{row['rmse_worst']:.3f} | {row['mae_worst']:.3f} |")
    return "\n".join(lines)


def measured(args: argparse.Namespace) -> dict:
    """Every pattern's scores and, where the network and a classical method ran, its standing."""
    if args.weights and args.held_out_weights:
        raise BenchmarkError("--weights and --held-out-weights exclude each other")
    patterns = names_from(args.patterns, tuple(PATTERNS), "--patterns")
    methods = names_from(args.methods, (NETWORK, *METHODS), "--methods")
    by_pattern = {pattern: evaluate_pattern(args.scenes, args.work, pattern, methods, args.weights,
                                            args.held_out_weights) for pattern in patterns}
    figures: dict = {"weights": str(args.held_out_weights or args.weights or "bundled"),
                     "held_out": args.held_out_weights is not None, "scenes": by_pattern}
    if NETWORK in methods and set(methods) & set(METHODS):
        figures["standing"] = {pattern: standing(results) for pattern, results in by_pattern.items()}
    return figures


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=Path, required=True, help="folder of Middlebury scene folders")
    parser.add_argument("--work", type=Path, default=Path("runs/real_scenes"), help="working folder")
    parser.add_argument("--weights", type=Path, help="checkpoint of the network for every scene (default: bundled)")
    parser.add_argument("--held-out-weights", type=Path, help="folder of <scene>.pt, each trained without its scene")
    parser.add_argument("--patterns", default=",".join(PATTERNS), help="hint patterns, comma separated")
    parser.add_argument("--methods", default=",".join((NETWORK, *METHODS)),
                        help="methods, comma separated (default: the network and every classical one)")
    parser.add_argument("--out", type=Path, help="write the results as JSON here")
    add_results_option(parser)
    args = parser.parse_args()
    report("eval_real_scenes", lambda: measured(args), markdown_table, args)


if __name__ == "__main__":
    main()
