"""The paper's Table 5 at small scale: train each ablation of a preset the same way, score each.

    PYTHONPATH=. python benchmarks/ablations.py --data prepared/train/manifest.jsonl \\
        --val prepared/val/manifest.jsonl --out runs/ablations --preset lite --epochs 2 --crop 128x512

Variants: full, without DP, without CG, without DDC, fixed window instead of learned offsets.
Every variant uses the same seed, data, schedule and crop; a rerun resumes unfinished variants.
Prints one JSON report (``evaluate`` of ``eval_synth.py``, model rows only) per variant.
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
from sdgdepth_cli.model.checkpoints import load_state, read_checkpoint  # noqa: E402
from sdgdepth_cli.training.loop import FINAL_WEIGHTS, LAST_CHECKPOINT, TrainOptions, train  # noqa: E402

VARIANTS = {
    "full": {},
    "no_dp": {"use_propagation": False},
    "no_cg": {"use_confidence_modulation": False},
    "no_ddc": {"use_conversion": False},
    "fixed_window": {"learned_offsets": False},
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", required=True)
    parser.add_argument("--val", required=True)
    parser.add_argument("--out", required=True, type=Path)
    parser.add_argument("--preset", default="lite")
    parser.add_argument("--epochs", type=int, default=2)
    parser.add_argument("--batch-size", type=int, default=2)
    parser.add_argument("--crop", default="128x512")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    crop = tuple(int(v) for v in args.crop.split("x"))
    results = {}
    for name, switches in VARIANTS.items():
        out = args.out / name
        options = TrainOptions(data=Path(args.data), out=out, preset=args.preset, epochs=args.epochs,
                               batch_size=args.batch_size, crop=crop, milestones=(args.epochs,), seed=args.seed,
                               ablation=switches, resume=(out / LAST_CHECKPOINT).is_file())
        train(options)
        options_config = options.model_config()
        network = SDGDepthNet(options_config)
        state, _ = read_checkpoint(out / FINAL_WEIGHTS)
        load_state(network, state, str(out / FINAL_WEIGHTS))
        report = evaluate(DepthModel(network, args.preset, torch.device("cpu")), args.val, baselines=False)
        results[name] = report["methods"]["model"]
        print(json.dumps({name: results[name]}), flush=True)
    (args.out / "ablations.json").write_text(json.dumps(results, indent=2) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
