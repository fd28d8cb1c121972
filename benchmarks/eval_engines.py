"""Does ``infer --engine`` write PyTorch's depth? Each exported file's depth maps against PyTorch's.

    python -m benchmarks.eval_engines MANIFEST --exported guided.onnx [--exported guided.pt] \\
        [--weights W] [--batch-size N] [--work runs/engines] [--out report.json] [--results DIR]

Runs ``sdgdepth infer MANIFEST --format exr`` with PyTorch (``--weights W``, default the bundled
weights; the checkpoint the files were exported from), then once per ``--exported`` file with
``--engine onnxruntime`` (``.onnx``) or ``--engine torchscript`` (``.pt``) and ``--batch-size N``,
and reports per file the largest depth difference [mm] and the share of pixels within 1 mm of
PyTorch's depth, over every frame; saved in ``benchmarks/results/eval_engines.json`` too.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from benchmarks.common.harness import BenchmarkError, add_results_option, report, sdgdepth
from sdgdepth_cli.convert.export import WITHIN_M
from sdgdepth_cli.io.manifest import read_manifest
from sdgdepth_cli.io.maps import read_map
from sdgdepth_cli.methods.exported import ENGINE_FORMATS, SUFFIXES

ENGINE_OF_SUFFIX = {SUFFIXES[fmt]: engine for engine, fmt in ENGINE_FORMATS.items()}


def depth_differences(manifest: Path, ours: Path, theirs: Path) -> np.ndarray:
    """Absolute depth differences [m] between two infer folders' EXR maps, every pixel of every frame."""
    return np.concatenate([np.abs(read_map(ours / f"{e.id}.exr", "depth") - read_map(theirs / f"{e.id}.exr", "depth")).ravel()
                           for e in read_manifest(manifest)])


def compare(manifest: Path, exported: list[Path], weights: Path | None, batch_size: int,
            work: Path) -> dict[str, dict[str, float]]:
    """Per exported file: its engine's largest depth difference [mm] and share within 1 mm."""
    pytorch = ["--weights", str(weights)] if weights else []
    sdgdepth("infer", str(manifest), "--out", str(work / "pytorch"), "--format", "exr", "--overwrite", *pytorch)
    results = {}
    for path in exported:
        engine = ENGINE_OF_SUFFIX.get(path.suffix)
        if engine is None:
            raise BenchmarkError(f"{path}: not an export (.onnx or .pt)")
        out = work / path.name
        sdgdepth("infer", str(manifest), "--out", str(out), "--format", "exr", "--overwrite", "--engine", engine,
                 "--weights", str(path), "--batch-size", str(batch_size))
        differences = depth_differences(manifest, work / "pytorch", out)
        results[path.name] = {"engine": engine, "largest_mm": float(differences.max() * 1000),
                              "share_within_1_mm": float(np.mean(differences <= WITHIN_M)), "pixels": int(differences.size)}
    return results


def markdown_table(results: dict[str, dict[str, float]]) -> str:
    lines = ["| file | engine | largest difference [mm] | pixels within 1 mm |", "|---|---|---|---|"]
    lines += [f"| {name} | {r['engine']} | {r['largest_mm']:.2f} | {100 * r['share_within_1_mm']:.4f} % |"
              for name, r in results.items()]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("manifest", type=Path)
    parser.add_argument("--exported", type=Path, action="append", required=True, help="an .onnx or .pt file (repeat)")
    parser.add_argument("--weights", type=Path, help="the checkpoint the files were exported from (default: bundled)")
    parser.add_argument("--batch-size", type=int, default=1)
    parser.add_argument("--work", type=Path, default=Path("runs/engines"))
    parser.add_argument("--out", type=Path, help="write the results as JSON here")
    add_results_option(parser)
    args = parser.parse_args()
    report("eval_engines", lambda: compare(args.manifest, args.exported, args.weights, args.batch_size, args.work),
           markdown_table, args)


if __name__ == "__main__":
    main()
