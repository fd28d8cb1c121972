"""``sdgdepth convert format`` / ``disparity-to-depth`` / ``depth-to-disparity`` through the CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from sdgdepth_cli.io.manifest import ManifestEntry, read_manifest, write_manifest
from sdgdepth_cli.io.maps import read_map, write_map
from sdgdepth_cli.model import bundled_weights
from tests.fixtures.cli import run_cli


@pytest.fixture
def depth():
    values = np.random.default_rng(0).uniform(1.0, 80.0, (12, 20)).astype(np.float32)
    values[0, :5] = 0
    return values


@pytest.mark.parametrize("first,second", [(".png", ".exr"), (".exr", ".npy"), (".npy", ".png")])
def test_format_round_trip_of_a_file(tmp_path, depth, first, second):
    write_map(tmp_path / f"a{first}", depth, "depth")
    result = run_cli("convert", "format", tmp_path / f"a{first}", tmp_path / f"b{second}")
    assert result.exit_code == 0, result.output
    assert "1 written, 0 failed" in result.output
    converted = read_map(tmp_path / f"b{second}", "depth")
    tolerance = 0.5 / 256 + 1e-6 if ".png" in (first, second) else 0
    np.testing.assert_allclose(converted, depth, atol=tolerance)
    assert (converted == 0).sum() == 5


def test_format_of_a_folder_mirrors_it_and_reports_bad_files(tmp_path, depth):
    for name in ("x/0001", "x/0002", "y/0003", "disparity/x/0001", "prepared/hints/x"):
        write_map(tmp_path / "in" / f"{name}.png", depth, "disparity")  # infer's own folders are skipped
    (tmp_path / "in" / "x" / "0002.png").write_bytes(b"broken")
    result = run_cli("convert", "format", tmp_path / "in", tmp_path / "out", "--kind", "disparity", "--to", "exr", "--json")
    assert result.exit_code == 3
    record = json.loads(result.stdout.strip().splitlines()[-1])
    assert record["written"] == 2 and record["failed"] == 1 and "0002.png" in record["failures"][0]["path"]
    np.testing.assert_allclose(read_map(tmp_path / "out" / "y" / "0003.exr", "disparity"), depth, atol=0.5 / 256 + 1e-6)
    assert not (tmp_path / "out" / "x" / "0002.exr").exists()
    assert not (tmp_path / "out" / "disparity").exists() and not (tmp_path / "out" / "prepared").exists()


def test_format_of_a_folder_needs_to(tmp_path, depth):
    write_map(tmp_path / "in" / "a.png", depth)
    result = run_cli("convert", "format", tmp_path / "in", tmp_path / "out")
    assert result.exit_code == 2 and "--to" in result.output


def test_disparity_to_depth_with_focal_and_baseline_and_back(tmp_path):
    disparity = np.array([[0.0, 10.0], [20.0, 40.0]], np.float32)
    write_map(tmp_path / "d.exr", disparity, "disparity")
    result = run_cli("convert", "disparity-to-depth", tmp_path / "d.exr", tmp_path / "z.exr", "--focal", 720, "--baseline", 0.5)
    assert result.exit_code == 0, result.output
    np.testing.assert_allclose(read_map(tmp_path / "z.exr", "depth"), [[0, 36], [18, 9]], rtol=1e-6)
    result = run_cli("convert", "depth-to-disparity", tmp_path / "z.exr", tmp_path / "back.npy", "--focal", 720, "--baseline", 0.5)
    assert result.exit_code == 0, result.output
    np.testing.assert_allclose(np.load(tmp_path / "back.npy"), disparity, rtol=1e-6)


def test_disparity_to_depth_per_frame_from_a_manifest(tmp_path):
    entries = [ManifestEntry(id=f"drive/{i}", left=tmp_path / "l.png", right=tmp_path / "r.png",
                             hint_depth=tmp_path / "h.png", hint_disparity=tmp_path / "p.png",
                             focal_px=100.0 * (i + 1), baseline_m=0.5, height=2, width=2) for i in range(2)]
    write_manifest(tmp_path / "manifest.jsonl", entries)
    for i in range(2):
        write_map(tmp_path / "disp" / "drive" / f"{i}.png", np.full((2, 2), 10.0, np.float32), "disparity")
    result = run_cli("convert", "disparity-to-depth", tmp_path / "disp", tmp_path / "depth", "--manifest", tmp_path / "manifest.jsonl")
    assert result.exit_code == 0, result.output
    assert read_map(tmp_path / "depth" / "drive" / "0.png")[0, 0] == 5.0
    assert read_map(tmp_path / "depth" / "drive" / "1.png")[0, 0] == 10.0


def test_calibration_must_be_given(tmp_path):
    write_map(tmp_path / "d.png", np.ones((2, 2), np.float32), "disparity")
    result = run_cli("convert", "disparity-to-depth", tmp_path / "d.png", tmp_path / "z.png", "--focal", 700)
    assert result.exit_code == 2 and "--manifest or both --focal and --baseline" in result.output
    for focal, baseline in ((700, 0), ("inf", 0.5), (1e-30, 1e-30)):
        result = run_cli("convert", "disparity-to-depth", tmp_path / "d.png", tmp_path / "z.png", "--focal", focal,
                         "--baseline", baseline)
        assert result.exit_code == 2 and "range" in result.output and "Traceback" not in result.output
    assert not (tmp_path / "z.png").exists()


@pytest.mark.slow
def test_checkpoint_to_ours_records_the_preset_and_converts_back(tmp_path, authors_weights):
    from benchmarks.common.reference import authors_state_dict
    from sdgdepth_cli.model.checkpoints import UNUSED_AUTHORS_PREFIXES, read_checkpoint

    result = run_cli("convert", "checkpoint", authors_weights, tmp_path / "ours.pt")
    assert result.exit_code == 0, result.output
    assert "sdgdepth checkpoint, preset official" in result.output
    saved = torch.load(tmp_path / "ours.pt", weights_only=True)
    assert saved["format"] == "sdgdepth" and saved["preset"] == "official"
    result = run_cli("convert", "checkpoint", tmp_path / "ours.pt", tmp_path / "back.pth", "--to", "authors")
    assert result.exit_code == 0, result.output
    back = torch.load(tmp_path / "back.pth", weights_only=True)["model"]
    original = authors_state_dict()
    assert set(back) == set(original)  # strict loading in the research code works
    for key, value in original.items():
        if key.startswith(UNUSED_AUTHORS_PREFIXES):  # never used by the forward pass: zeros
            assert back[key].shape == value.shape and not back[key].any()
        else:
            assert torch.equal(back[key], value)
    assert read_checkpoint(tmp_path / "back.pth")[0].keys() == saved["model"].keys()


def test_checkpoint_bad_file_and_bad_preset(tmp_path, authors_weights):
    (tmp_path / "junk.pth").write_bytes(b"junk")
    result = run_cli("convert", "checkpoint", tmp_path / "junk.pth", tmp_path / "out.pt")
    assert result.exit_code == 1 and "junk.pth" in result.output and len(result.output.strip().splitlines()) == 1
    result = run_cli("convert", "checkpoint", authors_weights, tmp_path / "out.pt", "--preset", "nonexistent")
    assert result.exit_code == 2 and "'nonexistent' is not one of 'official', 'lite'" in result.output
    assert not (tmp_path / "out.pt").exists()


def test_a_single_file_takes_its_calibration_from_the_matching_frame(tmp_path):
    from sdgdepth_cli.convert.files import Calibration
    from sdgdepth_cli.core.errors import InputError

    entries = [ManifestEntry(id=f"drive/{name}", left=tmp_path / "l.png", right=tmp_path / "r.png",
                             hint_depth=tmp_path / "h.png", hint_disparity=tmp_path / "p.png",
                             focal_px=focal, baseline_m=0.5, height=2, width=2)
               for name, focal in (("0001", 100.0), ("0002", 200.0))]
    calibration = Calibration(entries=entries)
    assert calibration(tmp_path / "0002.png") == 100.0
    with pytest.raises(InputError, match="no frame of the manifest matches"):
        calibration(tmp_path / "other.png")


def test_a_full_disk_is_a_failed_file_and_a_rerun_converts_it(tmp_path, tiny_disk):
    from tests.fixtures.disk import fill

    values = np.random.default_rng(1).uniform(1.0, 80.0, (200, 300)).astype(np.float32)
    write_map(tmp_path / "a.exr", values)
    write_map(tmp_path / "size.png", values)
    fill(tiny_disk, leave=(tmp_path / "size.png").stat().st_size - 2000)  # all but the last 2 KB fit
    result = run_cli("convert", "format", tmp_path / "a.exr", tiny_disk / "a.png", "--json")
    assert result.exit_code == 3, result.output
    assert json.loads(result.stdout.strip().splitlines()[-1])["written"] == 0
    assert "No space left on device" in result.output and not (tiny_disk / "a.png").exists()
    (tiny_disk / "filler").unlink()
    assert run_cli("convert", "format", tmp_path / "a.exr", tiny_disk / "a.png").exit_code == 0
    assert np.abs(read_map(tiny_disk / "a.png") - values).max() <= 0.5 / 256 + 1e-6


def test_aliased_outputs_are_refused_before_anything_is_written(tmp_path, depth):
    write_map(tmp_path / "d" / "a.png", depth)
    write_map(tmp_path / "d" / "b.png", depth)
    for target in (tmp_path / "d" / "sub", tmp_path / "d"):  # inside the input tree, or the tree itself
        result = run_cli("convert", "format", tmp_path / "d", target, "--to", "exr")
        assert result.exit_code == 1 and "lies inside the input folder" in result.output, result.output
    assert sorted(p.name for p in (tmp_path / "d").rglob("*")) == ["a.png", "b.png"]
    write_map(tmp_path / "d" / "a.npy", depth)  # a.png and a.npy: one output name for two inputs
    result = run_cli("convert", "format", tmp_path / "d", tmp_path / "out", "--to", "exr")
    assert result.exit_code == 1 and "would be written to this file; convert one of them on its own" in result.output
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())
    result = run_cli("convert", "format", tmp_path / "d" / "a.png", tmp_path / "d" / ".." / "d" / "a.png")
    assert result.exit_code == 1 and "is the input file" in result.output


def test_a_png_cannot_hold_300_px_so_convert_refuses_that_file(tmp_path):
    write_map(tmp_path / "disp300.exr", np.full((4, 6), 300.0, np.float32), "disparity")
    result = run_cli("convert", "format", tmp_path / "disp300.exr", tmp_path / "disp300.png", "--kind", "disparity")
    assert result.exit_code == 3 and "do not fit a 16-bit PNG" in result.output
    assert not (tmp_path / "disp300.png").exists()


@pytest.mark.parametrize("command", ["format", "depth-to-disparity"])
def test_a_file_in_the_way_of_the_output_folder_is_fatal_not_a_failed_file(tmp_path, depth, command):
    write_map(tmp_path / "a.png", depth, "depth")
    (tmp_path / "f").write_text("a regular file where the output folder should be\n")
    extra = ["--focal", "400", "--baseline", "0.3"] if command != "format" else []
    result = run_cli("convert", command, tmp_path / "a.png", tmp_path / "f" / "sub" / "b.exr", *extra)
    assert result.exit_code == 1, result.output
    assert result.stderr.strip() == f"Error: {tmp_path / 'f' / 'sub'}: cannot write here (Not a directory)"


def test_hidden_map_files_are_not_converted_but_reported(tmp_path, depth):
    source = tmp_path / "in"
    for name in ("a.png", ".b.png", ".x.deadbeef.tmp.png", ".cache/c.png"):
        write_map(source / name, depth, "depth")
    result = run_cli("convert", "format", source, tmp_path / "out", "--to", "exr", "--json")
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    assert (summary["written"], summary["failed"], summary["hidden"]) == (1, 0, 3)
    assert sorted(p.name for p in (tmp_path / "out").rglob("*.exr")) == ["a.exr"]
    for name in (".b.png", ".x.deadbeef.tmp.png", ".cache/c.png"):
        assert f"{source / name}: not converted: its name or a folder's starts with a dot" in result.stderr
    plain = run_cli("convert", "format", source, tmp_path / "out2", "--to", "npy")
    assert plain.stdout.strip() == "1 written, 0 failed, 3 hidden not converted"


def test_a_folder_of_only_hidden_maps_says_so(tmp_path, depth):
    write_map(tmp_path / "in" / ".b.png", depth, "depth")
    result = run_cli("convert", "format", tmp_path / "in", tmp_path / "out", "--to", "exr")
    assert result.exit_code == 1
    assert "no map files" in result.stderr and "only 1 hidden ones, whose names start with a dot" in result.stderr


def test_format_help_does_not_promise_a_default_output_format():
    text = " ".join(run_cli("convert", "format", "--help").stdout.split())
    assert "needed for a folder (no default)" in text and "default: each input's" not in text


def test_a_fifo_or_folder_named_like_a_map_is_a_failed_file_not_skipped(tmp_path, depth):
    import os

    source = tmp_path / "in"
    write_map(source / "a.exr", depth, "depth")
    os.mkfifo(source / "pipe.exr")
    (source / "dir.exr").mkdir()
    result = run_cli("convert", "format", source, tmp_path / "out", "--to", "npy", "--json")
    assert result.exit_code == 3, result.output
    summary = json.loads(result.stdout)
    assert (summary["written"], summary["failed"]) == (1, 2)
    reasons = {f["path"]: f["reason"] for f in summary["failures"]}
    assert reasons == {str(source / "dir.exr"): "not a regular file but a folder; expected a file",
                       str(source / "pipe.exr"): "not a regular file but a FIFO; expected a file"}


def test_depth_to_points_writes_a_cloud_per_map_from_its_frame(tmp_path):
    from dataclasses import replace

    from plyfile import PlyData

    from sdgdepth_cli.io.points import depth_to_points
    from tests.fixtures.frames import write_ramp_frames

    manifest = write_ramp_frames(tmp_path / "data", [(32, 48)] * 2)
    entries = [replace(e, principal_point=(20.0, 14.0)) for e in read_manifest(manifest)]
    write_manifest(manifest, entries)
    depth = np.full((32, 48), 7.0, np.float32)
    depth[0, 0] = 0  # no value: no point
    for entry in entries:
        write_map(tmp_path / "depth" / f"{entry.id}.exr", depth, "depth")
    write_map(tmp_path / "depth" / "stranger.exr", depth, "depth")
    result = run_cli("convert", "depth-to-points", tmp_path / "depth", tmp_path / "clouds", "--manifest", manifest, "--json")
    assert result.exit_code == 3, result.output
    summary = json.loads(result.stdout)
    assert summary["written"] == 2 and "no frame of the manifest matches this file" in summary["failures"][0]["reason"]
    vertex = PlyData.read(str(tmp_path / "clouds" / f"{entries[0].id}.ply"))["vertex"]
    assert vertex.count == depth.size - 1
    np.testing.assert_allclose(np.stack([vertex["x"], vertex["y"], vertex["z"]], axis=1),
                               depth_to_points(depth, entries[0].focal_px, (20.0, 14.0)))


def test_depth_to_points_in_the_lidar_frame_takes_each_frames_transform(tmp_path):
    from dataclasses import replace

    from plyfile import PlyData

    from sdgdepth_cli.io.points import depth_to_points, to_lidar_frame
    from tests.fixtures.frames import write_ramp_frames

    manifest = write_ramp_frames(tmp_path / "data", [(32, 48)] * 2)
    transform = ((0.0, -1.0, 0.0, 0.0), (0.0, 0.0, -1.0, -0.1), (1.0, 0.0, 0.0, -0.3), (0.0, 0.0, 0.0, 1.0))
    first, second = read_manifest(manifest)
    write_manifest(manifest, [replace(first, T_cam_lidar=transform), second])  # the second has none
    depth = np.full((32, 48), 7.0, np.float32)
    for entry in (first, second):
        write_map(tmp_path / "depth" / f"{entry.id}.exr", depth, "depth")
    result = run_cli("convert", "depth-to-points", tmp_path / "depth", tmp_path / "clouds", "--manifest", manifest,
                     "--frame", "lidar", "--json")
    assert result.exit_code == 3, result.output
    failures = json.loads(result.stdout)["failures"]
    assert len(failures) == 1 and f"frame {second.id} has no T_cam_lidar" in failures[0]["reason"]
    vertex = PlyData.read(str(tmp_path / "clouds" / f"{first.id}.ply"))["vertex"]
    camera = depth_to_points(depth, first.focal_px, (23.5, 15.5))  # no principal point: the image centre
    np.testing.assert_allclose(np.stack([vertex["x"], vertex["y"], vertex["z"]], axis=1),
                               to_lidar_frame(camera, np.array(transform)), atol=1e-5)


def test_convert_checkpoint_names_its_target_when_it_cannot_write(tmp_path, tiny_disk):
    from tests.fixtures.disk import fill

    source = bundled_weights("guided")
    (tmp_path / "regfile").write_text("a file where a folder is needed\n")
    blocked = run_cli("convert", "checkpoint", source, tmp_path / "regfile" / "x.pt")
    assert blocked.exit_code == 1 and "Traceback" not in blocked.output
    assert blocked.output.strip() == f"Error: {tmp_path / 'regfile' / 'x.pt'}: cannot write here (File exists)"
    fill(tiny_disk, leave=100_000)
    full = run_cli("convert", "checkpoint", source, tiny_disk / "x.pt")
    assert full.exit_code == 1 and "internal error" not in full.output
    assert full.output.strip() == f"Error: {tiny_disk / 'x.pt'}: cannot write here (No space left on device)"
    assert [p.name for p in tiny_disk.iterdir()] == ["filler"]  # no temporary left
