"""The docs' tables of quality figures, rendered from the benchmarks' results files.

    python -m tools.tables held-out benchmarks/results/held_out_scan_lines/eval_synth.json
    python -m tools.tables real benchmarks/results/eval_real.json
    python -m tools.tables real-scenes benchmarks/results/eval_real_scenes.json
    python -m tools.tables summary

A table in the docs follows a line ``<!-- results-table: KIND [FILE] -->`` and is this module's
rendering of the file, so that its figures are the ones a run measured and the file it names says
when, where and with which command; ``tests/docs/test_doc_figures.py`` renders each marked table again
and compares. After rerunning a benchmark, paste the new rendering in place of the old table.

Kinds: ``held-out`` (``eval_synth``: every method, overall and per depth range), ``real``
(``eval_real``: every method, both hint patterns), ``real-scenes`` and ``real-standing``
(``eval_real_scenes``: per scene the best classical method, the network and the oracle; the
network's geometric mean and worst scene against the best classical method), ``summary`` (the guide's one-line-per-set
table: :data:`SUMMARY_ROWS` from several files). RMSE / MAE in mm, iRMSE / iMAE in 1/km; the best
value of each column is bold.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable, Sequence
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
METHOD_NAMES = {
    "network": "guided, bundled",
    "lidar-nearest": "LiDAR nearest",
    "lidar-linear": "LiDAR linear",
    "lidar-morphological": "LiDAR morphological (Ku et al.)",
    "image-guided": "image-guided",
    "image-guided-wide": "image-guided wide",
    "stereo-guided": "stereo-guided (the prior alone)",
    "sgbm": "SGBM (search range from the hints, holes filled)",
}
"""The docs' name of each method (``infer --method``'s names, :func:`methods` of a results file;
``eval_synth``'s network is named by :func:`network_label`; ``eval_real``'s is the bundle)."""
HELD_OUT_COLUMNS = (("all", "rmse", "RMSE all"), ("all", "mae", "MAE all"), ("all", "irmse", "iRMSE"),
                    ("all", "imae", "iMAE"), ("0-20", "rmse", "RMSE 0-20 m"), ("0-20", "mae", "MAE 0-20 m"),
                    ("20-100", "rmse", "RMSE 20-100 m"), ("20-100", "mae", "MAE 20-100 m"))
SUMMARY_METHODS = (("guided", "network"), ("LiDAR linear", "lidar-linear"), ("morphological", "lidar-morphological"),
                   ("image-guided", "image-guided"), ("stereo-guided", "stereo-guided"), ("SGBM", "sgbm"))
"""The summary's columns: its heading and the method."""
SUMMARY_ROWS = (
    ("synthetic, scan-line hints (16 frames)", "benchmarks/results/held_out_scan_lines/eval_synth.json", None),
    ("synthetic, uniform 5 % hints (16 frames)", "benchmarks/results/held_out_uniform/eval_synth.json", None),
    ("`sample_data/` (3 frames)", "benchmarks/results/sample_data/eval_synth.json", None),
    ("Aloe, a real photograph, uniform 5 % hints", "benchmarks/results/eval_real.json", "uniform"),
    ("Aloe, 48 scan lines", "benchmarks/results/eval_real.json", "scan-lines"),
    ("synthetic close-range yards (6 frames)", "benchmarks/results/close_range/eval_synth.json", None),
)
"""The summary's rows: the set, its results file, and for ``eval_real`` the hint pattern."""


def figures(path: str | Path) -> dict:
    """The ``figures`` of a results file (a path relative to the repository root, or absolute)."""
    return json.loads((ROOT / path).read_text(encoding="utf-8"))["figures"]


def _number(value: float, metric: str) -> str:
    """RMSE / MAE [mm] as whole numbers, iRMSE / iMAE [1/km] to one decimal (what the docs quote)."""
    return f"{value:.1f}" if metric.startswith("i") else f"{value:.0f}"


def _markdown(heading: Sequence[str], rows: Sequence[tuple[str, Sequence[float]]],
              cell: Callable[[Sequence[float], int], str]) -> str:
    lines = ["| " + " | ".join(heading) + " |", "|" + "---|" * len(heading)]
    lines += ["| " + " | ".join([name, *(cell(values, i) for i in range(len(values)))]) + " |" for name, values in rows]
    return "\n".join(lines)


def _bold_best(rows: Sequence[tuple[str, Sequence[float]]], metrics: Sequence[str]) -> Callable[[Sequence[float], int], str]:
    """A cell renderer of values of ``metrics`` (one per column) that bolds each column's smallest
    (as printed: ties are all bold)."""
    best = [_number(min(values[i] for _, values in rows), metrics[i]) for i in range(len(metrics))]

    def cell(values: Sequence[float], i: int) -> str:
        text = _number(values[i], metrics[i])
        return f"**{text}**" if text == best[i] else text
    return cell


def methods(scores: dict[str, dict]) -> dict[str, dict]:
    """``scores`` by method under ``infer --method``'s names: ``eval_synth`` writes them with
    underscores and its network as ``model``, ``eval_real`` as they are."""
    return {"network" if key == "model" else key.replace("_", "-"): value for key, value in scores.items()}


