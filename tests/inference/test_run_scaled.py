"""``run_inference`` at a scale: inputs resized, focal length and disparities consistent, outputs
at the input size, the scale in the provenance, memory refused up front, the disparity range said once."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import torch

from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.inference import OutputSpec
from sdgdepth_cli.inference.memory import estimate_peak_mib
from sdgdepth_cli.inference.plan import ScaleRequest, plan_scales
from sdgdepth_cli.inference.scaling import scaled_size
from sdgdepth_cli.io.manifest import read_manifest
from sdgdepth_cli.io.maps import read_map, write_map
from tests.fixtures.frames import BASELINE_M, FOCAL_PX, write_ramp_frames
from tests.fixtures.standin import Said, StandInModel, run_with


class HintModel(StandInModel):
    """Returns the largest hinted disparity everywhere, as disparity and as depth = fb / disparity;
    records the input sizes and focal x baseline it saw. ``preset`` and ``config`` as the network's."""

    def __init__(self, preset: str = "stand-in", max_disparity: int = 192) -> None:
        super().__init__()
        self.preset = preset
        self.config = SimpleNamespace(max_disparity=max_disparity)
        self.seen: list[tuple[tuple[int, int], float]] = []

    def predict(self, left, right, hint_disparity, focal_baseline, precision="fp32"):
        self.seen.append((tuple(left.shape[-2:]), float(focal_baseline[0])))
        disparity = hint_disparity[:, 0].amax(dim=(1, 2), keepdim=True).expand_as(hint_disparity[:, 0]).clone()
        return {"depth": focal_baseline[:, None, None] / disparity, "refined_disparity": disparity,
                "hint": disparity, "confidence": torch.ones_like(disparity)}


def frames_with_hint(root, sizes, disparity: float) -> list:
    """Generated frames whose hints are all ``disparity`` px."""
    entries = read_manifest(write_ramp_frames(root, sizes))
    for entry in entries:
        hint = read_map(entry.hint_disparity, "disparity")
        write_map(entry.hint_disparity, np.where(hint > 0, disparity, 0).astype(np.float32), "disparity")
    return entries


def run(entries, out, model, extras=("disparity",), **kwargs):
    return run_with(model, entries, OutputSpec(out, ("exr",), frozenset(extras)), **kwargs)


def test_a_half_scale_run_keeps_metric_depth_and_full_size_disparity_at_odd_sizes(tmp_path):
    entries = frames_with_hint(tmp_path / "data", [(41, 63), (37, 55)], disparity=20.0)
    model = HintModel()
    summary = run(entries, tmp_path / "out", model, scale=ScaleRequest(0.5))
    assert summary.written == 2 and summary.scales == {"37x55": 0.5, "41x63": 0.5}
    assert [size for size, _ in model.seen] == [(20, 32), (18, 28)]
    assert model.seen[0][1] == pytest.approx(FOCAL_PX * BASELINE_M * 32 / 63)  # focal follows the width
    for entry in entries:
        depth = read_map(tmp_path / "out" / f"{entry.id}.exr")
        disparity = read_map(tmp_path / "out" / "disparity" / f"{entry.id}.exr", "disparity")
        assert depth.shape == disparity.shape == (entry.height, entry.width)
        np.testing.assert_allclose(depth, FOCAL_PX * BASELINE_M / 20.0, rtol=1e-5)  # same metres as at scale 1
        np.testing.assert_allclose(disparity, 20.0, rtol=1e-5)  # px of the input, not of the network's size


def test_max_width_shrinks_only_wider_frames(tmp_path):
    entries = frames_with_hint(tmp_path / "data", [(40, 100), (30, 40)], disparity=10.0)
    model = HintModel()
    summary = run(entries, tmp_path / "out", model, scale=ScaleRequest(max_width=50))
    assert summary.scales == {"30x40": 1.0, "40x100": 0.5}
    assert [size for size, _ in model.seen] == [(20, 50), (30, 40)]


