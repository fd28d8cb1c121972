"""``prepare`` reads what ``synth`` writes, through the ordinary layouts, for every layout."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from sdgdepth_cli.io.manifest import read_manifest
from sdgdepth_cli.io.maps import read_map
from sdgdepth_cli.synth.frame import render_frame
from sdgdepth_cli.synth.lidar import LidarSpec
from sdgdepth_cli.synth.rig import Rig
from sdgdepth_cli.synth.writers import frame_outputs
from tests.fixtures.cli import run_cli

SIZE = (96, 256)
RIG = Rig(width=SIZE[1], height=SIZE[0])
SEED = 31
EXPECTED_IDS = {
    "kitti-raw": ["2011_09_26_drive_0031_sync/0000000000", "2011_09_26_drive_0031_sync/0000000001"],
    "kitti-completion": ["2011_09_26_drive_0031_sync/0000000000", "2011_09_26_drive_0031_sync/0000000001"],
    "generic": ["31_000000", "31_000001"],
}


@pytest.mark.parametrize("layout", sorted(EXPECTED_IDS))
def test_prepare_reads_synth_output(tmp_path: Path, layout: str) -> None:
    src, prepared = tmp_path / "src", tmp_path / "prepared"
    made = run_cli("synth", str(src), "-n", "2", "--seed", str(SEED), "--size", "96x256",
                                "--layout", layout, "--lidar-noise", "0", "--jobs", "1", "--json")
    assert made.exit_code == 0, made.output
    result = run_cli("prepare", str(src), "--out", str(prepared), "--json")
    assert result.exit_code == 0, result.output
    summary = json.loads(result.output)
    assert summary["layout"] == layout  # detected from the folder structure alone

    entries = sorted(read_manifest(prepared / "manifest.jsonl"), key=lambda e: e.id)
    assert [e.id for e in entries] == EXPECTED_IDS[layout]
    for index, entry in enumerate(entries):
        out = frame_outputs(src, layout, SEED, index)
        assert entry.left.resolve() == out["left"].resolve()
        assert entry.right.resolve() == out["right"].resolve()
        assert (entry.height, entry.width) == SIZE
        assert entry.focal_px == pytest.approx(RIG.fx, rel=1e-6)
        assert entry.baseline_m == pytest.approx(RIG.baseline, rel=1e-5)

        frame = render_frame(SEED, index, RIG, LidarSpec(range_noise_m=0.0))
        hints = read_map(entry.hint_depth)
        valid = hints > 0
        assert valid.mean() > 0.02
        # Hints sit on the rendered surfaces (KITTI's occlusion artefacts aside).
        close = np.abs(hints[valid] - frame.depth_left[valid]) <= 0.03 * frame.depth_left[valid] + 0.02
        assert close.mean() > 0.9
        if layout == "kitti-raw":
            assert entry.gt_depth is None
            continue
        expected_gt = frame.semidense_left if layout == "kitti-completion" else frame.depth_left
        assert entry.gt_depth is not None
        assert np.allclose(read_map(entry.gt_depth), expected_gt, atol=1 / 256 + 1e-6)


def test_velodyne_raw_maps_equal_prepares_projection_of_the_scans(tmp_path: Path) -> None:
    for layout in ("kitti-raw", "kitti-completion"):
        made = run_cli("synth", str(tmp_path / "src"), "-n", "2", "--seed", "5", "--size", "96x256",
                                    "--layout", layout, "--jobs", "1")
        assert made.exit_code == 0, made.output
    result = run_cli("prepare", str(tmp_path / "src" / "2011_09_26"), "--out", str(tmp_path / "p"),
                                  "--layout", "kitti-raw", "--keep-see-through", "--json")
    assert result.exit_code == 0, result.output
    for index, entry in enumerate(sorted(read_manifest(tmp_path / "p" / "manifest.jsonl"), key=lambda e: e.id)):
        written = frame_outputs(tmp_path / "src", "kitti-completion", 5, index)["velodyne_raw_image_02"]
        assert np.array_equal(read_map(entry.hint_depth), read_map(written))
