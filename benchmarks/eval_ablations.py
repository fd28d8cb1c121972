"""The paper's Table 5 at small scale: train each ablation of a preset the same way, score each.

    python -m benchmarks.eval_ablations --data prepared/train/manifest.jsonl \\
        --val prepared/val/manifest.jsonl --out runs/ablations --preset lite --epochs 2 --crop 128x512

Variants: full, and one per switch of ``sdgdepth_cli.model.ablation.Ablation``, named after its
``train`` flag (no_propagation, no_confidence_modulation, no_conversion, fixed_window). Every variant uses the same seed, data, schedule and crop; a rerun resumes unfinished variants.
Prints one JSON report (``evaluate`` of ``eval_synth``, model rows only) per variant; all of them
are written to ``OUT/eval_ablations.json`` and ``benchmarks/results/eval_ablations.json`` (``--results DIR``).

    python -m benchmarks.eval_ablations --knockout run/model.pt --val prepared/val/manifest.jsonl \
        --out runs/knockouts --preset guided

``--knockout``: no training; the given weights of the full network are scored with each module
switched off at inference (the same weights minus the module's), in the network the checkpoint
records. Cheap, and it shows how much
a trained network relies on each module, which is not what the paper's table measures (each
variant trained on its own). For a preset with a dense prior (``guided``) it also scores the
network without the prior (stereo alone into DDC) and the prior alone (the fusion's stereo weight
forced to 0).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from benchmarks.common.harness import add_results_option, write_results
from benchmarks.common.held_out import evaluate
from benchmarks.common.knockouts import PRIOR_VARIANTS, VARIANTS, knockout_network, prior_only, variant_config
from sdgdepth_cli.model import DepthModel, load_model
from sdgdepth_cli.model.checkpoints import network_config, read_checkpoint
from sdgdepth_cli.model.config import get_preset
from sdgdepth_cli.training.loop import FINAL_WEIGHTS, LAST_CHECKPOINT, train
from sdgdepth_cli.training.options import TrainOptions

DEFAULT_PRESET = "lite"


def trained_variant(args: argparse.Namespace, name: str) -> DepthModel:
    """Train variant ``name`` (or resume it) with the shared recipe; its final network."""
    crop = tuple(int(v) for v in args.crop.split("x"))
    out = args.out / name
    preset = args.preset or DEFAULT_PRESET
    options = TrainOptions(data=(Path(args.data),), out=out, config=variant_config(get_preset(preset), name),
                           preset=preset, epochs=args.epochs, batch_size=args.batch_size, crop=crop,
                           milestones=(args.epochs,), seed=args.seed, resume=(out / LAST_CHECKPOINT).is_file())
    train(options)
    return load_model(out / FINAL_WEIGHTS, device="cpu")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", help="training manifest (not needed with --knockout)")
    parser.add_argument("--knockout", type=Path, help="score these trained weights with each module off instead")
    parser.add_argument("--val", required=True)
    parser.add_argument("--out", required=True, type=Path)
    parser.add_argument("--preset", help=f"training: default {DEFAULT_PRESET}; --knockout: the checkpoint's")
    parser.add_argument("--epochs", type=int, default=2)
    parser.add_argument("--batch-size", type=int, default=2)
    parser.add_argument("--crop", default="128x512")
    parser.add_argument("--seed", type=int, default=0)
    add_results_option(parser)
    args = parser.parse_args()
    if not (args.data or args.knockout):
        parser.error("give --data (train each variant) or --knockout WEIGHTS")
    full = read_checkpoint(args.knockout) if args.knockout else None
    results = {}
    variants = list(VARIANTS)
    if full is not None and network_config(full, args.preset, str(args.knockout))[1].prior is not None:
        variants += list(PRIOR_VARIANTS)
    for name in variants:
        if full is not None:
            model = knockout_network(full, str(args.knockout), args.preset, name)
            if name == "prior_only":
                model = prior_only(model)
        else:
            model = trained_variant(args, name)
        results[name] = evaluate(model, args.val, baselines=False)["methods"]["model"]
        print(json.dumps({name: results[name]}), flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "eval_ablations.json").write_text(json.dumps(results, indent=2) + "\n", encoding="utf-8")
    write_results("eval_ablations", results, sys.argv[1:], args.results)


if __name__ == "__main__":
    main()
