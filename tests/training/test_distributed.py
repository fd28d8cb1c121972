"""Data-parallel training with two CPU processes (gloo) under torchrun."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from sdgdepth_cli.model import load_model
from sdgdepth_cli.training.data import ValidationFrames, read_training_manifest
from sdgdepth_cli.training.validation import validate

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_two_processes_train_in_step(manifest, tmp_path):
    env = os.environ | {"PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"}
    out = tmp_path / "run"
    result = subprocess.run(
        [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc-per-node", "2",
         str(ROOT / "tests/training/ddp_worker.py"), str(manifest), str(out)],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr[-3000:]
    summaries = [json.loads(line.split("SUMMARY ", 1)[1]) for line in result.stdout.splitlines() if "SUMMARY " in line]
    assert len(summaries) == 2
    assert all(s["processes"] == 2 and s["epochs"] == 2 and s["skipped"] == 0 for s in summaries)
    # 2 frames, batch 1 per process: one step per epoch, both processes see different frames
    assert all(s["steps"] == 2 for s in summaries)
    assert (out / "model.pt").is_file()
    history = [json.loads(line) for line in (out / "history.jsonl").read_text().splitlines()]
    assert [h["epoch"] for h in history] == [1, 2]
    # Both processes validate (a frame each) and report the figures of the whole set, which are
    # those of the saved weights validated in one process.
    assert summaries[0]["val"] == summaries[1]["val"] == history[1]["val"] and history[1]["val"]["frames"] == 2
    alone = validate(load_model(out / "model.pt", device="cpu").network, ValidationFrames(read_training_manifest(manifest)),
                     torch.device("cpu"))
    assert alone == pytest.approx(history[1]["val"], rel=1e-6)
