"""One run per output folder: while another process holds a folder's lock, every command that
writes that folder fails at once (exit 1, one line naming the folder and the holder's pid) and
writes nothing; shards of one run share it; a lock a killed process left behind blocks nothing."""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.io.folder_lock import folder_lock
from tests.fixtures.cli import CHILD_ENV, run_cli

SAMPLE = Path(__file__).resolve().parents[2] / "sample_data" / "kitti"
HOLD = """import sys
from sdgdepth_cli.io.folder_lock import folder_lock
with folder_lock(sys.argv[1], sys.argv[2] or None):
    print("held", flush=True)
    sys.stdin.read()
"""


@contextmanager
def held(folder: Path, part: str = "") -> Iterator[subprocess.Popen]:
    """Another process holding ``folder``'s lock (or ``part`` of it) until the block ends."""
    process = subprocess.Popen([sys.executable, "-c", HOLD, str(folder), part], stdin=subprocess.PIPE,
                               stdout=subprocess.PIPE, text=True, env=CHILD_ENV)
    try:
        assert process.stdout.readline().strip() == "held"
        yield process
    finally:
        process.stdin.close()
        process.wait(timeout=60)


def _files(folder: Path) -> dict[str, int]:
    return {p.relative_to(folder).as_posix(): p.stat().st_mtime_ns for p in folder.rglob("*") if p.is_file()}


def _refused(result, folder: Path, pid: int) -> None:
    assert result.exit_code == 1, result.output
    assert result.stderr.strip() == (f"Error: {folder}: another run (pid {pid}) is writing into this folder; "
                                     "wait for it to end or choose another output folder")


@pytest.fixture(scope="module")
def prepared(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("prepared") / "out"
    assert run_cli("prepare", SAMPLE, "--layout", "kitti-completion", "--out", out, "--json").exit_code == 0
    return out


def test_a_second_prepare_fails_at_once_and_changes_nothing(prepared):
    before = _files(prepared)
    with held(prepared) as other:
        result = run_cli("prepare", SAMPLE, "--layout", "kitti-completion", "--out", prepared, "--overwrite")
    _refused(result, prepared, other.pid)
    assert _files(prepared) == before


def test_a_second_infer_fails_at_once_and_writes_nothing(tmp_path):
    out = tmp_path / "out"
    with held(out) as other:
        result = run_cli("infer", SAMPLE, "--layout", "kitti-completion", "--out", out, "--method", "lidar-nearest")
    _refused(result, out, other.pid)
    assert _files(out) == {}  # the lock went with its holder


@pytest.mark.parametrize("command", [
    ["synth", "{out}", "--frames", "1", "--size", "32x64"],
    ["convert", "format", str(SAMPLE / "train"), "{out}", "--to", "exr"],
    ["train", "--data", "data.jsonl", "--out", "{out}"],
    ["adapt", str(SAMPLE), "--out", "{out}"],
], ids=["synth", "convert", "train", "adapt"])
def test_every_command_writing_a_folder_takes_its_lock(tmp_path, command):
    out = tmp_path / "out"
    with held(out) as other:
        result = run_cli(*(arg.format(out=out) for arg in command))
    _refused(result, out, other.pid)
    assert _files(out) == {}


def test_shards_of_one_run_share_the_folder_and_a_whole_run_does_not(tmp_path, prepared):
    out = tmp_path / "out"
    manifest = prepared / "manifest.jsonl"
    with held(out, "shard 0/2"):
        shard = run_cli("infer", manifest, "--out", out, "--method", "lidar-nearest", "--shard", "1/2", "--json")
        assert shard.exit_code == 0, shard.output
        assert json.loads(shard.stdout)["written"] == 1
        again = run_cli("infer", manifest, "--out", out, "--method", "lidar-nearest")
        assert again.exit_code == 1 and f"{out}: another run (pid " in again.stderr
    with held(out, "shard 1/2") as other:
        same = run_cli("infer", manifest, "--out", out, "--method", "lidar-nearest", "--shard", "1/2")
    assert same.exit_code == 1
    assert f"{out}: another run (pid {other.pid}) is writing shard 1/2 into this folder" in same.stderr


def test_a_lock_left_by_a_killed_run_does_not_block(tmp_path):
    out = tmp_path / "out"
    with held(out) as other:
        other.kill()
        other.wait(timeout=60)
        assert (out / ".sdgdepth" / "lock").read_text().strip() == str(other.pid)  # left behind
        result = run_cli("prepare", SAMPLE, "--layout", "kitti-completion", "--out", out, "--json")
    assert result.exit_code == 0, result.output
    assert json.loads(result.stdout)["written"] == 3


def test_a_refused_command_leaves_no_folder_it_created(tmp_path):
    out = tmp_path / "new" / "out"
    with pytest.raises(InputError):
        with folder_lock(out):
            raise InputError(None, "bad input")
    assert not (tmp_path / "new").exists()
    with folder_lock(out):
        pass
    assert out.is_dir() and not any(out.iterdir())  # kept, without the lock
