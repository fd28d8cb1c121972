"""Real-domain training of the default on Middlebury scenes, leave one scene out.

    python -m tools.train_real --manifest PREPARED/manifest.jsonl --out runs/train_real \\
        [--init sdgdepth_cli/weights/guided.pt | --continue-from PREVIOUS_OUT] [--folds all|SCENE,...] \\
        [--repeat 60] [--lr 0.0002] [--stereo-gate off] [--train-only MODULE,...] [--selection-loss 0] [--threads 2]

``--manifest`` is a Middlebury folder prepared by ``sdgdepth prepare --layout middlebury`` (any
hint pattern: training draws its own). For every scene ``S`` a fold trains on every other scene
and writes ``OUT/held_out/S.pt``, which ``eval_real_scenes --held-out-weights OUT/held_out`` scores
on ``S`` alone; the fold ``all`` trains on every scene and writes ``OUT/all.pt``, the candidate for
the bundle (it never sees Aloe, which is not in the manifest). Each fold is one ``sdgdepth train``
run from ``--init``: one epoch of ``--repeat`` samples per scene, batch 2, 256x384 crops, hints
drawn anew per sample from the dense ground truth (uniform or scan lines, 2-8 % of the pixels),
vertical flips and the authors' photometric jitter, and the fusion's hint-agreement gate off
(``train --stereo-gate off``): the stereo branch learns real pixels, and the fusion learns where
to trust it, instead of stereo counting only beside a hint. A fold already written is skipped; an
interrupted one resumes (``train --resume``), so the script continues where a stopped run left.

``--continue-from`` starts each fold from the same fold of an earlier run of this script (its
``held_out/S.pt``, or ``all.pt``) instead of ``--init``: a second stage that still never saw
its held-out scene.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
from pathlib import Path

from benchmarks.common.harness import BenchmarkError
from benchmarks.common.real_scenes import scene_file_name
from sdgdepth_cli.io.manifest import read_manifest, write_manifest

ALL = "all"
CROP = "256x384"
BATCH = 2


def fold_manifest(manifest: Path, held_out: str | None, folder: Path) -> Path:
    """The frames of ``manifest`` without ``held_out`` (None: all), written into ``folder``."""
    entries = [entry for entry in read_manifest(manifest) if entry.id != held_out]
    path = folder / "train.jsonl"
    folder.mkdir(parents=True, exist_ok=True)
    write_manifest(path, entries)
    return path


def fold_weights(folder: Path, held_out: str | None) -> Path:
    """Where a run of this script in ``folder`` keeps the weights of the fold without ``held_out``
    (None: the fold of every scene)."""
    return folder / (f"{ALL}.pt" if held_out is None else f"held_out/{scene_file_name(held_out)}.pt")


def train_fold(manifest: Path, held_out: str | None, folder: Path, args: argparse.Namespace) -> Path:
    """One fold's training (resumed when interrupted); its final weights."""
    data = fold_manifest(manifest, held_out, folder)
    run = folder / "run"
    init = args.init if args.continue_from is None else fold_weights(args.continue_from, held_out)
    if not init.is_file():
        raise BenchmarkError(f"fold {held_out or ALL}: no starting weights {init}")
    command = [sys.executable, "-m", "sdgdepth_cli", "train", "--data", str(data), "--out", str(run),
               "--preset", "guided", "--init", str(init), "--epochs", "1", "--milestones", "1",
               "--batch-size", str(BATCH), "--crop", CROP, "--repeat", str(args.repeat), "--lr", str(args.lr),
               "--hints-from-gt", "uniform,lines", "--vertical-flip", "--seed", str(args.seed),
               "--stereo-gate", args.stereo_gate, "--train-only", args.train_only,
               "--selection-loss", str(args.selection_loss), "--save-every", "10", "--threads", str(args.threads),
               "--json"]
    if (run / "last.pt").is_file():
        command.append("--resume")
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode:
        reason = (done.stderr.strip().splitlines() or ["no message"])[-1]
        raise BenchmarkError(f"fold {held_out or ALL}: sdgdepth train exit {done.returncode} ({reason})")
    return run / "model.pt"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--manifest", type=Path, required=True, help="prepared Middlebury manifest")
    parser.add_argument("--out", type=Path, required=True, help="folder of the folds' runs and weights")
    parser.add_argument("--init", type=Path, default=Path("sdgdepth_cli/weights/guided.pt"), help="starting weights")
    parser.add_argument("--continue-from", type=Path, default=None,
                        help="an earlier --out of this script: each fold starts from its weights there")
    parser.add_argument("--folds", default=None, help=f"comma-separated scenes to hold out, or {ALL} (default: every "
                                                      f"scene, then {ALL})")
    parser.add_argument("--repeat", type=int, default=60, help="samples per scene in the fold's one epoch")
    parser.add_argument("--lr", type=float, default=2e-4, help="learning rate")
    parser.add_argument("--seed", type=int, default=37, help="seed of the draws")
    parser.add_argument("--threads", type=int, default=2, help="CPU threads of each training run")
    parser.add_argument("--stereo-gate", default="off", help="train --stereo-gate: off (default) or a radius [px]")
    parser.add_argument("--train-only", default="", help="train --train-only: the modules that learn (default: all)")
    parser.add_argument("--selection-loss", type=float, default=0.0, help="train --selection-loss (default 0: off)")
    args = parser.parse_args()
    scenes = [entry.id for entry in read_manifest(args.manifest)]
    folds = args.folds.split(",") if args.folds else [*scenes, ALL]
    try:
        for fold in folds:
            if fold != ALL and fold not in scenes:
                raise BenchmarkError(f"--folds: no scene {fold!r} in {args.manifest} (scenes: {', '.join(scenes)})")
            target = fold_weights(args.out, None if fold == ALL else fold)
            if target.is_file():
                continue
            weights = train_fold(args.manifest, None if fold == ALL else fold, args.out / "folds" / fold, args)
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(weights, target.with_suffix(".part"))
            target.with_suffix(".part").replace(target)
            print(f"{fold}: {target}", flush=True)
    except BenchmarkError as exc:
        raise SystemExit(f"train_real: {exc}") from None


if __name__ == "__main__":
    main()