def test_a_rerun_at_another_scale_redoes_the_frames_and_at_the_same_scale_skips_them(tmp_path):
    entries = frames_with_hint(tmp_path / "data", [(40, 60)] * 2, disparity=10.0)
    out = tmp_path / "out"
    run(entries, out, HintModel())
    half = run(entries, out, HintModel(), scale=ScaleRequest(0.5))
    assert half.written == 2 and set(half.redone.values()) == {"made from other inputs (scale differs)"}
    again = run(entries, out, HintModel(), scale=ScaleRequest(0.5))
    assert (again.written, again.skipped) == (0, 2)
    auto = run(entries, out, HintModel(), scale=ScaleRequest(None))
    assert auto.written == 2 and len(auto.redone) == 2


def test_hints_beyond_the_range_are_said_once_with_a_scale_that_fits(tmp_path):
    entries = frames_with_hint(tmp_path / "data", [(40, 60)] * 3, disparity=250.0)
    observer = Said()
    summary = run(entries, tmp_path / "out", HintModel(), observer=observer)
    assert summary.written == 3 and summary.beyond_range == 3
    said = [line for line in observer.warnings if "inputs disagree" not in line]  # its hints are not the images' (checked elsewhere)
    assert said == summary.warnings and len(said) == 1
    assert "reach 250 px at scale 1, beyond the 190 px range" in said[0] and "--scale 0.76" in said[0]
    inside = run(frames_with_hint(tmp_path / "near", [(40, 60)], disparity=150.0), tmp_path / "out2", HintModel())
    assert inside.warnings == [] and inside.beyond_range == 0


def test_auto_picks_the_largest_scale_that_brings_the_hints_inside(tmp_path):
    entries = frames_with_hint(tmp_path / "data", [(40, 60)], disparity=250.0)  # PNG hints reach 256 px
    model = HintModel()
    summary = run(entries, tmp_path / "out", model, scale=ScaleRequest(None))
    assert summary.warnings == [] and model.seen[0][0] == (30, 46)  # 0.76 x (40, 60), rounded
    np.testing.assert_allclose(read_map(tmp_path / "out" / "disparity" / f"{entries[0].id}.exr", "disparity"), 250.0, rtol=1e-5)


def test_a_batch_that_would_not_fit_is_refused_before_any_frame_with_a_scale_that_does(tmp_path):
    entries = frames_with_hint(tmp_path / "data", [(1200, 1920)], disparity=10.0)
    limit = estimate_peak_mib("guided", 600, 960) + 1  # scale 0.5 fits, 1 does not
    model = HintModel(preset="guided")
    with pytest.raises(InputError, match=r"--scale: one batch of 1 1200x1920 frame\(s\) at scale 1 needs about") as caught:
        run(entries, tmp_path / "out", model, memory_limit_mib=limit)
    suggested = float(str(caught.value).rsplit("--scale ", 1)[1].split()[0])
    assert 0.5 <= suggested < 1
    assert estimate_peak_mib("guided", *scaled_size(1200, 1920, suggested)) <= limit
    assert model.seen == [] and not list((tmp_path / "out").rglob("*.exr"))
    summary = run(entries, tmp_path / "out", model, memory_limit_mib=limit, scale=ScaleRequest(None))
    assert summary.written == 1 and summary.scales == {"1200x1920": suggested}


def test_scale_1_records_nothing_so_outputs_made_before_scaling_existed_stay_valid():
    sizes = [(40, 60)]
    assert plan_scales(ScaleRequest(), sizes, None, 1, None).record((40, 60)) == {}
    assert plan_scales(ScaleRequest(0.5), sizes, None, 1, None).record((40, 60)) == {"scale": 0.5}
    auto = plan_scales(ScaleRequest(None), sizes, None, 1, None).record((40, 60))
    assert auto == {"scale": {"auto": True, "at_most": 1.0}}
    with pytest.raises(ValueError, match="scale must be in"):
        ScaleRequest(0.0)
