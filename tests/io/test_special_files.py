"""A file that exists but is not a regular one (a FIFO, a folder) is named as what it is, never
reported as "not found", wherever a command reads one: manifests, calibration, training frames."""

from __future__ import annotations

import json
import os

import pytest

from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.io.calibration import read_calib_json
from sdgdepth_cli.training.data import read_training_manifest
from tests.fixtures.cli import run_cli
from tests.fixtures.datasets import write_generic
from tests.fixtures.frames import write_plane_frames


def test_score_names_a_manifest_that_is_a_fifo(tmp_path) -> None:
    os.mkfifo(tmp_path / "manifest.jsonl")
    (tmp_path / "pred").mkdir()
    result = run_cli("score", tmp_path / "pred", "--manifest", tmp_path / "manifest.jsonl")
    assert result.exit_code == 1 and "not found" not in result.output
    assert f"{tmp_path / 'manifest.jsonl'}: not a regular file but a FIFO" in result.output


@pytest.mark.parametrize("kind", ["fifo", "folder"])
def test_a_calib_json_that_is_not_a_file_is_named_so(tmp_path, kind) -> None:
    write_generic(tmp_path / "rig", kinds=("png",))
    calib = tmp_path / "rig" / "calib.json"
    calib.unlink()
    os.mkfifo(calib) if kind == "fifo" else calib.mkdir()
    with pytest.raises(InputError, match="not a regular file but a (FIFO|folder); expected a calibration file"):
        read_calib_json(calib)
    summary = json.loads(run_cli("prepare", tmp_path / "rig", "--out", tmp_path / "out", "--json").stdout)
    reason, = [frame["reason"] for frame in summary["skipped"]]
    assert "not a regular file" in reason and "not found" not in reason


def test_a_training_frame_whose_left_image_is_a_fifo_is_named_so(tmp_path) -> None:
    manifest = write_plane_frames(tmp_path / "data", count=1)
    entry = json.loads(manifest.read_text().splitlines()[0])
    left = manifest.parent / entry["left"]
    left.unlink()
    os.mkfifo(left)
    with pytest.raises(InputError, match="not a regular file but a FIFO; expected a left of frame"):
        read_training_manifest(manifest)


def test_infer_on_a_folder_none_of_whose_frames_prepare_leaves_no_empty_manifest(tmp_path) -> None:
    write_generic(tmp_path / "rig", kinds=("png",))
    (tmp_path / "rig" / "calib.json").write_bytes(b"\xff\xfe{not utf-8")
    for out in (tmp_path / "new", tmp_path / "kept"):
        if out.name == "kept":
            (out / "prepared").mkdir(parents=True)
            (out / "prepared" / "notes.txt").write_text("the user's\n")
        result = run_cli("infer", tmp_path / "rig", "--out", out)
        assert result.exit_code == 1 and "not a UTF-8 text calibration file" in result.output
        assert not (out / "prepared" / "manifest.jsonl").exists()
    assert not (tmp_path / "new").exists() and (tmp_path / "kept" / "prepared" / "notes.txt").is_file()
