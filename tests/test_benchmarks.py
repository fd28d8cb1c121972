"""The benchmark scripts run, report what they promise, and fail clearly on bad options."""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from sdgdepth_cli.baselines import METHODS
from sdgdepth_cli.model import get_preset
from sdgdepth_cli.model.layers import Conv3d, ConvTranspose3d
from sdgdepth_cli.precision import has_native_kernels

ROOT = Path(__file__).resolve().parents[1]
BENCH_MODEL = ROOT / "benchmarks" / "bench_model.py"
BENCH_CONV3D = ROOT / "benchmarks" / "bench_conv3d_paths.py"
BENCH_GPU = ROOT / "benchmarks" / "bench_gpu.py"
BENCH_LITE = ROOT / "benchmarks" / "bench_lite.py"


def _script(path: Path):
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _run(*args: str, timeout: float = 900, unset: tuple[str, ...] = ()) -> subprocess.CompletedProcess:
    env = {key: value for key, value in os.environ.items() if key not in unset} | {"OMP_NUM_THREADS": "1"}
    return subprocess.run([sys.executable, *args], cwd=ROOT, capture_output=True, text=True, timeout=timeout, env=env)


def _lines(text: str) -> list[dict]:
    return [json.loads(line) for line in text.splitlines() if line.startswith("{")]


def test_flop_count_includes_the_direct_onednn_convolutions():
    conv = Conv3d(4, 8, 3, 1, 1, bias=False)
    x = torch.randn(1, 4, 4, 6, 10)
    with torch.no_grad():
        flops = _script(BENCH_MODEL).count_flops(lambda: conv(x))
    assert flops == 2 * (8 * 4 * 6 * 10) * 4 * 27


def test_flop_count_includes_onednn_transposed_convolutions_and_those_added_into_a_volume():
    count_flops = _script(BENCH_MODEL).count_flops
    x = torch.randn(1, 4, 3, 5, 6).contiguous(memory_format=torch.channels_last_3d)
    deconv = ConvTranspose3d(4, 8, 3, stride=2, padding=1, output_padding=1, bias=False).eval()
    shortcut = Conv3d(4, 4, 1, 1, 0, bias=True).eval()
    with torch.no_grad():
        assert count_flops(lambda: deconv(x)) == 2 * (4 * 8 * 27) * (3 * 5 * 6)  # every input cell meets the whole kernel
        assert count_flops(lambda: shortcut.add_into(x.clone(), x, relu=True)) == 2 * (4 * 4) * (3 * 5 * 6)


def test_overrides_reach_nested_configs_and_unknown_fields_are_refused():
    with_overrides = _script(BENCH_LITE).with_overrides
    guided = get_preset("guided")
    config = with_overrides(guided, ["prior.photometric_scale=7.5", "num_groups=8", "encoder_channels=8,16,24,32,48"])
    assert config.prior.photometric_scale == 7.5 and guided.prior.photometric_scale != 7.5
    assert config.prior.radius == guided.prior.radius and config.num_groups == 8
    assert config.encoder_channels == (8, 16, 24, 32, 48)
    for bad in ("prior.no_such_field=1", "no_such_field=1"):
        with pytest.raises(ValueError, match="unknown config field"):
            with_overrides(guided, [bad])
    with pytest.raises(ValueError, match="unknown config field"):
        with_overrides(get_preset("official"), ["prior.radius=3"])  # official has no prior


def test_cpu_info_names_the_model_and_the_flags():
    info = _script(BENCH_MODEL).cpu_info()
    assert isinstance(info["cpu"], str) and info["cpu"]
    if Path("/proc/cpuinfo").is_file():
        assert {"AVX-512 F", "AVX512_BF16", "AMX"} <= set(info)


def test_reference_option_fails_in_one_line(tmp_path):
    missing = _run(str(BENCH_MODEL), "--reference", str(tmp_path / "nowhere"))
    assert missing.returncode != 0
    assert missing.stderr.strip().count("\n") == 0 and "no core/sdg_depth/net.py" in missing.stderr
    broken = tmp_path / "copy" / "core" / "sdg_depth"
    broken.mkdir(parents=True)
    (broken / "net.py").write_text("import a_module_that_is_not_there\n")
    failed = _run(str(BENCH_MODEL), "--reference", str(tmp_path / "copy"))
    assert failed.returncode != 0
    assert failed.stderr.strip().count("\n") == 0 and "cannot import core.sdg_depth.net" in failed.stderr


@pytest.mark.slow
def test_bench_model_reports_the_machine_and_the_network(tmp_path):
    done = _run(str(BENCH_MODEL), "--preset", "lite", "--height", "128", "--width", "256", "--runs", "1",
                "--threads", "1", "--precisions", "fp32", "--probe-size", "256", "--unfolded", "--processes", "2",
                unset=("THP_MEM_ALLOC_ENABLE",))
    assert done.returncode == 0, done.stderr
    cpu, probe, fp32, _ = _lines(done.stdout)
    assert {"cpu", "AVX-512 F", "AVX512_BF16", "AMX"} <= set(cpu)
    assert cpu["huge_pages"] is True  # the package's default, which the probe and the measured children share
    assert probe["mm_fp32_gflops"] > 0 and "mm_bf16_gflops" not in probe  # probed only when bf16 is measured
    assert fp32["precision"] == "fp32" and fp32["size"] == [128, 256]
    assert fp32["gflop"] > 0 and fp32["achieved_gflops"] > 0 and 0 < fp32["peak_rss_gb"] < 4
    assert fp32["fold_speedup"] > 0 and fp32["unfolded_median_s"] > 0
    assert fp32["processes"] == 2 and len(fp32["peak_rss_gb_each"]) == 2


