"""``sdgdepth infer --scale/--max-width/--memory-limit``: options checked, memory refused in one
line, an HD frame through ``--scale auto`` inside 2 GiB with the default preset."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from sdgdepth_cli.inference.memory import estimate_peak_mib
from sdgdepth_cli.io.manifest import read_manifest
from sdgdepth_cli.io.maps import read_map
from tests.fixtures.cli import run_cli
from tests.fixtures.frames import write_ramp_frames

ROOT = Path(__file__).resolve().parents[2]
SAMPLE = ROOT / "sample_data" / "kitti"
SDGDEPTH = [sys.executable, "-c", "from sdgdepth_cli.cli.main import main; main()"]


@pytest.mark.parametrize("value, problem", [("0", "is not in (0, 1]"), ("1.5", "is not in (0, 1]"),
                                            ("half", "is not a number or 'auto'")])
def test_a_bad_scale_is_a_usage_error_naming_the_option(tmp_path: Path, value: str, problem: str) -> None:
    result = run_cli("infer", str(SAMPLE), "--out", str(tmp_path), "--scale", value)
    assert result.exit_code == 2 and "--scale" in result.output and problem in result.output


@pytest.mark.slow
def test_a_run_that_would_not_fit_is_refused_in_one_line_with_a_scale_that_fits(tmp_path: Path) -> None:
    limit_gib = (estimate_peak_mib("guided", 188, 621) + 1) / 1024  # scale 0.5 of KITTI's 375x1242 fits
    args = ["infer", str(SAMPLE), "--layout", "kitti-completion", "--out", str(tmp_path / "out"),
            "--memory-limit", f"{limit_gib:.3f}", "--json"]
    result = run_cli(*args)
    assert result.exit_code == 1
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("Error: --scale: one batch of 1 375x1242 frame(s) at scale 1")
    assert "--scale 0." in lines[0] and lines[0].endswith(" fits")
    assert not (tmp_path / "out" / ".sdgdepth" / "infer").exists()  # refused before any frame
    suggested = lines[0].rsplit("--scale ", 1)[1].split()[0]
    fitted = run_cli(*args, "--scale", suggested)
    assert fitted.exit_code == 0, fitted.output
    assert json.loads(fitted.stdout)["written"] == 3


@pytest.mark.slow
def test_an_hd_frame_runs_at_scale_auto_inside_2_gib_and_comes_back_at_its_size(tmp_path: Path) -> None:
    manifest = write_ramp_frames(tmp_path / "data", [(1200, 1920)])
    out = tmp_path / "out"
    done = subprocess.run([*SDGDEPTH, "infer", str(manifest), "--out", str(out),
                           "--scale", "auto", "--memory-limit", "2", "--save", "disparity", "--json"],
                          capture_output=True, text=True, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    assert summary["written"] == 1 and 0 < summary["scales"]["1200x1920"] <= 1
    assert summary["peak_rss_mib"] <= 2048
    entry = read_manifest(manifest)[0]
    assert read_map(out / f"{entry.id}.png").shape == (1200, 1920)
    assert read_map(out / "disparity" / f"{entry.id}.png").shape == (1200, 1920)
