"""The benchmark scripts run, report what they promise, and fail clearly on bad options."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from benchmarks import bench_model
from benchmarks.common import harness, held_out, overrides
from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.methods.classical import METHODS
from sdgdepth_cli.model import get_preset
from sdgdepth_cli.model.layers import Conv3d, ConvTranspose3d
from sdgdepth_cli.runtime.precision import has_native_kernels

ROOT = Path(__file__).resolve().parents[2]


def _run(script: str, *args: str, timeout: float = 900, unset: tuple[str, ...] = ()) -> subprocess.CompletedProcess:
    """``python -m benchmarks.<script> ARGS`` from the repository root, on one thread."""
    env = {key: value for key, value in os.environ.items() if key not in unset} | {"OMP_NUM_THREADS": "1"}
    return subprocess.run([sys.executable, "-m", f"benchmarks.{script}", *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=timeout, env=env)


def _lines(text: str) -> list[dict]:
    return [json.loads(line) for line in text.splitlines() if line.startswith("{")]


def test_flop_count_includes_the_direct_onednn_convolutions():
    conv = Conv3d(4, 8, 3, 1, 1, bias=False)
    x = torch.randn(1, 4, 4, 6, 10)
    with torch.no_grad():
        flops = bench_model.count_flops(lambda: conv(x))
    assert flops == 2 * (8 * 4 * 6 * 10) * 4 * 27


def test_flop_count_includes_onednn_transposed_convolutions_and_those_added_into_a_volume():
    count_flops = bench_model.count_flops
    x = torch.randn(1, 4, 3, 5, 6).contiguous(memory_format=torch.channels_last_3d)
    deconv = ConvTranspose3d(4, 8, 3, stride=2, padding=1, output_padding=1, bias=False).eval()
    shortcut = Conv3d(4, 4, 1, 1, 0, bias=True).eval()
    with torch.no_grad():
        assert count_flops(lambda: deconv(x)) == 2 * (4 * 8 * 27) * (3 * 5 * 6)  # every input cell meets the whole kernel
        assert count_flops(lambda: shortcut.add_into(x.clone(), x, relu=True)) == 2 * (4 * 4) * (3 * 5 * 6)


def test_overrides_reach_nested_configs_and_unknown_fields_are_refused():
    with_overrides = overrides.with_overrides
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
    info = harness.cpu_info()
    assert isinstance(info["cpu"], str) and info["cpu"] and info["logical_cpus"] >= 1
    if Path("/proc/cpuinfo").is_file():
        assert set(harness.CPU_FLAGS.values()) <= set(info)
        assert {"AVX2", "FMA", "AVX-512 F", "AVX512_BF16", "AMX"} <= set(info)


def test_results_are_written_whole_with_the_command_the_date_the_machine_the_commit_and_the_versions(tmp_path):
    path = harness.write_results("bench_x", {"median_s": 1.5}, ["--preset", "lite", "--out", "a b.json"], tmp_path,
                                 threads=2)
    assert path == tmp_path / "bench_x.json" and sorted(p.name for p in tmp_path.iterdir()) == ["bench_x.json"]
    record = json.loads(path.read_text())
    assert record["benchmark"] == "bench_x" and record["figures"] == {"median_s": 1.5} and record["threads"] == 2
    assert record["command"] == "python -m benchmarks.bench_x --preset lite --out 'a b.json'"
    assert record["cpu"] == harness.cpu_info() and record["date"].endswith("+00:00")
    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True, text=True).stdout.strip()
    assert record["commit"] in (head, head + "+changes") and len(head) == 40
    assert record["versions"]["torch"] == torch.__version__ and record["versions"]["sdgdepth"] == "0.1.0"
    harness.write_results("bench_x", {"median_s": 1.0}, [], tmp_path)  # a rerun replaces the file
    record = json.loads(path.read_text())
    assert record["command"] == "python -m benchmarks.bench_x" and record["threads"] is None
    with pytest.raises(TypeError):  # figures JSON cannot hold: nothing written, the earlier file kept
        harness.write_results("bench_x", {"median_s": object()}, [], tmp_path)
    assert json.loads(path.read_text())["figures"] == {"median_s": 1.0}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bench_x.json"]


def test_report_prints_the_table_and_writes_the_figures_or_exits_with_the_error_in_one_line(tmp_path, monkeypatch, capsys):
    import argparse

    monkeypatch.setattr(sys, "argv", ["bench_x", "--fast"])
    options = argparse.Namespace(out=tmp_path / "out.json", results=tmp_path)
    harness.report("bench_x", lambda: {"rmse": 2.0}, lambda figures: f"| rmse | {figures['rmse']} |", options)
    assert capsys.readouterr().out == "| rmse | 2.0 |\n"
    assert json.loads(options.out.read_text()) == {"rmse": 2.0}
    record = json.loads((tmp_path / "bench_x.json").read_text())
    assert record["figures"] == {"rmse": 2.0} and record["command"] == "python -m benchmarks.bench_x --fast"

    def failing() -> dict:
        raise harness.BenchmarkError("a.png: missing")

    with pytest.raises(SystemExit, match=r"^bench_x: a.png: missing$"):
        harness.report("bench_x", failing, str, argparse.Namespace(out=None, results=tmp_path / "none"))
    assert not (tmp_path / "none").exists()

    def unreadable() -> dict:
        raise InputError(tmp_path / "gt.png", "file not found")

    with pytest.raises(SystemExit, match=r"^bench_x: .*gt.png: file not found$"):
        harness.report("bench_x", unreadable, str, argparse.Namespace(out=None, results=tmp_path))


def test_alternating_medians_leave_the_warm_up_rounds_out():
    calls = []
    medians = harness.alternating_medians({"a": lambda: calls.append("a"), "b": lambda: calls.append("b")}, 2, warmup=1)
    assert calls == ["a", "b"] * 3 and set(medians) == {"a", "b"} and all(m >= 0 for m in medians.values())


@pytest.mark.slow
def test_reference_option_fails_in_one_line(tmp_path):
    missing = _run("bench_model", "--reference", str(tmp_path / "nowhere"))
    assert missing.returncode != 0
    assert missing.stderr.strip().count("\n") == 0 and "no core/sdg_depth/net.py" in missing.stderr
    broken = tmp_path / "copy" / "core" / "sdg_depth"
    broken.mkdir(parents=True)
    (broken / "net.py").write_text("import a_module_that_is_not_there\n")
    failed = _run("bench_model", "--reference", str(tmp_path / "copy"))
    assert failed.returncode != 0
    assert failed.stderr.strip().count("\n") == 0 and "cannot import core.sdg_depth.net" in failed.stderr


def test_the_reference_package_is_found_in_its_folder_alone(tmp_path):
    package = tmp_path / "copy" / "core" / "sdg_depth"
    package.mkdir(parents=True)
    (package / "submodule.py").write_text("WIDTH = 3\n")
    (package / "net.py").write_text("from core.sdg_depth.submodule import WIDTH\n")
    search_path = list(sys.path)
    try:
        net = bench_model.import_reference(tmp_path / "copy")
        assert net.WIDTH == 3 and Path(net.__file__) == package / "net.py"
    finally:
        for name in [name for name in sys.modules if name == "core" or name.startswith("core.")]:
            del sys.modules[name]
    assert sys.path == search_path


@pytest.mark.slow
def test_bench_model_reports_the_machine_and_the_network(tmp_path):
    done = _run("bench_model", "--preset", "lite", "--height", "128", "--width", "256", "--runs", "1",
                "--threads", "1", "--precisions", "fp32", "--probe-size", "256", "--unfolded", "--processes", "2",
                "--results", str(tmp_path), unset=("THP_MEM_ALLOC_ENABLE",))
    assert done.returncode == 0, done.stderr
    cpu, probe, fp32, _ = _lines(done.stdout)
    assert {"cpu", "AVX-512 F", "AVX512_BF16", "AMX"} <= set(cpu)
    assert cpu["huge_pages"] is True  # the package's default, which the probe and the measured children share
    assert probe["mm_fp32_gflops"] > 0 and "mm_bf16_gflops" not in probe  # probed only when bf16 is measured
    assert fp32["precision"] == "fp32" and fp32["size"] == [128, 256]
    assert fp32["gflop"] > 0 and fp32["achieved_gflops"] > 0 and 0 < fp32["peak_rss_gb"] < 4
    assert fp32["fold_speedup"] > 0 and fp32["unfolded_median_s"] > 0
    assert fp32["processes"] == 2 and len(fp32["peak_rss_gb_each"]) == 2
    saved = json.loads((tmp_path / "bench_model.json").read_text())
    assert saved["figures"]["precisions"] == {"fp32": fp32} and saved["figures"]["probe"] == {
        key: value for key, value in probe.items() if key != "threads"} and saved["threads"] == 1


@pytest.mark.slow
def test_bench_kernels_times_every_transposed_shape_of_a_preset(tmp_path):
    done = _run("bench_kernels", "transposed-conv3d", "--preset", "lite", "--height", "128", "--width", "256",
                "--threads", "1", "--repeats", "1", "--results", str(tmp_path))
    assert done.returncode == 0, done.stderr
    records = _lines(done.stdout)
    assert json.loads((tmp_path / "bench_kernels.json").read_text())["figures"]["calls"] == records
    assert len(records) == 6 and {r["layer"] for r in records} == {"ConvTranspose3d"}  # three hourglasses, two each
    assert all(r["ours_ms"] > 0 and r["before_ms"] > 0 and len(r["shape"]) == 5 for r in records)


def test_bench_model_refuses_no_processes_in_one_line():
    done = _run("bench_model", "--processes", "0")
    assert done.returncode == 2 and "--processes must be at least 1, got 0" in done.stderr.strip().splitlines()[-1]


def test_bench_model_takes_the_median_of_its_processes():
    merge = bench_model.merge_processes
    runs = [{"precision": "fp32", "median_s": s, "peak_rss_gb": p} for s, p in ((3.0, 1.2), (1.0, 1.6), (2.0, 1.4))]
    assert merge(runs) == {"precision": "fp32", "median_s": 2.0, "peak_rss_gb": 1.4, "processes": 3,
                           "peak_rss_gb_each": [1.2, 1.6, 1.4]}
    assert merge(runs[:1]) == runs[0]


def test_bench_gpu_without_cuda_exits_2(tmp_path):
    if torch.cuda.is_available():
        pytest.skip("a CUDA device is present")
    done = _run("bench_gpu", "--out", str(tmp_path / "r.jsonl"), "--device", "cuda")
    assert done.returncode == 2
    records = _lines((tmp_path / "r.jsonl").read_text())
    assert records[0]["check"] == "env" and records[0]["ok"] is False and records[-1]["check"] == "summary"


@pytest.mark.slow
def test_bench_gpu_runs_every_check_on_the_cpu(tmp_path):
    out = tmp_path / "r.jsonl"
    done = _run("bench_gpu", "--out", str(out), "--device", "cpu", "--tiny")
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


@pytest.mark.slow
def test_bench_kernels_builds_each_sampled_volume_both_ways_and_they_agree(tmp_path):
    done = _run("bench_kernels", "sampled-volume", "--preset", "lite", "--height", "128", "--width", "256",
                "--threads", "1", "--repeats", "1", "--results", str(tmp_path))
    assert done.returncode == 0, done.stderr
    records = _lines(done.stdout)
    assert len(records) == 2  # the 1/4 and 1/2 refinement stages
    assert all(r["identical"] and r["inference_ms"] > 0 and r["differentiable_ms"] > 0 for r in records)
    assert [r["features"][-1] for r in records] == [64, 128]
    unnamed = _run("bench_kernels", "--preset", "lite")
    assert unnamed.returncode == 1 and "name the kernel first, one of transposed-conv3d, sampled-volume" in unnamed.stderr


def test_eval_synth_scores_every_classical_method_of_infer_and_the_wide_window():
    methods = held_out.baseline_methods()
    assert set(methods) == {name.replace("-", "_") for name in METHODS} | {"image_guided_wide"}
    rng = np.random.default_rng(0)
    hints = np.zeros((48, 256), np.float32)
    hints[::4, ::4] = rng.uniform(5, 30, hints[::4, ::4].shape)
    left, right = (rng.integers(0, 255, (48, 256, 3), dtype=np.uint8) for _ in range(2))
    depths = {name: method(hints, left, right, 100.0) for name, method in methods.items()}
    assert all(depth.shape == hints.shape for depth in depths.values())
    assert not np.array_equal(depths["image_guided_wide"], depths["image_guided"])


@pytest.mark.slow
def test_bench_input_checks_times_both_decoders_and_the_checks(tmp_path):
    done = _run("bench_input_checks", "--repeats", "1", "--results", str(tmp_path), timeout=300)
    assert done.returncode == 0, done.stderr
    (result,) = _lines(done.stdout)
    assert result["frames"] == 3 and result["size"] == [375, 1242] and "cpu" in result
    for codec in ("png", "jpg"):
        assert result[f"{codec}_plain_ms"] > 0 and result[f"{codec}_strict_ms"] > 0
        assert result[f"{codec}_strict_over_plain"] == pytest.approx(result[f"{codec}_strict_ms"] / result[f"{codec}_plain_ms"], rel=0.05)
    assert result["check_frame_ms"] > 0
    saved = json.loads((tmp_path / "bench_input_checks.json").read_text())
    assert saved["command"] == f"python -m benchmarks.bench_input_checks --repeats 1 --results {tmp_path}"
    assert {**saved["cpu"], **saved["figures"]} == result


@pytest.mark.slow
def test_bench_soak_reports_memory_at_each_checkpoint_and_every_frame_written_once(tmp_path):
    done = _run("bench_soak", "--frames", "4", "--size", "64x256", "--checkpoints", "2,4", "--results", str(tmp_path))
    assert done.returncode == 0, done.stderr
    figures = json.loads((tmp_path / "bench_soak.json").read_text())["figures"]
    assert set(figures["peak_rss_mib_at"]) == {"2", "4"} and figures["peak_rss_mib_at"]["4"] > 0
    assert figures["every_frame_written_once"] and figures["depth_files"] == figures["written_by_run"] == 4
    assert 0 < figures["seconds_per_frame"]["median"] <= figures["seconds_per_frame"]["slowest"]
    bad = _run("bench_soak", "--frames", "4", "--checkpoints", "1,9")
    assert bad.returncode == 1 and "--checkpoints must lie within 2..--frames (4), got 1,9" in bad.stderr
