"""The run loop's mechanics with a stand-in predictor: files, encodings, resume, shards,
failures, batching. (The real network through the CLI is tested in tests/cli.)"""

from __future__ import annotations

import cv2
import numpy as np
import OpenEXR
import pytest

from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.inference import LaunchContext, OutputSpec, Shard
from sdgdepth_cli.inference.preview import depth_preview
from sdgdepth_cli.io.manifest import read_manifest
from sdgdepth_cli.io.maps import read_map
from sdgdepth_cli.runtime.devices import resolve_device
from tests.fixtures.frames import write_ramp_frames
from tests.fixtures.standin import StandInModel, run_with

SIZES = [(40, 60), (32, 48), (40, 60), (40, 60), (32, 48)]


@pytest.fixture
def entries(tmp_path):
    return read_manifest(write_ramp_frames(tmp_path / "data", SIZES))


def _run(entries, out, **kwargs):
    spec = OutputSpec(out, kwargs.pop("formats", ("png", "exr")), frozenset(kwargs.pop("extras", ())))
    return run_with(StandInModel(), entries, spec, **kwargs)


def test_writes_exact_sizes_and_png_exr_agree(entries, tmp_path):
    summary = _run(entries, tmp_path / "out", batch_size=2)
    assert (summary.written, summary.failed, summary.skipped) == (5, 0, 0)
    for entry in entries:
        png = cv2.imread(str(tmp_path / "out" / f"{entry.id}.png"), cv2.IMREAD_UNCHANGED)
        assert png.dtype == np.uint16 and png.shape == (entry.height, entry.width)
        exr = read_map(tmp_path / "out" / f"{entry.id}.exr", "depth")
        assert exr.dtype == np.float32 and exr.shape == png.shape
        assert np.abs(png / 256.0 - exr).max() <= 0.5 / 256 + 1e-6
    assert not list((tmp_path / "out").rglob(".*.tmp*"))  # no temporaries left behind


def test_extras_and_their_encodings(entries, tmp_path):
    out = tmp_path / "out"
    _run(entries[:1], out, formats=("png", "exr"), extras={"disparity", "hint", "confidence", "preview"})
    model_out = StandInModel().predict(*_inputs(entries[0]))
    frame_id = entries[0].id
    disparity = read_map(out / "disparity" / f"{frame_id}.exr", "disparity")
    np.testing.assert_allclose(disparity, model_out["refined_disparity"][0].numpy(), rtol=1e-6)  # the final one
    np.testing.assert_allclose(read_map(out / "disparity" / f"{frame_id}.png", "disparity"), disparity, atol=0.5 / 256)
    np.testing.assert_allclose(read_map(out / "hint" / f"{frame_id}.exr", "disparity"), model_out["hint"][0].numpy(), rtol=1e-6)
    confidence_png = cv2.imread(str(out / "confidence" / f"{frame_id}.png"), cv2.IMREAD_UNCHANGED)
    with OpenEXR.File(str(out / "confidence" / f"{frame_id}.exr")) as exr:
        confidence_exr = exr.channels()["Y"].pixels
    np.testing.assert_allclose(confidence_exr, model_out["confidence"][0].numpy(), rtol=1e-6)
    np.testing.assert_allclose(confidence_png / 65535.0, confidence_exr, atol=0.5 / 65535 + 1e-7)
    preview = cv2.imread(str(out / "preview" / f"{frame_id}.jpg"))
    assert preview.shape == (40, 120, 3)


def _inputs(entry):
    import torch

    from sdgdepth_cli.inference.frames import load_frame
    from sdgdepth_cli.inference.runner import stack_frames

    return stack_frames([load_frame(entry)], torch.device("cpu"))


def test_batch_size_does_not_change_results_and_batches_are_equal_size(entries, tmp_path):
    model = StandInModel()
    run_with(model, entries, OutputSpec(tmp_path / "b3", ("exr",)), batch_size=3)
    assert model.batch_sizes == [3, 2]  # three 40x60 frames, then two 32x48
    run_with(StandInModel(), entries, OutputSpec(tmp_path / "b1", ("exr",)), batch_size=1)
    for entry in entries:
        np.testing.assert_array_equal(read_map(tmp_path / "b3" / f"{entry.id}.exr"),
                                      read_map(tmp_path / "b1" / f"{entry.id}.exr"))


def test_resume_skips_finished_frames_and_overwrite_redoes_them(entries, tmp_path):
    out = tmp_path / "out"
    _run(entries[:2], out)
    stamp = (out / f"{entries[0].id}.png").stat().st_mtime_ns
    summary = _run(entries, out)
    assert (summary.skipped, summary.written) == (2, 3)
    assert (out / f"{entries[0].id}.png").stat().st_mtime_ns == stamp
    (out / f"{entries[3].id}.exr").unlink()  # a frame with one of its files missing is redone
    assert _run(entries, out).written == 1
    assert _run(entries, out, overwrite=True).written == 5


def test_shards_partition_the_frames(entries, tmp_path):
    first = _run(entries, tmp_path / "out", shard=Shard(0, 2))
    second = _run(entries, tmp_path / "out", shard=Shard(1, 2))
    assert (first.frames, second.frames) == (3, 2) and (first.skipped, second.skipped) == (0, 0)
    assert _run(entries, tmp_path / "out").skipped == 5


