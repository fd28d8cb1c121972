"""One run's maps per ``infer`` output folder, and ``score`` scoring only what its records vouch for:
a rerun with other settings leaves no map of the earlier run behind, frames of another run are
refused (or removed with ``--overwrite``), a folder whose records mix runs is refused, and
``prepared/`` and the extras are never predictions."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from sdgdepth_cli.io.manifest import read_manifest, write_manifest
from tests.fixtures.cli import run_cli

SAMPLE = Path(__file__).resolve().parents[2] / "sample_data" / "kitti"


def _infer(source: Path, out: Path, method: str, *args: object):
    return run_cli("infer", source, "--layout", "kitti-completion", "--out", out, "--method", method, "--json", *args)


def _score(pred: Path, *args: object) -> dict:
    result = run_cli("score", pred, *args, "--json", "--jobs", "1")
    assert result.exit_code == 0, result.output + result.stderr
    return json.loads(result.stdout)


def _maps(out: Path, suffix: str) -> list[str]:
    """The depth maps (not prepared/, not the extras) under ``out``."""
    return sorted(p.relative_to(out).as_posix() for p in out.glob(f"*/*{suffix}"))


@pytest.fixture(scope="module")
def sgbm_exr(tmp_path_factory) -> Path:
    """An ``infer --method sgbm --format exr`` folder of the three sample frames (copy it before changing it)."""
    out = tmp_path_factory.mktemp("sgbm") / "out"
    result = _infer(SAMPLE, out, "sgbm", "--format", "exr", "--save", "disparity")
    assert result.exit_code == 0, result.output
    return out


@pytest.fixture()
def out(sgbm_exr: Path, tmp_path: Path) -> Path:
    copy = tmp_path / "out"
    shutil.copytree(sgbm_exr, copy)
    return copy


def _gt_folder(out: Path, tmp_path: Path) -> Path:
    """The frames' ground truth as a folder keyed by frame id (``<id>.png``), for folder scoring."""
    gt = tmp_path / "gt"
    for entry in read_manifest(out / "prepared" / "manifest.jsonl"):
        (gt / entry.id).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(entry.gt_depth, gt / f"{entry.id}.png")
    return gt


@pytest.mark.slow
def test_a_rerun_with_another_method_and_format_leaves_no_map_of_the_first(out, tmp_path):
    assert len(_maps(out, ".exr")) == 3
    result = _infer(SAMPLE, out, "lidar-linear", "--format", "png")
    assert result.exit_code == 0, result.output
    assert _maps(out, ".exr") == [] and len(_maps(out, ".png")) == 3
    assert not list((out / "disparity").rglob("*.exr"))  # the extras of the first run went too
    manifest = out / "prepared" / "manifest.jsonl"
    alone = tmp_path / "alone"  # the PNGs just written, scored on their own
    for name in _maps(out, ".png"):
        (alone / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(out / name, alone / name)
    scored = _score(out, "--manifest", manifest)
    assert scored["frames"] == 3
    assert scored["metrics"] == _score(alone, "--manifest", manifest)["metrics"]


def test_fewer_formats_of_the_same_run_keep_its_frames_and_drop_the_other_format(out):
    both = _infer(SAMPLE, out, "sgbm", "--format", "both", "--save", "disparity")
    assert json.loads(both.stdout)["written"] == 3  # the PNGs were not there
    again = _infer(SAMPLE, out, "sgbm", "--format", "png")
    assert again.exit_code == 0, again.output
    assert json.loads(again.stdout)["skipped"] == 3  # not recomputed
    assert _maps(out, ".exr") == [] and len(_maps(out, ".png")) == 3 and not (out / "disparity").exists()


def _first_frame_manifest(out: Path) -> Path:
    """A manifest of the first sample frame only, beside the prepared one (its paths are relative)."""
    path = out / "prepared" / "first.jsonl"
    write_manifest(path, read_manifest(out / "prepared" / "manifest.jsonl")[:1])
    return path


def test_frames_of_another_run_are_refused_and_removed_with_overwrite(out):
    first = _first_frame_manifest(out)
    before = sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file())
    refused = run_cli("infer", first, "--out", out, "--method", "lidar-linear")
    assert refused.exit_code == 1
    assert f"{out}: holds the maps of 2 other frame(s) of another infer run" in refused.stderr
    assert "--overwrite removes them" in refused.stderr and len(refused.stderr.strip().splitlines()) == 1
    assert sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()) == before

    done = run_cli("infer", first, "--out", out, "--method", "lidar-linear", "--overwrite", "--json")
    assert done.exit_code == 0, done.output
    assert "removed the maps of 2 frame(s) of another run" in json.loads(done.stdout)["warnings"][0]
    assert _maps(out, ".exr") == [] and len(_maps(out, ".png")) == 1
    scored = _score(out, "--manifest", out / "prepared" / "manifest.jsonl", "--allow-missing")
    assert (scored["frames"], scored["frames_missing"]) == (1, 2)


def test_score_refuses_a_folder_whose_records_mix_runs(tmp_path):
    out = tmp_path / "out"
    assert _infer(SAMPLE, out, "sgbm", "--shard", "0/2").exit_code == 0
    assert _infer(SAMPLE, out, "lidar-linear", "--shard", "1/2").exit_code == 0  # other shards' frames are theirs
    result = run_cli("score", out, "--manifest", out / "prepared" / "manifest.jsonl")
    assert result.exit_code == 1
    assert f"{out}: holds the maps of different infer runs (method, preset differ" in result.stderr


def test_score_counts_neither_prepared_hints_nor_extras_as_predictions(out, tmp_path):
    scored = _score(out, _gt_folder(out, tmp_path))
    assert (scored["frames"], scored["without_gt"]) == (3, 0)


def test_score_ignores_maps_its_records_do_not_vouch_for(out, tmp_path):
    name = _maps(out, ".exr")[0]
    np.save(out / name.replace(".exr", ".npy"), np.zeros((375, 1242), np.float32))  # not this run's
    scored = _score(out, _gt_folder(out, tmp_path))
    assert (scored["frames"], scored["without_gt"]) == (3, 0)
