"""``infer`` says how much of the depth nothing supports (measured on its first frame), and points
to ``--mask-unsupported`` when that is much."""

from __future__ import annotations

import json

import pytest

from sdgdepth_cli.cli.infer import UNSUPPORTED_NOTICE, unsupported_line
from sdgdepth_cli.io.maps import read_map, write_map
from tests.fixtures.cli import run_cli
from tests.fixtures.frames import write_plane_frames


def _frames_with_hints_below_only(root):
    """Plane frames whose hints are kept in the lower third only: the rows above have no LiDAR."""
    manifest = write_plane_frames(root, count=2, height=96, width=192)
    for kind in ("disparity", "depth"):
        for path in sorted((root / "frames" / f"hint_{kind}").glob("*.png")):
            hints = read_map(path, kind)
            hints[: 2 * hints.shape[0] // 3] = 0
            write_map(path, hints, kind)
    return manifest


@pytest.mark.slow
def test_the_summary_gives_the_first_frames_unsupported_share_and_points_to_the_mask(tmp_path):
    manifest = _frames_with_hints_below_only(tmp_path / "data")
    done = run_cli("infer", manifest, "--out", tmp_path / "out", "--preset", "lite", "--json")
    assert done.exit_code == 0, done.output
    frame_id, share = json.loads(done.stdout)["unsupported_sample"]
    assert frame_id == "0000" and 0.0 < share <= 1.0
    text = run_cli("infer", manifest, "--out", tmp_path / "out2", "--preset", "lite")
    assert text.exit_code == 0 and f"{100 * share:.1f} % of the pixels of frame 0000 have neither" in text.output
    masked = run_cli("infer", manifest, "--out", tmp_path / "out3", "--preset", "lite", "--mask-unsupported", "--json")
    assert json.loads(masked.stdout)["unsupported_sample"] is None  # the mask says it: "masked ... %"


def test_the_line_points_to_the_flag_only_when_the_share_is_large():
    assert "--mask-unsupported" in unsupported_line("a", UNSUPPORTED_NOTICE)
    assert "--mask-unsupported" not in unsupported_line("a", UNSUPPORTED_NOTICE / 2)
    assert unsupported_line("a", 0.441).startswith("44.1 % of the pixels of frame a have neither")

