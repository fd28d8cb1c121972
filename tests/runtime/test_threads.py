"""--threads sets the CPU threads of torch and OpenCV, before torch loads where it can; infer reports it."""

from __future__ import annotations

import json
import subprocess
import sys

import cv2
import pytest
import torch

from sdgdepth_cli.runtime.threads import usable_cores, use_threads
from tests.fixtures.cli import CHILD_ENV, run_cli
from tests.fixtures.frames import write_ramp_frames


@pytest.fixture
def restored_threads(monkeypatch):
    """The test process's thread settings (pools and ``OMP_NUM_THREADS``) as they were, afterwards."""
    before = torch.get_num_threads(), cv2.getNumThreads()
    monkeypatch.setenv("OMP_NUM_THREADS", str(before[0]))  # use_threads sets it; monkeypatch restores it
    yield
    torch.set_num_threads(before[0])
    cv2.setNumThreads(before[1])


def test_threads_are_set_in_torch_and_opencv_and_default_to_the_usable_cores(restored_threads):
    assert use_threads(1) == 1 and torch.get_num_threads() == 1 and cv2.getNumThreads() == 1
    assert use_threads() == usable_cores() == torch.get_num_threads()


def test_threads_set_before_torch_loads_size_its_pool():
    code = ("from sdgdepth_cli.runtime.threads import use_threads; use_threads(1); import torch; "
            "print(torch.get_num_threads())")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=CHILD_ENV, check=True)
    assert done.stdout.strip() == "1"


def test_infer_reports_the_threads_it_used(tmp_path, restored_threads):
    manifest = write_ramp_frames(tmp_path / "data", [(32, 48)])
    result = run_cli("infer", manifest, "--out", tmp_path / "out", "--method", "lidar-nearest", "--threads", "1", "--json")
    assert result.exit_code == 0 and json.loads(result.stdout)["threads"] == 1
    text = run_cli("infer", manifest, "--out", tmp_path / "out2", "--method", "lidar-nearest", "--threads", "1")
    assert "(1 CPU thread)" in text.stdout


def test_more_threads_than_cores_are_capped_with_a_warning_and_reported_as_used(tmp_path, restored_threads):
    assert use_threads(10_000) == usable_cores() == torch.get_num_threads()
    manifest = write_ramp_frames(tmp_path / "data", [(32, 48)])
    result = run_cli("infer", manifest, "--out", tmp_path / "out", "--method", "lidar-nearest", "--threads", "10000",
                     "--json")
    assert result.exit_code == 0 and json.loads(result.stdout)["threads"] == usable_cores()
    assert result.stderr.strip().splitlines()[0] == (f"warning: --threads 10000 is more than the {usable_cores()} cores "
                                                    f"this process may use; computing with {usable_cores()}")