def test_a_corrupt_frame_fails_alone(entries, tmp_path):
    entries[2].left.write_bytes(b"not an image")
    summary = _run(entries, tmp_path / "out", batch_size=3)
    assert (summary.written, summary.failed) == (4, 1)
    assert summary.failures[0].id == entries[2].id and "cannot decode" in summary.failures[0].reason
    assert not (tmp_path / "out" / f"{entries[2].id}.png").exists()
    record = summary.to_json()
    assert record["failures"] == [{"id": entries[2].id, "reason": summary.failures[0].reason}]
    assert record["seconds_per_frame"] > 0 and record["peak_rss_mib"] > 0


def test_reserved_and_unsafe_ids_are_rejected(tmp_path):
    spec = OutputSpec(tmp_path)
    with pytest.raises(InputError, match="folder infer uses"):
        spec.paths("preview/0001")
    with pytest.raises(InputError, match="not a usable file name"):
        spec.paths("../escape")
    assert spec.paths("preview")[("depth", ".png")] == tmp_path / "preview.png"


def test_shard_parsing_and_composition():
    assert Shard.parse("1/4") == Shard(1, 4) and str(Shard(1, 4)) == "1/4"
    for bad in ("4/4", "-1/2", "1", "a/b", "0/0"):
        with pytest.raises(ValueError):
            Shard.parse(bad)
    frames = list(range(23))
    outer = Shard(1, 3)
    parts = [outer.within(Shard(r, 2)).select(frames) for r in range(2)]
    assert sorted(parts[0] + parts[1]) == outer.select(frames)


def test_launch_context_and_device():
    assert LaunchContext.from_env({}) == LaunchContext(0, 1, 0)
    launch = LaunchContext.from_env({"RANK": "3", "WORLD_SIZE": "4", "LOCAL_RANK": "1"})
    assert (launch.rank, launch.world_size, launch.local_rank) == (3, 4, 1) and not launch.is_main
    with pytest.raises(ValueError):
        LaunchContext.from_env({"RANK": "4", "WORLD_SIZE": "4"})
    assert resolve_device("cpu", launch.local_rank).type == "cpu"
    with pytest.raises(InputError, match="unknown device 'gpu'"):
        resolve_device("gpu", launch.local_rank)


def test_preview_layout():
    left = np.zeros((10, 30, 3), np.uint8)
    depth = np.full((10, 30), 5.0, np.float32)
    depth[0, 0] = 0
    assert depth_preview(left, depth).shape == (20, 30, 3)  # wide: stacked
    preview = depth_preview(left[:, :15], depth[:, :15])
    assert preview.shape == (10, 30, 3) and preview[0, 15].tolist() == [0, 0, 0]


def test_a_frame_that_cannot_be_written_fails_alone(tmp_path):
    entries = read_manifest(write_ramp_frames(tmp_path / "data", [(40, 60)] * 2, prefix="")) + \
        read_manifest(write_ramp_frames(tmp_path / "more", [(40, 60)], prefix="blocked/"))
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "blocked").write_text("a file where the frame's folder would go")
    summary = _run(entries, tmp_path / "out", batch_size=3)
    assert (summary.written, summary.failed) == (2, 1)
    assert summary.failures[0].id == "blocked/0000" and "writing outputs failed" in summary.failures[0].reason


class _FarStandIn(StandInModel):
    """The stand-in with one frame's depth beyond what a 16-bit PNG holds."""

    def predict(self, left, right, hint_disparity, focal_baseline, precision="fp32"):
        out = super().predict(left, right, hint_disparity, focal_baseline, precision)
        if left.shape[-1] == 48:  # the 32x48 frames
            out["depth"] = out["depth"] * 0 + 300.0
        return out


def test_depth_a_png_cannot_hold_fails_that_frame_alone_and_exr_keeps_it(entries, tmp_path):
    spec = OutputSpec(tmp_path / "png", ("png",), frozenset())
    summary = run_with(_FarStandIn(), entries, spec)
    far = [e.id for e in entries if e.width == 48]
    assert summary.failed == len(far) and summary.written == len(entries) - len(far)
    assert all("do not fit a 16-bit PNG" in failure.reason for failure in summary.failures)
    assert not any((tmp_path / "png" / f"{frame_id}.png").exists() for frame_id in far)
    summary = run_with(_FarStandIn(), entries, OutputSpec(tmp_path / "exr", ("exr",), frozenset()))
    assert summary.failed == 0 and read_map(tmp_path / "exr" / f"{far[0]}.exr", "depth").max() == 300.0


def test_counts_add_up_when_a_frame_to_redo_fails(entries, tmp_path):
    import cv2

    out = tmp_path / "out"
    _run(entries, out)
    image = cv2.imread(str(entries[0].left), cv2.IMREAD_UNCHANGED)
    cv2.imwrite(str(entries[0].left), 255 - image)  # new inputs: redone
    entries[1].left.write_bytes(b"not an image any more")  # new inputs, and unreadable: failed
    summary = _run(entries, out)
    assert (summary.written, summary.skipped, summary.failed) == (1, 3, 1)
    assert list(summary.redone) == [entries[0].id]
    assert summary.written + summary.skipped + summary.failed == summary.frames
