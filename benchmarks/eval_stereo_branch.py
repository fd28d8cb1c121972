"""Inside the network on real scenes: how good its stereo branch, its prior and its fusion are, pixel by pixel.

    python -m benchmarks.eval_stereo_branch --manifest PREPARED/manifest.jsonl \\
        [--weights W ...] [--held-out-weights DIR] [--hide 0.3] [--out report.json] [--results DIR]

``--manifest``: a prepared Middlebury folder (``prepare --layout middlebury``; its hints are the
pattern it was prepared with). For each scene and each network (every ``--weights``, labelled by
file name, default the bundled ones; ``--held-out-weights DIR``: scene ``S`` with ``DIR/S.pt``)
it reports, against the dense ground-truth disparity: the end-point error [px] and the share of
pixels more than 2 px off of the finest stereo stage, of the prior, and of the fused disparity
(after DDC); stereo's mean fusion weight; and the oracle prior-or-stereo (each pixel the nearer of
the two: what a perfect fusion of them reaches). The stereo branch can only help where it is right
and the prior is not; this says whether it is, before the fusion decides.

``--hide SHARE`` keeps that share of each scene's hints from the network (seeded) and also reports
the median disagreement [px] of stereo and of the prior with the hidden hints: what the network
could learn about its own stereo on a frame without ground truth. Over the scenes, the Spearman
rank correlation between stereo's disagreement and its end-point error says whether it ranks the
scenes by how wrong stereo is (the figures then come from the remaining hints). Saved in
``eval_stereo_branch.json`` under ``--results DIR`` (default: outside the checkout; the committed one is ``benchmarks/results/eval_stereo_branch.json``).
"""

from __future__ import annotations

import argparse
import functools
from pathlib import Path

import numpy as np
import torch

from benchmarks.common.harness import BenchmarkError, add_results_option, report
from benchmarks.common.real_scenes import scene_file_name
from sdgdepth_cli.io.manifest import read_manifest
from sdgdepth_cli.model import DepthModel, bundled_weights, load_model
from sdgdepth_cli.training.data import frame_tensors, load_frame

FAR_OFF_PX = 2.0
HELD_OUT = "held-out"


def errors(disparity: np.ndarray, truth: np.ndarray) -> dict[str, float]:
    """End-point error [px] and the share of pixels more than :data:`FAR_OFF_PX` off, where ``truth`` > 0."""
    off = np.abs(disparity - truth)[truth > 0]
    return {"epe": float(off.mean()), "far_off": float((off > FAR_OFF_PX).mean())}


@functools.lru_cache(maxsize=2)
def _model(weights: Path) -> DepthModel:
    """The network of ``weights``, loaded once for every scene it is run on."""
    return load_model(weights, device="cpu", inference_only=True)


def hidden_hints(hint: torch.Tensor, share: float, seed: int = 0) -> torch.Tensor:
    """``(H, W)`` bool: a seeded ``share`` of the hint pixels of ``hint`` ``(1, H, W)``."""
    chosen = torch.rand(hint.shape[-2:], generator=torch.Generator().manual_seed(seed)) < share
    return chosen & (hint[0] > 0)


def inside(weights: Path, entry, hide: float = 0.0) -> dict[str, dict[str, float] | float]:
    """The rows of one scene through the network of ``weights`` (``hide``: the share of hints kept
    from it, and the disagreement with them)."""
    sample = frame_tensors(load_frame(entry), entry.focal_baseline)
    model = _model(weights)
    if model.inference_network.config.prior is None:
        raise BenchmarkError(f"{weights}: the {model.preset} network has no prior to compare stereo with")
    hidden = hidden_hints(sample["hint"], hide)
    shown = torch.where(hidden, torch.zeros_like(sample["hint"]), sample["hint"])
    maps = model.predict(sample["left"][None], sample["right"][None], shown[None], entry.focal_baseline)
    truth = sample["gt_disparity"][0].numpy()
    stereo, prior = maps["disparity"][0].numpy(), maps["prior"][0].numpy()
    nearer = np.where(np.abs(stereo - truth) < np.abs(prior - truth), stereo, prior)
    rows: dict[str, dict[str, float] | float] = {
        "stereo": errors(stereo, truth), "prior": errors(prior, truth),
        "fused": errors(maps["refined_disparity"][0].numpy(), truth), "oracle": errors(nearer, truth),
        "stereo_weight": float(maps["stereo_weight"][0].mean())}
    if hide > 0:
        where, values = hidden.numpy(), sample["hint"][0].numpy()[hidden.numpy()]
        rows["hidden_hint_disagreement"] = {name: float(np.median(np.abs(found[where] - values)))
                                            for name, found in (("stereo", stereo), ("prior", prior))}
    return rows