def test_bench_conv3d_paths_times_every_transposed_shape_of_a_preset():
    done = _run(str(BENCH_CONV3D), "--preset", "lite", "--height", "128", "--width", "256", "--threads", "1",
                "--repeats", "1")
    assert done.returncode == 0, done.stderr
    records = _lines(done.stdout)
    assert len(records) == 6 and {r["layer"] for r in records} == {"ConvTranspose3d"}  # three hourglasses, two each
    assert all(r["ours_ms"] > 0 and r["before_ms"] > 0 and len(r["shape"]) == 5 for r in records)


def test_bench_model_refuses_no_processes_in_one_line():
    done = _run(str(BENCH_MODEL), "--processes", "0")
    assert done.returncode == 2 and "--processes must be at least 1, got 0" in done.stderr.strip().splitlines()[-1]


def test_bench_model_takes_the_median_of_its_processes():
    merge = _script(BENCH_MODEL).merge_processes
    runs = [{"precision": "fp32", "median_s": s, "peak_rss_gb": p} for s, p in ((3.0, 1.2), (1.0, 1.6), (2.0, 1.4))]
    assert merge(runs) == {"precision": "fp32", "median_s": 2.0, "peak_rss_gb": 1.4, "processes": 3,
                           "peak_rss_gb_each": [1.2, 1.6, 1.4]}
    assert merge(runs[:1]) == runs[0]


def test_bench_gpu_without_cuda_exits_2(tmp_path):
    if torch.cuda.is_available():
        pytest.skip("a CUDA device is present")
    done = _run(str(BENCH_GPU), "--out", str(tmp_path / "r.jsonl"), "--device", "cuda")
    assert done.returncode == 2
    records = _lines((tmp_path / "r.jsonl").read_text())
    assert records[0]["check"] == "env" and records[0]["ok"] is False and records[-1]["check"] == "summary"


@pytest.mark.slow
def test_bench_gpu_runs_every_check_on_the_cpu(tmp_path):
    out = tmp_path / "r.jsonl"
    done = _run(str(BENCH_GPU), "--out", str(out), "--device", "cpu", "--tiny")
    records = _lines(out.read_text())
    checks = [r["check"] for r in records]
    assert checks == ["env", "parity/case0", "speed/fp32", "speed/bf16", "speed/fp16", "infer_cli", "train_cli",
                      "summary"], done.stdout + done.stderr
    by_name = {r["check"]: r for r in records}
    assert by_name["parity/case0"]["ok"] is True
    assert by_name["speed/fp32"]["ok"] is True and by_name["speed/fp32"]["fps"] > 0
    for precision in ("bf16", "fp16"):  # measured where this CPU has the kernels, else skipped as such
        record = by_name[f"speed/{precision}"]
        assert (record["ok"] is None and "skipped" in record) == (not has_native_kernels("cpu", precision))
    assert by_name["infer_cli"]["ok"] is True and by_name["infer_cli"]["written"] == 3
    assert by_name["train_cli"]["ok"] is True and by_name["train_cli"]["steps"] == 2
    failed = [r["check"] for r in records if r.get("ok") is False and r["check"] != "summary"]
    assert by_name["summary"]["failed"] == failed
    assert done.returncode == (1 if failed else 0)


def test_bench_volumes_builds_each_sampled_volume_both_ways_and_they_agree():
    done = _run(str(ROOT / "benchmarks" / "bench_volumes.py"), "--preset", "lite", "--height", "128", "--width", "256",
                "--threads", "1", "--repeats", "1")
    assert done.returncode == 0, done.stderr
    records = _lines(done.stdout)
    assert len(records) == 2  # the 1/4 and 1/2 refinement stages
    assert all(r["identical"] and r["inference_ms"] > 0 and r["differentiable_ms"] > 0 for r in records)
    assert [r["features"][-1] for r in records] == [64, 128]


def test_eval_synth_scores_every_classical_method_of_infer_and_the_wide_window(monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT / "benchmarks"))  # eval_synth imports its sibling bench_lite
    methods = _script(ROOT / "benchmarks" / "eval_synth.py").baseline_methods()
    assert set(methods) == {name.replace("-", "_") for name in METHODS} | {"image_guided_wide"}
    rng = np.random.default_rng(0)
    hints = np.zeros((48, 256), np.float32)
    hints[::4, ::4] = rng.uniform(5, 30, hints[::4, ::4].shape)
    left, right = (rng.integers(0, 255, (48, 256, 3), dtype=np.uint8) for _ in range(2))
    depths = {name: method(hints, left, right, 100.0) for name, method in methods.items()}
    assert all(depth.shape == hints.shape for depth in depths.values())
    assert not np.array_equal(depths["image_guided_wide"], depths["image_guided"])


def test_bench_input_checks_times_both_decoders_and_the_checks():
    done = _run(str(ROOT / "benchmarks" / "bench_input_checks.py"), "--repeats", "1", timeout=300)
    assert done.returncode == 0, done.stderr
    (result,) = _lines(done.stdout)
    assert result["frames"] == 3 and result["size"] == [375, 1242] and "cpu" in result
    for codec in ("png", "jpg"):
        assert result[f"{codec}_plain_ms"] > 0 and result[f"{codec}_strict_ms"] > 0
        assert result[f"{codec}_strict_over_plain"] == pytest.approx(result[f"{codec}_strict_ms"] / result[f"{codec}_plain_ms"], rel=0.05)
    assert result["check_frame_ms"] > 0
