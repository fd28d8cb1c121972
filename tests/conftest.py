"""Fixtures shared by the whole suite."""

from __future__ import annotations

import subprocess
import uuid
from pathlib import Path

import pytest
import torch

TINY_DISK_SIZE = "148k"


@pytest.fixture()
def tiny_disk(tmp_path: Path):
    """A folder on a 148 KB tmpfs, to see what a command does when the disk fills up; skipped
    where this process may not mount one (not root, or in a container without the capability)."""
    mount = tmp_path / f"disk-{uuid.uuid4().hex[:6]}"
    mount.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={TINY_DISK_SIZE}", "tmpfs", str(mount)],
                          capture_output=True, text=True)
    if done.returncode != 0:
        pytest.skip(f"cannot mount a {TINY_DISK_SIZE} tmpfs here ({done.stderr.strip() or 'mount failed'})")
    try:
        yield mount
    finally:
        subprocess.run(["umount", "-l", str(mount)], capture_output=True)


TF32_BACKENDS = {"conv": torch.backends.cudnn.conv, "rnn": torch.backends.cudnn.rnn, "matmul": torch.backends.cuda.matmul}
"""Where PyTorch keeps whether fp32 convolutions and matrix products may run as TF32 on GPUs."""


def fp32_flags() -> dict[str, str]:
    return {name: backend.fp32_precision for name, backend in TF32_BACKENDS.items()}


@pytest.fixture
def tf32_defaults():
    """PyTorch's defaults (TF32 in cuDNN), set for the test and the earlier settings put back after it."""
    saved = fp32_flags()
    for backend in TF32_BACKENDS.values():
        backend.fp32_precision = "tf32"
    yield
    for name, value in saved.items():
        TF32_BACKENDS[name].fp32_precision = value
