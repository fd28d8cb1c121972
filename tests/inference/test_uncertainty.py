"""The per-pixel standard deviation: large at depth edges and far from hints, in metres, saved by infer."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sdgdepth_cli.inference.support import SIGMA_MARGIN, unsupported_pixels
from sdgdepth_cli.inference.uncertainty import (
    FITTED,
    MAX_SIGMA_M,
    UncertaintyModel,
    add_uncertainty,
    depth_sigma,
    edge_range,
    hint_reach,
)
from sdgdepth_cli.io.images import read_rgb
from sdgdepth_cli.io.manifest import read_manifest
from sdgdepth_cli.io.maps import read_map
from tests.fixtures.cli import run_cli
from tests.fixtures.frames import write_ramp_frames


def test_edge_range_is_the_local_max_minus_min():
    disparity = np.zeros((20, 20), np.float32)
    disparity[:, 10:] = 8.0
    edge = edge_range(disparity, window=2)
    assert edge[5, 9] == 8.0 and edge[5, 10] == 8.0 and edge[5, 7] == 0.0 and edge[5, 13] == 0.0


def test_hint_reach_is_the_distance_to_the_nearest_hint():
    hints = np.zeros((9, 9), np.float32)
    hints[4, 4] = 1.0
    reach = hint_reach(hints)
    assert reach[4, 4] == 0 and reach[4, 7] == pytest.approx(3.0) and reach[0, 4] == pytest.approx(4.0)
    assert (hint_reach(np.zeros((3, 4), np.float32)) == 5.0).all()  # no hint: the diagonal everywhere


def test_sigma_grows_at_edges_far_from_hints_and_with_depth_squared():
    model = UncertaintyModel(floor=0.1, edge_gain=0.5, reach_gain=0.05)
    depth = np.full((40, 40), 10.0, np.float32)
    hints = np.zeros((40, 40), np.float32)
    hints[:20:2, ::2] = 10.0  # hints in the top half only
    flat = depth_sigma(depth, hints, 100.0, model)
    assert flat[39, 20] > 5 * flat[10, 20]  # far from every hint
    np.testing.assert_allclose(depth_sigma(depth * 2, hints / 2, 100.0, model)[10, 20], 4 * flat[10, 20], rtol=1e-5)
    stepped = depth.copy()
    stepped[:, 20:] = 20.0
    assert depth_sigma(stepped, hints, 100.0, model)[10, 19] > 10 * flat[10, 19]


def test_sigma_is_capped_and_a_pixel_without_depth_gets_the_cap():
    depth = np.array([[0.0, 5000.0, 1.0]], np.float32)
    sigma = depth_sigma(depth, np.zeros_like(depth), 1.0, FITTED)
    assert sigma[0, 0] == MAX_SIGMA_M and sigma[0, 1] == MAX_SIGMA_M and sigma[0, 2] < MAX_SIGMA_M


@pytest.mark.parametrize("fmt", ["exr", "png"])
def test_infer_saves_the_standard_deviation_of_the_depth_it_writes(tmp_path, fmt):
    manifest = write_ramp_frames(tmp_path / "data", [(40, 60)])
    result = run_cli("infer", manifest, "--out", tmp_path / "out", "--format", fmt, "--save", "uncertainty",
                     "--method", "lidar-linear")
    assert result.exit_code == 0, result.output
    entry = read_manifest(manifest)[0]
    depth = read_map(tmp_path / "out" / f"{entry.id}.{fmt}", "depth")
    saved = read_map(tmp_path / "out" / "uncertainty" / f"{entry.id}.{fmt}", "depth")
    expected = _expected_sigma(entry, depth)
    np.testing.assert_allclose(saved, expected, rtol=1e-3, atol=1 / 256 if fmt == "png" else 1e-6)


def _expected_sigma(entry, depth):
    """The standard deviation infer gives ``depth`` of ``entry``'s frame (a classical method's: no range)."""
    hints = read_map(entry.hint_disparity, "disparity")
    unsupported = unsupported_pixels(depth, read_rgb(entry.left), read_rgb(entry.right), hints, entry.focal_baseline,
                                     margin=SIGMA_MARGIN)  # the standard deviation's, not the mask's
    return depth_sigma(depth, hints, entry.focal_baseline, unsupported=unsupported)


def test_an_unsupported_pixel_gets_the_unsupported_term():
    depth = np.full((20, 20), 10.0, np.float32)
    hints = np.full((20, 20), 10.0, np.float32)
    unsupported = np.zeros((20, 20), bool)
    unsupported[5, 5] = True
    model = UncertaintyModel(floor=0.1, edge_gain=0.0, reach_gain=0.0, unsupported_gain=2.0)
    sigma = depth_sigma(depth, hints, 100.0, model, unsupported)
    assert sigma[5, 5] == pytest.approx(np.hypot(0.1, 2.0) * 100 / 100.0, rel=1e-5)
    assert sigma[0, 0] == pytest.approx(0.1, rel=1e-5)


def test_saved_uncertainty_is_redone_when_its_model_changes(tmp_path, monkeypatch):
    import sdgdepth_cli.inference.job as job

    manifest = write_ramp_frames(tmp_path / "data", [(40, 60)])
    args = ("infer", manifest, "--out", tmp_path / "out", "--save", "uncertainty", "--method", "lidar-linear", "--json")
    assert json.loads(run_cli(*args).stdout)["written"] == 1
    assert json.loads(run_cli(*args).stdout)["skipped"] == 1
    monkeypatch.setattr(job, "FITTED", UncertaintyModel(floor=1.0, edge_gain=1.0, reach_gain=1.0))
    again = json.loads(run_cli(*args).stdout)
    assert again["written"] == 1 and len(again["redone"]) == 1


def test_add_uncertainty_adds_sigma_and_empties_every_map_where_it_is_too_large():
    depth = np.full((30, 30), 10.0, np.float32)
    hints = np.zeros((30, 30), np.float32)
    hints[:10, :10] = 10.0  # hints in one corner: the far corner is unsupported
    maps = {"depth": depth.copy(), "confidence": np.ones_like(depth)}
    model = UncertaintyModel(floor=0.01, edge_gain=0.1, reach_gain=0.05)
    limit = float(depth_sigma(depth, hints, 100.0, model)[20, 20])
    sigma = depth_sigma(depth, hints, 100.0, model)
    assert add_uncertainty(dict(maps), hints, 100.0, None, model) is None
    share = add_uncertainty(maps, hints, 100.0, limit, model)
    masked = sigma > limit
    assert 0 < share == masked.mean() < 1
    assert (maps["depth"][masked] == 0).all() and (maps["confidence"][masked] == 0).all()
    assert (maps["uncertainty"][masked] == 0).all()
    np.testing.assert_array_equal(maps["uncertainty"][~masked], sigma[~masked])
    assert (maps["depth"][:10, :10] == 10.0).all()


def test_infer_max_uncertainty_masks_and_says_how_much(tmp_path):
    manifest = write_ramp_frames(tmp_path / "data", [(40, 60)])
    entry = read_manifest(manifest)[0]
    args = ["infer", manifest, "--out", tmp_path / "out", "--format", "exr", "--method", "lidar-linear", "--json"]
    plain = json.loads(run_cli(*args).stdout)
    depth = read_map(tmp_path / "out" / f"{entry.id}.exr", "depth")
    sigma = _expected_sigma(entry, depth)
    limit = float(np.median(sigma))
    masked = json.loads(run_cli(*args, "--max-uncertainty", str(limit)).stdout)
    assert plain["masked"] == {} and len(masked["redone"]) == 1  # another setting: the frame is redone
    written = read_map(tmp_path / "out" / f"{entry.id}.exr", "depth")
    assert masked["masked"][entry.id] == pytest.approx(float((sigma > limit).mean()))
    assert (written[sigma > limit] == 0).all() and (written[sigma <= limit] > 0).all()
    stricter = json.loads(run_cli(*args, "--max-uncertainty", str(limit / 2)).stdout)
    assert len(stricter["redone"]) == 1 and stricter["masked"][entry.id] > masked["masked"][entry.id]
    text = run_cli(*args[:-1], "--max-uncertainty", str(limit), "--overwrite")
    assert "masked " in text.stdout and "of the pixels, no value in every map" in text.stdout
