"""Out-of-range values of the newer options (--threads, --limit, --max-uncertainty, --engine, export's
--size and --format, depth-to-points' --frame, prepare's Middlebury options, train's real-scene
options) are command-line errors naming the option."""

from __future__ import annotations

import pytest

from tests.fixtures.cli import run_cli
from tests.fixtures.frames import write_ramp_frames


@pytest.mark.parametrize("command, option, value", [
    ("infer", "--threads", "0"), ("prepare", "--threads", "0"), ("score", "--threads", "-2"),
    ("infer", "--limit", "0"), ("infer", "--max-uncertainty", "-1"), ("infer", "--max-uncertainty", "0"),
    ("infer", "--max-uncertainty", "nan"), ("infer", "--engine", "tensorrt"), ("export", "--size", "375"),
    ("export", "--size", "8x8"), ("export", "--format", "tflite"), ("depth-to-points", "--frame", "world"),
    ("prepare", "--hints", "rings"), ("prepare", "--focal", "-1"), ("prepare", "--baseline", "0"),
    ("prepare", "--gt-scale", "nan"), ("train", "--repeat", "0"), ("train", "--stereo-gate", "-3"),
])
def test_a_bad_value_is_exit_2_naming_the_option(tmp_path, command, option, value):
    manifest = write_ramp_frames(tmp_path / "data", [(32, 48)])
    args = {"infer": [manifest, "--out", tmp_path / "out", "--method", "lidar-nearest"],
            "prepare": [tmp_path / "data", "--out", tmp_path / "out"],
            "score": [tmp_path / "data", tmp_path / "data"],
            "train": ["--data", manifest, "--out", tmp_path / "out"],
            "export": ["--out", tmp_path / "out" / "m.onnx"] + ([] if option == "--format" else ["--format", "onnx"]),
            "depth-to-points": [tmp_path / "data", tmp_path / "out", "--manifest", manifest]}[command]
    words = ["convert", command] if command == "depth-to-points" else [command]
    result = run_cli(*words, *args, option, value)
    assert result.exit_code == 2, result.output
    assert f"Invalid value for '{option}'" in result.output and "Traceback" not in result.output
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("command, option", [("infer", "--threads"), ("infer", "--limit"), ("infer", "--strict"),
                                             ("infer", "--max-uncertainty"), ("prepare", "--strict"),
                                             ("score", "--threads"), ("train", "--threads"), ("adapt", "--threads"),
                                             ("infer", "--mask-unsupported"), ("infer", "--engine"),
                                             ("export", "--format"), ("export", "--weights"), ("export", "--size"),
                                             ("export", "--out"), ("export", "--check"), ("depth-to-points", "--frame")])
def test_every_new_option_has_help(command, option):
    text = run_cli(*(["convert", command] if command == "depth-to-points" else [command]), "--help").output
    line = next(line for line in text.splitlines() if line.strip().startswith(option))
    assert len(line.strip()) > len(option) + 5  # the option is described, not only named