def rank_correlation(first: list[float], second: list[float]) -> float:
    """Spearman's rank correlation of two equally long lists (no ties expected: measured floats); the
    Pearson correlation of their ranks, in numpy, since SciPy is not a dependency for this one figure."""
    ranks = [np.argsort(np.argsort(values)) for values in (first, second)]
    return float(np.corrcoef(*ranks)[0, 1])


def measured(args: argparse.Namespace) -> dict:
    """Per network label, per scene, the rows of :func:`inside`."""
    networks: dict[str, object] = {path.name: path for path in args.weights or [bundled_weights("guided")]}
    if args.held_out_weights:
        networks[HELD_OUT] = args.held_out_weights
    figures: dict[str, dict] = {}
    for entry in read_manifest(args.manifest):
        for label, source in networks.items():
            weights = source / f"{scene_file_name(entry.id)}.pt" if label == HELD_OUT else source
            if not Path(weights).is_file():
                raise BenchmarkError(f"{weights}: not found (network {label}, scene {entry.id!r})")
            figures.setdefault(label, {})[entry.id] = inside(Path(weights), entry, args.hide)
    if args.hide > 0 and len(figures[next(iter(figures))]) > 2:
        for scenes in figures.values():
            rows = list(scenes.values())
            scenes["rank_correlation"] = rank_correlation([r["hidden_hint_disagreement"]["stereo"] for r in rows],
                                                          [r["stereo"]["epe"] for r in rows])
    return figures


def markdown_table(figures: dict) -> str:
    """One row per network and scene: EPE [px] / share > 2 px of stereo, prior, fused, oracle; stereo's
    weight; with hidden hints, stereo's and the prior's median disagreement with them [px]."""
    lines = ["| network | scene | stereo | prior | fused | oracle prior-or-stereo | stereo weight | hidden hints: "
             "stereo / prior off [px] |", "|---|---|---|---|---|---|---|---|"]
    cell = lambda row: f"{row['epe']:.2f} / {100 * row['far_off']:.1f} %"  # noqa: E731
    for label, scenes in figures.items():
        for scene, rows in scenes.items():
            if scene == "rank_correlation":
                lines.append(f"| {label} | Spearman: stereo's hidden-hint disagreement vs its EPE | {rows:.3f} ||||||")
                continue
            off = rows.get("hidden_hint_disagreement")
            hidden = f"{off['stereo']:.2f} / {off['prior']:.2f}" if off else "-"
            lines.append(f"| {label} | {scene} | {cell(rows['stereo'])} | {cell(rows['prior'])} | {cell(rows['fused'])} | "
                         f"{cell(rows['oracle'])} | {rows['stereo_weight']:.3f} | {hidden} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--manifest", type=Path, required=True, help="prepared Middlebury manifest")
    parser.add_argument("--weights", type=Path, action="append", help="a checkpoint (repeatable; default: bundled)")
    parser.add_argument("--held-out-weights", type=Path, help="folder of <scene>.pt, each trained without its scene")
    parser.add_argument("--hide", type=float, default=0.0,
                        help="share of the hints kept from the network, to measure disagreement with (default 0)")
    parser.add_argument("--out", type=Path, help="write the results as JSON here")
    add_results_option(parser)
    args = parser.parse_args()
    if not 0 <= args.hide < 1:
        parser.error(f"--hide must lie in [0, 1), got {args.hide:g}")
    torch.set_num_threads(1)
    report("eval_stereo_branch", lambda: measured(args), markdown_table, args)


if __name__ == "__main__":
    main()
