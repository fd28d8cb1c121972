"""One process of the two-process data-parallel test: ``torchrun ... ddp_worker.py MANIFEST OUT``."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import torch

from sdgdepth_cli.training.loop import train
from sdgdepth_cli.training.options import TrainOptions
from tests.fixtures.tiny_preset import TINY_PRESET, tiny_config

if __name__ == "__main__":
    torch.set_num_threads(1)
    manifest, out = Path(sys.argv[1]), Path(sys.argv[2])
    summary = train(TrainOptions(data=(manifest,), out=out, config=tiny_config(), preset=TINY_PRESET, val=manifest,
                                 epochs=2, batch_size=1, crop=(128, 256), milestones=(1,), device="cpu"))
    print("SUMMARY " + json.dumps(summary), flush=True)
