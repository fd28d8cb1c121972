"""Precisions: fp32 is IEEE fp32 on GPUs too (TF32 only when asked for), named in one place."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from sdgdepth_cli.model import DepthModel, SDGDepthNet
from sdgdepth_cli.runtime.precision import PRECISIONS, check_precision, fp32_arithmetic
from tests.conftest import TF32_BACKENDS, fp32_flags
from tests.fixtures.cli import run_cli
from tests.fixtures.tiny_preset import tiny_config


@pytest.mark.parametrize("precision, expected", [("fp32", "ieee"), ("tf32", "tf32"), ("bf16", "ieee")])
def test_predict_allows_tf32_only_for_tf32_and_restores_the_settings(tf32_defaults, precision, expected):
    torch.manual_seed(0)
    model = DepthModel(SDGDepthNet(tiny_config()), "tiny", torch.device("cpu"))
    seen = []
    model.inference_network.register_forward_pre_hook(lambda *_: seen.append(fp32_flags()))
    before = fp32_flags()
    frame = torch.rand(1, 3, 128, 128) * 255
    model.predict(frame, frame, torch.zeros(1, 1, 128, 128), 100.0, precision=precision)
    assert seen == [dict.fromkeys(TF32_BACKENDS, expected)]
    assert fp32_flags() == before


def test_settings_come_back_after_an_error(tf32_defaults):
    before = fp32_flags()
    with pytest.raises(RuntimeError, match="boom"), fp32_arithmetic("fp32"):
        raise RuntimeError("boom")
    assert fp32_flags() == before


def test_unknown_precisions_are_named():
    assert check_precision("tf32") == "tf32"
    with pytest.raises(ValueError, match="precision must be one of fp32, tf32, bf16, fp16, got 'fp64'"):
        check_precision("fp64")


@pytest.mark.parametrize("command", ["infer", "train"])
def test_the_commands_offer_every_precision(command):
    text = run_cli(command, "--help").output
    assert all(name in text for name in PRECISIONS) and "IEEE" in text


def test_only_infer_offers_auto_and_says_how_it_chooses():
    infer_help = " ".join(run_cli("infer", "--help").output.split())
    assert "auto: on the first batch, time fp32 and bf16" in infer_help and "within 1 %" in infer_help
    result = run_cli("train", "--data", "m.jsonl", "--out", "o", "--precision", "auto")
    assert result.exit_code == 2 and "'auto' is not one of" in result.output


def test_infer_auto_with_a_classical_method_runs_fp32(tmp_path):
    sample = Path(__file__).resolve().parents[2] / "sample_data" / "kitti"
    result = run_cli("infer", str(sample), "--layout", "kitti-completion", "--out", str(tmp_path / "o"),
                                       "--method", "lidar-nearest", "--precision", "auto", "--json")
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    assert (summary["precision"], summary["precision_choice"]) == ("fp32", None)


def test_native_kernels_follow_onednn_on_the_cpu_and_are_assumed_elsewhere(monkeypatch):
    import torch

    from sdgdepth_cli.runtime.precision import has_native_kernels

    assert has_native_kernels("cpu", "fp32") and has_native_kernels("cuda", "bf16")
    monkeypatch.setattr(torch.ops.mkldnn, "_is_mkldnn_bf16_supported", lambda: False, raising=False)
    assert not has_native_kernels("cpu", "bf16")
    monkeypatch.setattr(torch.ops.mkldnn, "_is_mkldnn_bf16_supported", lambda: True, raising=False)
    assert has_native_kernels("cpu", "bf16")
    with pytest.raises(ValueError):
        has_native_kernels("cpu", "int8")
