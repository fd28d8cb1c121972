"""Resume only what can be vouched for: provenance records, non-finite outputs, a full disk."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
import torch

from sdgdepth_cli.inference import OutputSpec
from sdgdepth_cli.io.manifest import read_manifest
from sdgdepth_cli.io.maps import read_map
from sdgdepth_cli.io.provenance import Records
from tests.fixtures.frames import write_ramp_frames
from tests.fixtures.standin import StandInModel, run_with

SIZES = [(40, 60), (40, 60), (32, 48)]


def _run(entries, out, model=None, **kwargs):
    spec = OutputSpec(out, kwargs.pop("formats", ("png",)), frozenset(kwargs.pop("extras", ())))
    return run_with(model or StandInModel(), entries, spec, **kwargs)


@pytest.fixture
def two_datasets(tmp_path):
    """Datasets A and B with the same frame ids but other images and sizes."""
    a = read_manifest(write_ramp_frames(tmp_path / "a", SIZES))
    b = read_manifest(write_ramp_frames(tmp_path / "b", [(48, 64)] * len(SIZES)))
    assert [e.id for e in a] == [e.id for e in b]
    return a, b


def test_a_rerun_with_other_inputs_redoes_the_frames_and_says_why(two_datasets, tmp_path):
    a, b = two_datasets
    out = tmp_path / "out"
    assert _run(a, out).written == len(SIZES)
    summary = _run(b, out)
    assert (summary.written, summary.skipped) == (len(SIZES), 0)
    assert set(summary.redone) == {e.id for e in b}
    assert summary.redone[b[0].id] == "made from other inputs (hint_disparity, left, right differ)"
    assert read_map(out / f"{b[0].id}.png").shape == (48, 64)  # B's depth, not A's
    again = _run(b, out)
    assert (again.written, again.skipped, again.redone) == (0, len(SIZES), {})


def test_a_changed_input_file_redoes_only_its_frame(two_datasets, tmp_path):
    a, _ = two_datasets
    out = tmp_path / "out"
    _run(a, out)
    shutil.copyfile(a[0].right, a[1].right)  # same path, other content and modification time
    summary = _run(a, out)
    assert list(summary.redone) == [a[1].id] and summary.skipped == len(SIZES) - 1
    assert summary.redone[a[1].id] == "made from other inputs (right differs)"


@pytest.mark.parametrize("change", [{"precision": "bf16"}, {"made_with": {"weights": "other.pt"}}])
def test_other_weights_or_precision_redo_every_frame(two_datasets, tmp_path, change):
    a, _ = two_datasets
    _run(a, tmp_path / "out", made_with={"weights": "model.pt"})
    summary = _run(a, tmp_path / "out", **{"made_with": {"weights": "model.pt"}, **change})
    assert len(summary.redone) == len(SIZES) and summary.skipped == 0


def test_files_it_cannot_vouch_for_are_redone(two_datasets, tmp_path):
    a, _ = two_datasets
    out = tmp_path / "out"
    _run(a, out)
    depth = out / f"{a[0].id}.png"
    depth.write_bytes(depth.read_bytes()[:-100])  # cut short, as a full disk did before
    Records(out, "infer").forget(a[1].id)  # written by an older version: no record
    summary = _run(a, out)
    assert set(summary.redone) == {a[0].id, a[1].id}
    assert "is missing or changed since it was written" in summary.redone[a[0].id]
    assert "has no record of what it was made from" in summary.redone[a[1].id]
    assert read_map(depth).shape == (a[0].height, a[0].width)


def test_an_extra_output_asked_for_later_redoes_the_frame(two_datasets, tmp_path):
    a, _ = two_datasets
    _run(a, tmp_path / "out")
    summary = _run(a, tmp_path / "out", extras=("confidence",))
    assert len(summary.redone) == len(SIZES) and "was not written by the earlier run" in next(iter(summary.redone.values()))


class NaNModel(StandInModel):
    """The stand-in with non-finite depth in frames whose hint has a value at (0, 0)."""

    def predict(self, left, right, hint_disparity, focal_baseline, precision="fp32"):
        out = super().predict(left, right, hint_disparity, focal_baseline, precision)
        out["depth"][:, 5, 7] = float("nan")
        return out


def test_a_non_finite_network_output_fails_the_frame_and_writes_nothing(two_datasets, tmp_path):
    a, _ = two_datasets
    summary = _run(a, tmp_path / "out", model=NaNModel(), precision="fp16")
    assert (summary.written, summary.failed) == (0, len(SIZES))
    reason = summary.failures[0].reason
    assert "network output 'depth' has 1 non-finite value(s)" in reason and "try --precision bf16" in reason
    assert not list((tmp_path / "out").rglob("*.png"))


def test_a_full_disk_fails_frames_leaves_no_partial_file_and_is_redone_later(tmp_path, tiny_disk):
    entries = read_manifest(write_ramp_frames(tmp_path / "data", [(256, 256)] * 3))
    big = StandInModel()
    noise = torch.from_numpy(np.random.default_rng(0).uniform(0.5, 1.5, (256, 256)).astype(np.float32))
    original = big.predict

    def predict(*args, **kwargs):  # incompressible depth: about 120 KB of PNG per frame
        out = original(*args, **kwargs)
        out["depth"] = out["depth"] * noise
        return out

    big.predict = predict
    summary = _run(entries, tiny_disk, model=big)
    assert summary.failed >= 1 and summary.written + summary.failed == 3
    assert any("No space left on device" in f.reason for f in summary.failures)
    for path in tiny_disk.rglob("*.png"):
        assert read_map(path).shape == (256, 256)  # every file under its final name is whole
    assert not list(tiny_disk.rglob(".*.tmp*"))
    for path in tiny_disk.rglob("*.png"):
        path.unlink()  # free the disk; the frames written before have lost their files
    rerun = _run(entries[:1], tiny_disk, model=big)
    assert (rerun.written, rerun.skipped) == (1, 0)
