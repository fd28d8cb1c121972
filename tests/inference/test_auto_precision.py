"""``--precision auto``: bf16 only where it is faster and within 1 % of fp32's depth; a rerun keeps it."""

from __future__ import annotations

import json
import math

import pytest
import torch

from sdgdepth_cli.inference import OutputSpec, auto_precision, runner
from sdgdepth_cli.io.manifest import read_manifest
from sdgdepth_cli.io.provenance import Records
from tests.fixtures.frames import write_ramp_frames
from tests.fixtures.standin import Said, StandInModel, run_with


class DriftingModel(StandInModel):
    """The stand-in whose bf16 depth is ``drift`` (relative) off its fp32 depth; records each call's precision."""

    def __init__(self, drift: float = 0.0, bf16_fails: bool = False) -> None:
        super().__init__()
        self.drift, self.bf16_fails, self.calls = drift, bf16_fails, []

    def predict(self, left, right, hint_disparity, focal_baseline, precision="fp32"):
        self.calls.append(precision)
        if precision == "bf16" and self.bf16_fails:
            raise RuntimeError("bf16 is not supported on this device")
        out = super().predict(left, right, hint_disparity, focal_baseline, precision)
        if precision == "bf16":
            out["depth"] = out["depth"] * (1 + self.drift)
        return out


@pytest.fixture(autouse=True)
def _bf16_kernels(monkeypatch):
    """Every test here runs as on a CPU with bf16 kernels, whatever this one has."""
    monkeypatch.setattr(auto_precision, "has_native_kernels", lambda device_type, precision: True)


def _timings(monkeypatch, **seconds):
    """Make each candidate's warm forward pass take ``seconds[precision]``."""
    real = auto_precision.timed_predict

    def timed(model, inputs, precision):
        return seconds[precision], real(model, inputs, precision)[1]

    monkeypatch.setattr(auto_precision, "timed_predict", timed)


def _inputs():
    left = torch.rand(1, 3, 16, 24) * 255
    return left, left, torch.zeros(1, 1, 16, 24), torch.tensor([100.0])


@pytest.mark.parametrize("seconds, drift, expected", [
    ({"fp32": 2.0, "bf16": 1.0}, 0.005, "bf16"),  # faster and close
    ({"fp32": 2.0, "bf16": 1.0}, 0.02, "fp32"),  # faster but 2 % off
    ({"fp32": 1.0, "bf16": 1.5}, 0.0, "fp32"),  # as close, slower (a CPU without bf16 arithmetic)
])
def test_bf16_only_where_faster_and_within_one_percent(monkeypatch, seconds, drift, expected):
    _timings(monkeypatch, **seconds)
    model = DriftingModel(drift)
    choice, outputs = auto_precision.choose_precision(model, _inputs())
    assert choice.precision == expected and choice.seconds == seconds
    assert choice.drift == pytest.approx(drift, rel=1e-4, abs=1e-6)
    fp32 = model.predict(*_inputs()[:3], torch.tensor([100.0]))["depth"]
    assert torch.allclose(outputs["depth"], fp32 * (1 + drift if expected == "bf16" else 1))


def test_a_cpu_without_bf16_kernels_keeps_fp32_without_trying_bf16(monkeypatch):
    monkeypatch.setattr(auto_precision, "has_native_kernels", lambda device_type, precision: precision != "bf16")
    model = DriftingModel()
    choice, _ = auto_precision.choose_precision(model, _inputs())
    assert choice.precision == "fp32" and choice.seconds["bf16"] == math.inf and "bf16" not in model.calls
    assert "no usable bf16" in choice.describe()


def test_a_device_without_bf16_keeps_fp32():
    choice, _ = auto_precision.choose_precision(DriftingModel(bf16_fails=True), _inputs())
    assert choice.precision == "fp32" and choice.seconds["bf16"] == math.inf


def test_each_candidate_is_timed_warm():
    model = DriftingModel()
    seconds, _ = auto_precision.timed_predict(model, _inputs(), "bf16")
    assert model.calls == ["bf16", "bf16"] and seconds > 0


def test_non_finite_bf16_depth_is_infinitely_far():
    reference = torch.tensor([1.0, 2.0, 0.0])
    assert auto_precision.depth_drift(reference, torch.tensor([1.01, 2.0, 5.0])) == pytest.approx(0.005)
    assert auto_precision.depth_drift(reference, torch.tensor([float("nan"), 2.0, 0.0])) == math.inf


def _made_with_precision(out, entries):
    records = Records(out, "infer")
    return {json.loads(records.path(e.id).read_text())["made_from"]["precision"] for e in entries}


def test_a_run_records_what_auto_chose_and_a_rerun_keeps_it(tmp_path, monkeypatch):
    entries = read_manifest(write_ramp_frames(tmp_path / "data", [(32, 48)] * 3))
    out = tmp_path / "out"
    _timings(monkeypatch, fp32=2.0, bf16=1.0)
    model = DriftingModel(0.001)
    summary = run_with(model, entries, OutputSpec(out), precision="auto")
    assert summary.written == 3 and summary.precision == "bf16" and "auto: bf16 1 s vs fp32 2 s" in summary.precision_choice
    assert model.calls == ["fp32", "fp32", "bf16", "bf16", "bf16", "bf16"]  # measured on the first batch only
    assert _made_with_precision(out, entries) == {"bf16"}

    (out / f"{entries[1].id}.png").unlink()
    _timings(monkeypatch, fp32=1.0, bf16=2.0)  # would choose fp32 now: the finished frames decide
    model = DriftingModel(0.001)
    again = run_with(model, entries, OutputSpec(out), precision="auto")
    assert (again.written, again.skipped, again.precision) == (1, 2, "bf16") and model.calls == ["bf16"]
    assert "finished frames" in again.precision_choice and _made_with_precision(out, entries) == {"bf16"}
    assert run_with(DriftingModel(), entries, OutputSpec(out), precision="fp32").skipped == 0


def test_a_precision_asked_for_on_a_cpu_without_its_kernels_is_warned_once(tmp_path, monkeypatch):
    monkeypatch.setattr(runner, "has_native_kernels", lambda device_type, precision: precision != "bf16")
    entries = read_manifest(write_ramp_frames(tmp_path / "data", [(32, 48)] * 3))
    said = Said()
    summary = run_with(DriftingModel(), entries, OutputSpec(tmp_path / "out"), said, precision="bf16")
    assert summary.written == 3 and said.warnings == summary.warnings and len(said.warnings) == 1
    assert said.warnings[0].startswith("bf16 has no native kernels on this CPU") and "--precision fp32 or auto" in said.warnings[0]
    fp32 = run_with(DriftingModel(), entries, OutputSpec(tmp_path / "fp32"), said, precision="fp32")
    assert fp32.written == 3 and fp32.warnings == [] and len(said.warnings) == 1
