"""Fixtures shared by the whole suite."""

from __future__ import annotations

import subprocess
import uuid
from pathlib import Path

import pytest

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


def fill(folder: Path, leave: int = 0) -> None:
    """Fill the file system of ``folder`` until at most ``leave`` bytes are free."""
    with open(folder / "filler", "wb", buffering=0) as handle:
        try:
            while handle.write(b"\0" * 4096):
                pass
        except OSError:
            pass
    if leave:
        with open(folder / "filler", "r+b") as handle:
            handle.truncate(max(0, (folder / "filler").stat().st_size - leave))
