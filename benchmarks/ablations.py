"""The paper's Table 5 at small scale: train each ablation of a preset the same way, score each.

    PYTHONPATH=. python benchmarks/ablations.py --data prepared/train/manifest.jsonl \\
        --val prepared/val/manifest.jsonl --out runs/ablations --preset lite --epochs 2 --crop 128x512

Variants: full, without DP, without CG, without DDC, fixed window instead of learned offsets.
Every variant uses the same seed, data, schedule and crop; a rerun resumes unfinished variants.
Prints one JSON report (``evaluate`` of ``eval_synth.py``, model rows only) per variant.

    PYTHONPATH=. python benchmarks/ablations.py --knockout run/model.pt --val prepared/val/manifest.jsonl \
        --out runs/knockouts --preset guided

``--knockout``: no training; the given weights of the full network are scored with each module
switched off at inference (the same weights minus the module's). Cheap, and it shows how much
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

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from eval_synth import evaluate  # noqa: E402

from sdgdepth_cli.model import DepthModel, SDGDepthNet  # noqa: E402
from sdgdepth_cli.model.config import ablation, get_preset  # noqa: E402
from sdgdepth_cli.model.checkpoints import load_state, read_checkpoint  # noqa: E402
from sdgdepth_cli.training.loop import FINAL_WEIGHTS, LAST_CHECKPOINT, TrainOptions, train  # noqa: E402

VARIANTS = {
    "full": {},
    "no_dp": {"use_propagation": False},
    "no_cg": {"use_confidence_modulation": False},
    "no_ddc": {"use_conversion": False},
    "fixed_window": {"learned_offsets": False},
}
PRIOR_VARIANTS = {
    "no_prior": {"prior": None},
    "prior_only": {},
}
"""For presets with a dense prior: stereo alone into DDC (the fusion removed), and the prior alone
(the fusion's stereo weight forced to 0; knock-out only)."""


def knockout_network(state: dict[str, torch.Tensor], source: str, preset: str, switches: dict[str, bool]) -> DepthModel:
    """The full network's weights ``state`` (read from ``source``) in the network of ``preset``
    with ``switches`` off."""
    network = SDGDepthNet(ablation(get_preset(preset), **switches))
    kept = network.state_dict()
    load_state(network, {k: v for k, v in state.items() if k in kept}, source)
    return DepthModel(network, preset, torch.device("cpu"))


def prior_only(model: DepthModel) -> DepthModel:
    """``model`` with the fusion's stereo weight forced to 0: DDC refines the prior alone."""
    with torch.no_grad():
        model.network.fusion.weight_head.bias[2] = -1e4
    return model


def trained_variant(args: argparse.Namespace, name: str, switches: dict[str, bool]) -> DepthModel:
    """Train variant ``name`` (or resume it) with the shared recipe; its final network."""
    crop = tuple(int(v) for v in args.crop.split("x"))
    out = args.out / name
    options = TrainOptions(data=(Path(args.data),), out=out, preset=args.preset, epochs=args.epochs,
                           batch_size=args.batch_size, crop=crop, milestones=(args.epochs,), seed=args.seed,
                           ablation=switches, resume=(out / LAST_CHECKPOINT).is_file())
    train(options)
    network = SDGDepthNet(options.model_config())
    state, _ = read_checkpoint(out / FINAL_WEIGHTS)
    load_state(network, state, str(out / FINAL_WEIGHTS))
    return DepthModel(network, args.preset, torch.device("cpu"))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", help="training manifest (not needed with --knockout)")
    parser.add_argument("--knockout", type=Path, help="score these trained weights with each module off instead")
    parser.add_argument("--val", required=True)
    parser.add_argument("--out", required=True, type=Path)
    parser.add_argument("--preset", default="lite")
    parser.add_argument("--epochs", type=int, default=2)
    parser.add_argument("--batch-size", type=int, default=2)
    parser.add_argument("--crop", default="128x512")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    if not (args.data or args.knockout):
        parser.error("give --data (train each variant) or --knockout WEIGHTS")
    full_state = read_checkpoint(args.knockout)[0] if args.knockout else None
    results = {}
    variants = dict(VARIANTS)
    if full_state is not None and get_preset(args.preset).prior is not None:
        variants |= PRIOR_VARIANTS
    for name, switches in variants.items():
        if full_state is not None:
            model = knockout_network(full_state, str(args.knockout), args.preset, switches)
            if name == "prior_only":
                model = prior_only(model)
        else:
            model = trained_variant(args, name, switches)
        results[name] = evaluate(model, args.val, baselines=False)["methods"]["model"]
        print(json.dumps({name: results[name]}), flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "ablations.json").write_text(json.dumps(results, indent=2) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
