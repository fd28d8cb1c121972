"""``sdgdepth infer`` end to end with the real network (reference weights) on tiny frames."""

from __future__ import annotations

import dataclasses
import json
import shutil
import signal
import subprocess
import time

import cv2
import numpy as np
import OpenEXR
import pytest
import torch

from sdgdepth_cli.inference.frames import load_frame
from sdgdepth_cli.inference.runner import stack_frames
from sdgdepth_cli.io.manifest import read_manifest, write_manifest
from sdgdepth_cli.io.maps import read_map
from tests.fixtures.cli import CHILD_ENV, ROOT, module_command, run_cli
from tests.fixtures.frames import write_ramp_frames

# Three frames of one size (one batch of 3) and one of another, all padded to 128x256 by the
# network (the smallest size it runs: a padded width of 128 fails inside the network).
SIZES = [(100, 200)] * 3 + [(96, 180)]
FRAMES = len(SIZES)


def assert_same_depth(actual: np.ndarray, expected: np.ndarray) -> None:
    """Equal within float noise. Different batch shapes run different convolution kernels, and
    the network's discrete steps (disparity sampling, the confidence threshold) can amplify the
    rounding at a few pixels, so this is the reference fixture's own criterion: within 1e-3
    (relative above 1 m) on at least 99.9 % of the pixels."""
    assert actual.shape == expected.shape
    close = np.abs(actual - expected) <= 1e-3 * np.maximum(np.abs(expected), 1.0)
    assert close.mean() >= 0.999, f"{(~close).sum()} of {close.size} pixels differ"


@pytest.fixture(scope="module")
def manifest(tmp_path_factory):
    return write_ramp_frames(tmp_path_factory.mktemp("data"), SIZES)


def _infer(manifest, out, weights, *extra):
    args = ["infer", str(manifest), "--out", str(out), "--weights", str(weights), "--json", *map(str, extra)]
    return run_cli(*args)


