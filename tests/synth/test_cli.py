"""``sdgdepth synth`` end to end through the CLI."""

from __future__ import annotations

import json
from pathlib import Path

from tests.fixtures.cli import run_cli, run_module

SMALL = ["--size", "48x128"]


def _files(root: Path) -> dict[str, bytes]:
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def test_json_summary_resume_and_prefix(tmp_path: Path) -> None:
    first = run_cli("synth", str(tmp_path / "a"), "-n", "2", "--seed", "9", *SMALL, "--json",
                                 "--jobs", "1")
    assert first.exit_code == 0, first.output
    summary = json.loads(first.output)
    assert summary["rendered"] == 2 and summary["skipped"] == 0 and summary["layout"] == "kitti-raw"
    again = run_cli("synth", str(tmp_path / "a"), "-n", "3", "--seed", "9", *SMALL, "--json",
                                 "--jobs", "1")
    assert json.loads(again.output)["skipped"] == 2 and json.loads(again.output)["rendered"] == 1
    # Frames 0..1 of a 3-frame run are those of a 2-frame run, byte for byte, also when the
    # frames are rendered by parallel processes.
    run_cli("synth", str(tmp_path / "b"), "-n", "3", "--seed", "9", *SMALL, "--jobs", "2")
    assert _files(tmp_path / "a") == _files(tmp_path / "b")
    names = sorted(_files(tmp_path / "a"))
    assert "2011_09_26/2011_09_26_drive_0009_sync/velodyne_points/data/0000000002.bin" in names


def test_an_incomplete_frame_is_rendered_again(tmp_path: Path) -> None:
    args = ["synth", str(tmp_path), "-n", "2", "--seed", "4", *SMALL, "--json", "--jobs", "1"]
    assert run_cli(*args).exit_code == 0
    before = _files(tmp_path)
    scan = tmp_path / "2011_09_26" / "2011_09_26_drive_0004_sync" / "velodyne_points" / "data" / "0000000001.bin"
    scan.unlink()  # as if the run had been stopped while writing frame 1
    again = json.loads(run_cli(*args).output)
    assert (again["rendered"], again["skipped"]) == (1, 1)
    assert _files(tmp_path) == before


def test_bad_size_is_a_one_line_error(tmp_path: Path) -> None:
    result = run_cli("synth", str(tmp_path), "-n", "1", "--size", "375by1242")
    assert result.exit_code == 2
    assert "is not HEIGHTxWIDTH" in result.output


def test_split_is_refused_outside_kitti_completion(tmp_path: Path) -> None:
    result = run_cli("synth", str(tmp_path), "-n", "1", "--split", "val")
    assert result.exit_code == 2
    assert "only the kitti-completion layout has splits" in result.output


def test_mixing_sizes_in_one_root_is_refused(tmp_path: Path) -> None:
    assert run_cli("synth", str(tmp_path), "-n", "1", *SMALL).exit_code == 0
    result = run_cli("synth", str(tmp_path), "-n", "1", "--size", "64x160")
    assert result.exit_code == 1
    assert "already holds a different calibration" in result.output
    assert "Traceback" not in result.output


def test_unwritable_output_is_a_clean_error(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("x")
    result = run_cli("synth", str(blocker / "out"), "-n", "1", *SMALL)
    assert result.exit_code != 0 and "Traceback" not in result.output


def test_module_entry_point_generic_layout(tmp_path: Path) -> None:
    run = run_module("synth", tmp_path, "-n", "1", *SMALL, "--layout", "generic", "--json")
    assert run.returncode == 0, run.stderr
    assert json.loads(run.stdout)["rendered"] == 1
    assert (tmp_path / "calib.json").is_file() and (tmp_path / "gt" / "0_000000.png").is_file()


def test_scenes_option(tmp_path: Path) -> None:
    import cv2

    from sdgdepth_cli.synth.rig import KITTI_WIDTH, Rig

    base = ["-n", "1", "--seed", "3", "--size", "96x320", "--layout", "generic", "--jobs", "1", "--json"]
    runs = {}
    for name, extra in (("default", []), ("driving", ["--scenes", "driving"]),
                        ("close", ["--scenes", "close-range"])):
        result = run_cli("synth", str(tmp_path / name), *base, *extra)
        assert result.exit_code == 0, result.output
        assert json.loads(result.output)["scenes"] == (extra[1] if extra else "driving")
        runs[name] = _files(tmp_path / name)
    assert runs["default"] == runs["driving"]  # the default is the driving scenes, byte for byte
    assert runs["close"]["gt/3_000000.png"] != runs["driving"]["gt/3_000000.png"]
    depth = cv2.imread(str(tmp_path / "close" / "gt" / "3_000000.png"), cv2.IMREAD_UNCHANGED) / 256.0
    rig = Rig(width=320, height=96)
    assert (rig.fx * rig.baseline / depth[depth > 0]).max() * KITTI_WIDTH / rig.width > 100
    refused = run_cli("synth", str(tmp_path / "x"), *base, "--scenes", "indoor")
    assert refused.exit_code == 2
