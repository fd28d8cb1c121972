"""Held-out quality: a model against every classical baseline, overall and by range.

    python -m benchmarks.eval_synth --manifest prepared/val/manifest.jsonl \\
        [--weights run/model.pt] [--preset guided] [--hints uniform --hint-density 0.05] [--max-depth 100] \\
        [--set disparity_residual_range=0.2] [--sensor-nuisances 0] [--out report.json] [--results DIR]

Baselines: LiDAR nearest, linear, morphological (Ku et al.), image-guided (joint bilateral; with
the default window and with the wider ``WIDE_PRIOR``), stereo-guided (the default window with the
stereo check: ``guided``'s own prior) and SGBM (stereo only). Without ``--weights`` the bundled default weights are used. ``--hints uniform``
replaces the prepared LiDAR hints by ground-truth pixels drawn uniformly (``--hint-density`` of
the image, seeded by the frame's position: the Virtual KITTI 2 protocol); ``--max-depth 100``
scores dense ground truth inside the network's 100 m range only; ``--sensor-nuisances SEED`` shows
every method the views through training's simulated camera (noise, blur, exposure and colour
differences between the views, JPEG, vignetting, vertical mis-rectification). Scores with ``sdgdepth
score``'s devkit protocol (holes filled, every ground-truth pixel), mean over frames, RMSE/MAE in mm.
The report is also saved in ``eval_synth.json`` under ``--results DIR`` (default: outside the checkout; the committed one is ``benchmarks/results/eval_synth.json``).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import torch

from benchmarks.common.harness import add_results_option, write_results
from benchmarks.common.held_out import evaluate
from benchmarks.common.overrides import with_overrides
from sdgdepth_cli.model import DepthModel, SDGDepthNet, bundled_presets, bundled_weights, load_model


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--manifest", required=True)
    parser.add_argument("--weights", default=None)
    parser.add_argument("--preset", default=None, help="default: the checkpoint's, or the bundled default")
    parser.add_argument("--hints", choices=("prepared", "uniform"), default="prepared")
    parser.add_argument("--hint-density", type=float, default=0.05)
    parser.add_argument("--no-baselines", action="store_true")
    parser.add_argument("--max-depth", type=float, default=None,
                        help="score only ground truth up to this depth [m] (the network's range is 100 m)")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="FIELD=VALUE",
                        help="run the weights in a variant of their preset, e.g. --set disparity_residual_range=0.2")
    parser.add_argument("--sensor-nuisances", dest="nuisance_seed", type=int, default=None, metavar="SEED",
                        help="every method sees the views through training's simulated camera, drawn from SEED")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--out", default=None)
    add_results_option(parser)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    model = load_model(args.weights, preset=args.preset, device="cpu")
    if args.overrides:  # the same weights in another configuration of their network
        config = with_overrides(model.network.config, args.overrides)
        network = SDGDepthNet(config)
        network.load_state_dict(model.network.state_dict())
        model = DepthModel(network, model.preset, torch.device("cpu"))
    report = evaluate(model, args.manifest, not args.no_baselines, args.hints, args.hint_density, args.max_depth,
                      args.nuisance_seed)
    bundled = args.weights is None or (model.preset in bundled_presets()
                                       and Path(args.weights).resolve() == bundled_weights(model.preset).resolve())
    report = {"network": {"preset": model.preset, "weights": "bundled" if bundled else args.weights}, **report}
    text = json.dumps(report, indent=2)
    if args.out:
        with open(args.out, "w", encoding="utf-8") as f:
            f.write(text + "\n")
    print(text)
    write_results("eval_synth", report, sys.argv[1:], args.results, threads=args.threads)


if __name__ == "__main__":
    main()