def network_label(network: dict[str, str]) -> str:
    """The network's row name: its preset and weights (``eval_synth``'s ``network`` record)."""
    weights = network["weights"]
    return f"{network['preset']}, {'bundled' if weights == 'bundled' else Path(weights).name}"


def held_out_table(path: str | Path) -> str:
    """Every method of an ``eval_synth`` results file, overall and per depth range."""
    data = figures(path)
    names = {**METHOD_NAMES, "network": network_label(data["network"])}
    rows = [(names[key], [scores[region][metric] for region, metric, _ in HELD_OUT_COLUMNS])
            for key, scores in methods(data["methods"]).items()]
    return _markdown(["method", *(title for _, _, title in HELD_OUT_COLUMNS)], rows,
                     _bold_best(rows, [metric for _, metric, _ in HELD_OUT_COLUMNS]))


def real_table(path: str | Path) -> str:
    """Every method of an ``eval_real`` results file, RMSE / MAE for each hint pattern."""
    patterns = figures(path)
    names = list(patterns)
    methods = list(patterns[names[0]])
    rows = [(METHOD_NAMES[m], [value for p in names for value in (patterns[p][m]["rmse"], patterns[p][m]["mae"])])
            for m in methods]
    bold = _bold_best(rows, ["rmse", "mae"] * len(names))
    pairs = [(name, [f"{bold(values, 2 * i)} / {bold(values, 2 * i + 1)}" for i in range(len(names))])
             for name, values in rows]
    return _markdown(["method", *(f"{p} (RMSE / MAE)" for p in names)], pairs, lambda cells, i: cells[i])


def real_scenes_table(path: str | Path) -> str:
    """An ``eval_real_scenes`` results file: per hint pattern and scene, the best classical method
    (named), the network and the prior-or-SGBM oracle (RMSE / MAE)."""
    data = figures(path)
    rows = []
    for pattern, scenes in data["scenes"].items():
        for scene, by_method in scenes.items():
            classical = {m: s for m, s in by_method.items() if m in METHOD_NAMES and m != "network"}
            best = {key: min(classical, key=lambda m, key=key: classical[m][key]) for key in ("rmse", "mae")}
            best_cell = " / ".join(f"{classical[best[key]][key]:.0f} ({METHOD_NAMES[best[key]].split(' (')[0]})"
                                   for key in ("rmse", "mae"))
            pair = lambda row: f"{row['rmse']:.0f} / {row['mae']:.0f}"  # noqa: E731
            rows.append((f"{pattern}, {scene}", [best_cell, pair(by_method["network"]), pair(by_method["oracle"])]))
    return _markdown(["pattern, scene (RMSE / MAE, mm)", "best classical", "network", "oracle prior-or-SGBM"], rows,
                     lambda cells, i: cells[i])


def real_standing_table(path: str | Path) -> str:
    """An ``eval_real_scenes`` results file's standing: per hint pattern, the geometric mean over
    scenes and the worst scene of the network's RMSE and MAE over the best classical method's."""
    standing = [(pattern, [f"{row['rmse_geometric_mean']:.3f}", f"{row['mae_geometric_mean']:.3f}",
                           f"{row['rmse_worst']:.3f}", f"{row['mae_worst']:.3f}"])
                for pattern, row in figures(path)["standing"].items()]
    return _markdown(["network / best classical", "RMSE, geometric mean", "MAE, geometric mean", "RMSE, worst scene",
                      "MAE, worst scene"], standing, lambda cells, i: cells[i])


def summary_table() -> str:
    """RMSE / MAE of :data:`SUMMARY_METHODS` on every set of :data:`SUMMARY_ROWS`; the best RMSE and
    the best MAE of each row (set) are bold."""
    rows = []
    for label, path, pattern in SUMMARY_ROWS:
        data = figures(path)
        by_method = methods(data[pattern]) if pattern else {m: s["all"] for m, s in methods(data["methods"]).items()}
        columns = [(title, [by_method[method]["rmse"], by_method[method]["mae"]]) for title, method in SUMMARY_METHODS]
        bold = _bold_best(columns, ["rmse", "mae"])  # the methods are this row's columns: bold its best
        rows.append((label, [f"{bold(pair, 0)} / {bold(pair, 1)}" for _, pair in columns]))
    heading = ["set (RMSE / MAE, mm)", *(title for title, _ in SUMMARY_METHODS)]
    return _markdown(heading, rows, lambda cells, i: cells[i])


RENDERERS: dict[str, Callable[..., str]] = {"held-out": held_out_table, "real": real_table,
                                            "real-scenes": real_scenes_table, "real-standing": real_standing_table,
                                            "summary": summary_table}


def render(kind: str, path: str | None = None) -> str:
    """The table of ``kind`` (from ``path`` where the kind reads one file)."""
    return RENDERERS[kind](path) if path else RENDERERS[kind]()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("kind", choices=sorted(RENDERERS))
    parser.add_argument("path", nargs="?", help="the results file (not for summary)")
    args = parser.parse_args()
    print(render(args.kind, args.path))


if __name__ == "__main__":
    main()
