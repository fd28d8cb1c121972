"""Out-of-range values of --threads, --limit and --max-uncertainty are command-line errors naming the option."""

from __future__ import annotations

import pytest

from tests.fixtures.cli import run_cli
from tests.fixtures.frames import write_ramp_frames


@pytest.mark.parametrize("command, option, value", [
    ("infer", "--threads", "0"), ("prepare", "--threads", "0"), ("score", "--threads", "-2"),
    ("infer", "--limit", "0"), ("infer", "--max-uncertainty", "-1"), ("infer", "--max-uncertainty", "0"),
    ("infer", "--max-uncertainty", "nan"),
])
def test_a_bad_value_is_exit_2_naming_the_option(tmp_path, command, option, value):
    manifest = write_ramp_frames(tmp_path / "data", [(32, 48)])
    args = {"infer": [manifest, "--out", tmp_path / "out", "--method", "lidar-nearest"],
            "prepare": [tmp_path / "data", "--out", tmp_path / "out"],
            "score": [tmp_path / "data", tmp_path / "data"]}[command]
    result = run_cli(command, *args, option, value)
    assert result.exit_code == 2, result.output
    assert f"Invalid value for '{option}'" in result.output and "Traceback" not in result.output
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("command, option", [("infer", "--threads"), ("infer", "--limit"), ("infer", "--strict"),
                                             ("infer", "--max-uncertainty"), ("prepare", "--strict"),
                                             ("score", "--threads"), ("train", "--threads"), ("adapt", "--threads")])
def test_every_new_option_has_help(command, option):
    text = run_cli(command, "--help").output
    line = next(line for line in text.splitlines() if line.strip().startswith(option))
    assert len(line.strip()) > len(option) + 5  # the option is described, not only named