def _summary(result):
    return json.loads(result.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def full_run(manifest, authors_weights, tmp_path_factory):
    """Every output, batch size 3."""
    out = tmp_path_factory.mktemp("full")
    result = _infer(manifest, out, authors_weights, "--batch-size", 3, "--format", "both",
                    "--save", "disparity,confidence,hint,preview")
    assert result.exit_code == 0, result.output
    return out, _summary(result)


@pytest.mark.slow
def test_formats_and_sizes_are_exact_and_png_matches_exr(manifest, full_run):
    out, summary = full_run
    assert (summary["frames"], summary["written"], summary["failed"]) == (FRAMES, FRAMES, 0)
    assert summary["batch_size"] == 3 and summary["peak_rss_mib"] > 0 and summary["seconds_per_frame"] > 0
    for entry in read_manifest(manifest):
        png = cv2.imread(str(out / f"{entry.id}.png"), cv2.IMREAD_UNCHANGED)
        assert png.dtype == np.uint16 and png.shape == (entry.height, entry.width)
        exr = read_map(out / f"{entry.id}.exr", "depth")
        assert exr.shape == png.shape and (exr > 0).mean() > 0.99
        assert np.abs(png / 256.0 - exr).max() <= 1 / 256
        for name in ("disparity", "hint", "confidence"):
            extra = cv2.imread(str(out / name / f"{entry.id}.png"), cv2.IMREAD_UNCHANGED)
            assert extra.dtype == np.uint16 and extra.shape == png.shape
            with OpenEXR.File(str(out / name / f"{entry.id}.exr")) as exr_file:
                assert [c.pixels.shape for c in exr_file.channels().values()] == [png.shape]
        preview = cv2.imread(str(out / "preview" / f"{entry.id}.jpg"))
        assert preview.shape == (entry.height, 2 * entry.width, 3)
    assert not list(out.rglob(".*.tmp*"))


def test_score_reads_the_folder_infer_format_both_writes(manifest, full_run, tmp_path):
    out, _ = full_run
    for entry in read_manifest(manifest):  # its own depth as ground truth: a perfect score
        (tmp_path / "gt" / entry.id).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(out / f"{entry.id}.png", tmp_path / "gt" / f"{entry.id}.png")
    result = run_cli("score", str(out), str(tmp_path / "gt"), "--json")
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    assert summary["frames"] == FRAMES and summary["metrics"]["all"]["rmse"] < 2.0  # mm: EXR vs its PNG rounding


def test_depth_equals_predict_on_the_same_frame(manifest, authors_weights, full_run):
    """The pipeline feeds the network what predict expects (RGB order, units, calibration)."""
    from sdgdepth_cli.model import load_model

    out, _ = full_run
    entry = read_manifest(manifest)[3]
    model = load_model(authors_weights, device="cpu")
    expected = model.predict(*stack_frames([load_frame(entry)], torch.device("cpu")))
    np.testing.assert_allclose(read_map(out / f"{entry.id}.exr"), expected["depth"][0].numpy(), rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(read_map(out / "disparity" / f"{entry.id}.exr", "disparity"),
                               expected["refined_disparity"][0].numpy(), rtol=1e-4, atol=1e-4)


@pytest.mark.slow
def test_batch_size_one_and_shards_give_the_same_depth(manifest, authors_weights, full_run, tmp_path):
    first = _infer(manifest, tmp_path, authors_weights, "--batch-size", 1, "--format", "exr", "--shard", "0/2")
    second = _infer(manifest, tmp_path, authors_weights, "--batch-size", 1, "--format", "exr", "--shard", "1/2")
    assert first.exit_code == 0 and second.exit_code == 0, first.output + second.output
    assert (_summary(first)["written"], _summary(second)["written"]) == (2, 2)
    produced = sorted(p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*.exr"))
    assert produced == [f"{e.id}.exr" for e in read_manifest(manifest)]
    for entry in read_manifest(manifest):
        assert_same_depth(read_map(tmp_path / f"{entry.id}.exr"), read_map(full_run[0] / f"{entry.id}.exr"))


def test_rerun_skips_finished_frames(manifest, authors_weights, full_run):
    out, _ = full_run
    stamps = {p: p.stat().st_mtime_ns for p in out.rglob("*.*") if p.is_file()}  # not folders: the lock comes and goes
    result = _infer(manifest, out, authors_weights, "--batch-size", 3, "--format", "both",
                    "--save", "disparity,confidence,hint,preview")
    assert result.exit_code == 0 and _summary(result)["skipped"] == FRAMES and _summary(result)["written"] == 0
    assert {p: p.stat().st_mtime_ns for p in out.rglob("*.*") if p.is_file()} == stamps


@pytest.mark.slow
def test_a_corrupt_image_fails_alone_with_its_id(manifest, authors_weights, tmp_path):
    entries = read_manifest(manifest)[:3]  # one batch: the good frames still go through together
    bad = tmp_path / "bad_left.png"
    bad.write_bytes(b"\x89PNG\r\n\x1a\nthis is not a PNG")
    entries[1] = dataclasses.replace(entries[1], left=bad)
    write_manifest(tmp_path / "manifest.jsonl", entries)
    result = _infer(tmp_path / "manifest.jsonl", tmp_path / "out", authors_weights, "--batch-size", 3)
    assert result.exit_code == 3
    summary = _summary(result)
    assert (summary["written"], summary["failed"]) == (2, 1)
    assert summary["failures"][0]["id"] == entries[1].id and "bad_left.png" in summary["failures"][0]["reason"]
    assert f"frame {entries[1].id} failed" in result.stderr
    assert sorted(p.name for p in (tmp_path / "out").rglob("*.png")) == ["0000.png", "0002.png"]


@pytest.mark.parametrize("content", [b"", b"not a checkpoint at all", None])
def test_bad_weights_fail_before_any_output(manifest, tmp_path, content):
    weights = tmp_path / "weights.pth"
    if content is not None:
        weights.write_bytes(content)
    else:
        torch.save({"model": {"unrelated.weight": torch.zeros(3)}}, weights)
    result = _infer(manifest, tmp_path / "out", weights)
    assert result.exit_code == 1
    message = result.output.strip()
    assert message.startswith("Error: ") and len(message.splitlines()) == 1 and "weights.pth" in message
    assert not (tmp_path / "out").exists()


def test_unsafe_frame_id_is_rejected(manifest, authors_weights, tmp_path):
    write_manifest(tmp_path / "manifest.jsonl", [dataclasses.replace(read_manifest(manifest)[0], id="../escaped")])
    result = _infer(tmp_path / "manifest.jsonl", tmp_path / "out", authors_weights)
    assert result.exit_code == 1 and "not a usable file name" in result.output
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_an_interrupted_run_resumes(manifest, authors_weights, full_run, tmp_path):
    out = tmp_path / "out"
    command = module_command("infer", manifest, "--out", out, "--weights", authors_weights, "--format", "exr", "--json")
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=ROOT, env=CHILD_ENV)
    deadline = time.monotonic() + 120
    while not list(out.rglob("*.exr")) and time.monotonic() < deadline and process.poll() is None:
        time.sleep(0.02)
    process.send_signal(signal.SIGTERM)
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == 130, stderr.decode()
    assert b"rerun the same command" in stderr
    finished = list(out.rglob("*.exr"))
    assert 1 <= len(finished) < FRAMES and not list(out.rglob(".*.tmp*"))
    for path in finished:
        assert read_map(path).shape in {size for size in SIZES}
    rerun = subprocess.run(command, capture_output=True, check=False, cwd=ROOT, env=CHILD_ENV)
    assert rerun.returncode == 0, rerun.stderr.decode()
    summary = json.loads(rerun.stdout.decode().strip().splitlines()[-1])
    assert (summary["skipped"], summary["written"]) == (len(finished), FRAMES - len(finished))
    for entry in read_manifest(manifest):
        assert_same_depth(read_map(out / f"{entry.id}.exr"), read_map(full_run[0] / f"{entry.id}.exr"))


def _generic_rig(manifest, root):
    """A custom rig folder (generic layout: left/, right/, lidar/, calib.json) of the first frame."""
    for entry in read_manifest(manifest)[:1]:
        stem = entry.id.replace("/", "_")
        for folder, path in (("left", entry.left), ("right", entry.right), ("lidar", entry.hint_depth)):
            (root / folder).mkdir(parents=True, exist_ok=True)
            shutil.copy(path, root / folder / f"{stem}.png")
        focal, baseline = entry.focal_px, entry.baseline_m
    (root / "calib.json").write_text(json.dumps({"fx": focal, "baseline": baseline}))
    return root


@pytest.mark.slow
def test_a_dataset_folder_is_prepared_on_the_fly(manifest, authors_weights, tmp_path):
    rig = _generic_rig(manifest, tmp_path / "rig")
    (rig / "left" / "broken.png").write_bytes(b"not an image")  # prepare skips it: a failure
    shutil.copy(rig / "right" / "drive_0000.png", rig / "right" / "broken.png")
    shutil.copy(rig / "lidar" / "drive_0000.png", rig / "lidar" / "broken.png")
    result = _infer(rig, tmp_path / "out", authors_weights)
    assert result.exit_code == 3, result.output
    summary = _summary(result)
    assert (summary["frames"], summary["written"], summary["failed"]) == (2, 1, 1)
    assert summary["failures"][0]["id"] == "broken" and "broken.png" in summary["failures"][0]["reason"]
    assert (tmp_path / "out" / "prepared" / "manifest.jsonl").is_file()
    assert cv2.imread(str(tmp_path / "out" / "drive_0000.png"), cv2.IMREAD_UNCHANGED).shape == (100, 200)


def test_a_folder_that_is_no_dataset_fails_before_loading_weights(tmp_path):
    (tmp_path / "empty").mkdir()
    result = _infer(tmp_path / "empty", tmp_path / "out", tmp_path / "missing.pth")
    assert result.exit_code == 1 and "empty" in result.output and "missing.pth" not in result.output
    assert not (tmp_path / "out").exists()


def test_a_dataset_none_of_whose_frames_can_be_prepared_says_why(tmp_path):
    from tests.fixtures.datasets import write_generic

    write_generic(tmp_path / "d", kinds=("png", "bin"))
    for left in (tmp_path / "d" / "left").iterdir():
        left.write_bytes(b"not an image")
    result = run_cli("infer", str(tmp_path / "d"), "--out", str(tmp_path / "out"), "--method", "lidar-linear")
    assert result.exit_code == 1
    assert result.stderr.strip().startswith(f"Error: {tmp_path / 'd'}: none of its 2 frame(s) could be prepared; "
                                            f"the first, frame_bin: {tmp_path / 'd' / 'left' / 'frame_bin.png'}: ")


@pytest.mark.slow
def test_under_torchrun_each_process_takes_its_shard(manifest, authors_weights, full_run):
    """RANK/WORLD_SIZE select the process's share; with --shard it is a shard of the shard."""
    out, _ = full_run
    args = ["infer", str(manifest), "--out", str(out), "--weights", str(authors_weights), "--json",
            "--format", "both", "--save", "disparity,confidence,hint,preview"]
    env = {"RANK": "1", "WORLD_SIZE": "2", "LOCAL_RANK": "1"}
    result = run_cli(*args, env=env)
    assert result.exit_code == 0, result.output
    assert (_summary(result)["shard"], _summary(result)["frames"], _summary(result)["skipped"]) == ("1/2", 2, 2)
    result = run_cli(*args, "--shard", "1/2", env=env)
    assert (_summary(result)["shard"], _summary(result)["frames"]) == ("3/4", 1)


def test_an_unknown_device_is_a_usage_error_before_any_output(tmp_path):
    result = run_cli("infer", str(tmp_path), "--out", str(tmp_path / "out"), "--device", "tpu")
    assert result.exit_code == 2
    assert "'tpu' is not a device" in result.output
    assert not (tmp_path / "out").exists()


def test_limit_takes_the_first_frames_of_a_manifest_or_a_dataset(tmp_path):
    from tests.fixtures.datasets import write_generic

    manifest = write_ramp_frames(tmp_path / "data", [(32, 48)] * 3)
    result = run_cli("infer", manifest, "--out", tmp_path / "out", "--method", "lidar-nearest", "--limit", "2", "--json")
    assert result.exit_code == 0 and json.loads(result.stdout)["written"] == 2
    ids = [e.id for e in read_manifest(manifest)]
    assert [(tmp_path / "out" / f"{i}.png").exists() for i in ids] == [True, True, False]
    write_generic(tmp_path / "rig", kinds=("png", "bin", "npy"))
    result = run_cli("infer", tmp_path / "rig", "--out", tmp_path / "rig_out", "--method", "lidar-nearest", "--limit", "1",
                     "--json")
    assert result.exit_code == 0 and json.loads(result.stdout)["frames"] == 1
    assert len(read_manifest(tmp_path / "rig_out" / "prepared" / "manifest.jsonl")) == 1


@pytest.mark.slow
def test_workers_is_the_deprecated_spelling_of_io_threads(tmp_path):
    """``--workers`` means processes in train and adapt; infer's threads are ``--io-threads`` (the old
    spelling still runs, with a deprecation warning, and is not offered in --help)."""
    sample = ROOT / "sample_data" / "kitti"
    new = run_cli("infer", sample, "--layout", "kitti-completion", "--out", tmp_path / "new", "--method", "lidar-linear",
                  "--io-threads", "1", "--json")
    old = run_cli("infer", sample, "--layout", "kitti-completion", "--out", tmp_path / "old", "--method", "lidar-linear",
                  "--workers", "1", "--json")
    assert new.exit_code == old.exit_code == 0, (new.output, old.output)
    assert "deprecated" not in new.stderr and "--io-threads replaces it" in old.stderr
    assert json.loads(old.stdout)["written"] == 3
    help_text = run_cli("infer", "--help").output
    assert "--io-threads" in help_text and "--workers" not in help_text
