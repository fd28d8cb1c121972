"""Real photographs: the default network against every classical method on Middlebury's Aloe pair.

    python -m benchmarks.eval_real [--work runs/real] [--frames DIR] \\
        [--weights W] [--knockouts] [--patterns uniform,scan-lines] [--out report.json] [--results DIR]

Aloe (Middlebury 2006, 1282x1110) is a real stereo photograph with dense ground-truth disparity;
Debian's ``opencv-doc`` package ships it. Without ``--frames`` the package is fetched with
``apt-get download`` into ``WORK/source/`` (once) and unpacked with ``dpkg-deb``; ``--frames DIR``
takes ``aloeL.jpg``, ``aloeR.jpg`` and ``aloeGT.png`` from a folder instead. Its pixels are for
evaluation only: nothing is fitted to them, and nothing of them is committed.

Calibration: f = 3740 px and B = 0.160 m (the dataset's full-size figures, the crop offset ignored),
so ground-truth depth f B / d spans 2.8-13.9 m. LiDAR is simulated from the ground truth in two
patterns, seeded: ``uniform`` (5 % of the pixels) and ``scan-lines`` (48 gently curved rows with 10 %
dropout, about 4 % of the pixels). Each pattern becomes a ``generic`` dataset folder
(``left/ right/ lidar/ gt/ calib.json``), prepared once; every method then runs as a user runs it,
``sdgdepth infer --scale auto [--method M]`` followed by ``sdgdepth score --json``, and the table
gives RMSE / MAE [mm], iRMSE / iMAE [1/km] and seconds per frame (infer's own figure).
``--knockouts`` also scores the network with each learned part switched off at inference (the
same weights, see ``benchmarks/common/knockouts.py``), saved as checkpoints that ``infer --weights`` reads.
The figures are saved in ``eval_real.json`` under ``--results DIR`` (default: outside the checkout; the committed one is ``benchmarks/results/eval_real.json``).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import torch

from benchmarks.common.aloe import ALOE_FILES, PATTERNS, fetch_aloe, write_dataset
from benchmarks.common.harness import NETWORK, BenchmarkError, add_results_option, names_from, report, sdgdepth
from benchmarks.common.knockouts import PRIOR_VARIANTS, VARIANTS, knockout_network, prior_only
from sdgdepth_cli.methods.classical import METHODS
from sdgdepth_cli.model import bundled_weights
from sdgdepth_cli.model.checkpoints import network_config, read_checkpoint, save_checkpoint

METRICS = ("rmse", "mae", "irmse", "imae")


def score_method(manifest: Path, out: Path, method: str, weights: Path | None) -> dict[str, float]:
    """``infer --scale auto`` with ``method`` (or the network with ``weights``) and ``score``: the
    overall metrics and the seconds per frame."""
    options = ["--method", method] if method != NETWORK else (["--weights", str(weights)] if weights else [])
    summary = sdgdepth("infer", str(manifest), "--out", str(out), "--scale", "auto", "--overwrite", *options)
    scores = sdgdepth("score", str(out), "--manifest", str(manifest))["metrics"]["all"]
    return {**{key: float(scores[key]) for key in METRICS}, "seconds_per_frame": float(summary["seconds_per_frame"])}


def knockout_checkpoints(weights: Path | None, folder: Path) -> dict[str, Path]:
    """The network of ``weights`` (default: the bundled ones) with each learned part off, saved
    as checkpoints ``infer --weights`` reads; by the names of ``benchmarks/common/knockouts.py``."""
    source = weights or bundled_weights("guided")
    full = read_checkpoint(source)
    label, config = network_config(full, None, str(source))
    names = [name for name in VARIANTS if name != "full"] + (list(PRIOR_VARIANTS) if config.prior is not None else [])
    folder.mkdir(parents=True, exist_ok=True)
    paths = {}
    for name in names:
        model = knockout_network(full, str(source), None, name)
        if name == "prior_only":
            model = prior_only(model)
        paths[name] = folder / f"{name}.pt"
        save_checkpoint(paths[name], model.network.state_dict(), model.network.config, label)
    return paths


def evaluate(work: Path, frames: Path, patterns: tuple[str, ...], methods: tuple[str, ...], weights: Path | None,
             knockouts: bool) -> dict[str, dict[str, dict[str, float]]]:
    """Per pattern, per method (of :data:`NETWORK` and :data:`~sdgdepth_cli.methods.classical.METHODS`,
    then the knock-outs), the scores of :func:`score_method`."""
    variants = knockout_checkpoints(weights, work / "knockouts") if knockouts else {}
    results: dict[str, dict[str, dict[str, float]]] = {}
    for pattern in patterns:
        dataset = write_dataset(work / pattern / "data", frames, pattern)
        sdgdepth("prepare", str(dataset), "--layout", "generic", "--out", str(work / pattern / "prepared"), "--overwrite")
        manifest = work / pattern / "prepared" / "manifest.jsonl"
        rows = results[pattern] = {}
        for method in methods:
            rows[method] = score_method(manifest, work / pattern / method, method, weights)
            print(json.dumps({pattern: {method: rows[method]}}), file=sys.stderr, flush=True)
        for name, path in variants.items():
            rows[f"knockout:{name}"] = score_method(manifest, work / pattern / f"knockout_{name}", NETWORK, path)
            print(json.dumps({pattern: {name: rows[f"knockout:{name}"]}}), file=sys.stderr, flush=True)
    return results


def markdown_table(results: dict[str, dict[str, dict[str, float]]]) -> str:
    """One row per method and pattern: RMSE / MAE mm, iRMSE / iMAE 1/km, s per frame, and the
    change of RMSE and MAE against the network (knock-outs) or against the best classical method
    (the network)."""
    lines = ["| pattern | method | RMSE | MAE | iRMSE | iMAE | s / frame | vs. |",
             "|---|---|---|---|---|---|---|---|"]
    for pattern, rows in results.items():
        classical = [rows[m] for m in METHODS if m in rows]
        for method, row in rows.items():
            versus = ""
            if method == NETWORK and classical:
                best_rmse, best_mae = min(r["rmse"] for r in classical), min(r["mae"] for r in classical)
                versus = f"best classical: RMSE {_change(row['rmse'], best_rmse)}, MAE {_change(row['mae'], best_mae)}"
            elif method.startswith("knockout:"):
                net = rows[NETWORK]
                versus = f"network: RMSE {_change(row['rmse'], net['rmse'])}, MAE {_change(row['mae'], net['mae'])}"
            lines.append(f"| {pattern} | {method} | {row['rmse']:.0f} | {row['mae']:.0f} | {row['irmse']:.2f} | "
                         f"{row['imae']:.2f} | {row['seconds_per_frame']:.2f} | {versus} |")
    return "\n".join(lines)


def _change(value: float, reference: float) -> str:
    """``value`` against ``reference`` as a signed percentage."""
    return f"{100 * (value / reference - 1):+.1f} %"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", type=Path, default=Path("runs/real"), help="working folder (default runs/real)")
    parser.add_argument("--frames", type=Path, help=f"folder with {', '.join(ALOE_FILES)} (default: fetch them)")
    parser.add_argument("--weights", type=Path, help="checkpoint of the network (default: the bundled weights)")
    parser.add_argument("--patterns", default=",".join(PATTERNS), help="hint patterns, comma separated")
    parser.add_argument("--methods", default=",".join((NETWORK, *METHODS)),
                        help="methods, comma separated (default: the network and every classical one)")
    parser.add_argument("--knockouts", action="store_true", help="also score each learned part switched off")
    parser.add_argument("--out", type=Path, help="write the results as JSON here")
    add_results_option(parser)
    args = parser.parse_args()
    torch.set_num_threads(1)  # this process only writes files and checkpoints; infer runs in its own
    report("eval_real", lambda: measured(args), markdown_table, args)


def measured(args: argparse.Namespace) -> dict:
    """:func:`evaluate` on the command line's patterns, methods and Aloe's files."""
    patterns = names_from(args.patterns, PATTERNS, "--patterns")
    methods = names_from(args.methods, (NETWORK, *METHODS), "--methods")
    frames = args.frames or fetch_aloe(args.work / "source")
    missing = [name for name in ALOE_FILES if not (frames / name).is_file()]
    if missing:
        raise BenchmarkError(f"{frames}: missing {', '.join(missing)}")
    return evaluate(args.work, frames, patterns, methods, args.weights, args.knockouts)


if __name__ == "__main__":
    main()
