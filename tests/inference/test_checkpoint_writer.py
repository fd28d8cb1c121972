"""Which sdgdepth wrote a checkpoint: the bundled weights record it, and ``infer`` warns, once, when
a newer sdgdepth wrote the weights it runs."""

from __future__ import annotations

import json

import torch

from sdgdepth_cli import __version__
from sdgdepth_cli.model import bundled_weights
from tests.fixtures.cli import run_cli
from tests.fixtures.frames import write_plane_frames


def test_the_bundled_weights_name_the_sdgdepth_that_wrote_them():
    for preset in ("guided", "lite"):
        assert torch.load(bundled_weights(preset), weights_only=True)["written_by"] == f"sdgdepth {__version__}"


def _weights_written_by(path, writer: str):
    checkpoint = torch.load(bundled_weights("lite"), weights_only=True)
    torch.save({**checkpoint, "written_by": writer}, path)
    return path


def test_infer_warns_once_when_a_newer_sdgdepth_wrote_the_weights(tmp_path):
    manifest = write_plane_frames(tmp_path / "data", count=2, height=64, width=128)
    newer = _weights_written_by(tmp_path / "newer.pt", "sdgdepth 99.0.0")
    done = run_cli("infer", manifest, "--out", tmp_path / "out", "--weights", newer, "--json")
    assert done.exit_code == 0, done.output
    line = f"newer.pt: written by sdgdepth 99.0.0, newer than this sdgdepth {__version__}"
    assert done.stderr.count(line) == 1
    assert [w for w in json.loads(done.stdout)["warnings"] if line in w]
    same = _weights_written_by(tmp_path / "same.pt", f"sdgdepth {__version__}")
    quiet = run_cli("infer", manifest, "--out", tmp_path / "out2", "--weights", same, "--json")
    assert quiet.exit_code == 0 and "newer than this sdgdepth" not in quiet.output
