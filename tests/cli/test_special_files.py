"""A FIFO given where a file is expected is named as a FIFO (never read: that would block), not 'not found'."""

from __future__ import annotations

import os

import pytest

from tests.fixtures.cli import run_cli
from tests.fixtures.frames import write_ramp_frames


@pytest.mark.parametrize("args, what", [
    (["infer", "{fifo}", "--out", "{tmp}/out", "--method", "lidar-nearest"], "manifest"),
    (["infer", "{manifest}", "--out", "{tmp}/out", "--weights", "{fifo}"], "weights file"),
    (["convert", "checkpoint", "{fifo}", "{tmp}/w.pt"], "weights file"),
    (["convert", "format", "{fifo}", "{tmp}/x.npy"], "map file"),
])
def test_a_fifo_argument_is_named_as_one(tmp_path, args, what):
    manifest = write_ramp_frames(tmp_path / "data", [(32, 48)])
    fifo = tmp_path / "pipe.pth"
    os.mkfifo(fifo)
    argv = [a.format(fifo=fifo, tmp=tmp_path, manifest=manifest) for a in args]
    result = run_cli(*argv)
    assert result.exit_code == 1, result.output
    expected = "an" if what[0] in "aeiou" else "a"
    assert result.stderr.strip() == f"Error: {fifo}: not a regular file but a FIFO; expected {expected} {what}"
