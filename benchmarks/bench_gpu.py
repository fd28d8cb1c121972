"""One-GPU check of the network in under 8 minutes: parity, speed, memory, and the CLI on CUDA.

Checks, in order, each one JSON line in ``--out`` (and a short line on stdout):

- ``env``: torch, CUDA, the GPU and the fp32 convolution/matmul precision flags in force;
- ``parity/caseN``: ``predict`` in fp32 on the device against the reference fixture
  (``tests/model/reference/``, the authors' forward pass on the CPU) and against our own CPU result:
  at least 99.9 % of pixels within 1e-3 of the fixture in every output;
- ``speed/<precision>``: frames per second of ``predict`` at 384x1280 in fp32, bf16 and fp16 (warm-up
  first, ``torch.cuda.synchronize`` around the timed calls), peak GPU memory
  (``torch.cuda.max_memory_allocated``); ok when every output is finite; skipped (``ok`` null) on a
  CPU without kernels for that precision, where it would take minutes;
- ``infer_cli``: ``sdgdepth infer`` on the prepared ``sample_data/`` frames with ``--device``;
- ``train_cli``: a 2-step ``sdgdepth train`` on the device, reloaded afterwards;
- ``summary``: every check's verdict.

Exit status 0: every check passed; 1: a check failed; 2: no CUDA device. ``--device cpu --tiny``
runs every check on the CPU at small sizes, to test this script where there is no GPU.

    python -m benchmarks.bench_gpu --out gpu_results.jsonl
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from benchmarks.common.reference import REFERENCE_DIR, authors_state_dict
from benchmarks.common.timing import synthetic_frame
from sdgdepth_cli.model import DepthModel, load_model
from sdgdepth_cli.runtime.heap import prefer_huge_pages
from sdgdepth_cli.runtime.precision import has_native_kernels

ROOT = Path(__file__).resolve().parents[1]

PARITY_OUTPUTS = {"depth": "depth", "disparity": "disparity_s2", "disparity_s3": "disparity_s3",
                  "disparity_s4": "disparity_s4", "hint": "propagated_hint", "confidence": "propagated_confidence"}
PRECISIONS = ("fp32", "bf16", "fp16")
SAMPLE = ROOT / "sample_data" / "kitti"


class Results:
    """Appends one JSON object per check to a file and echoes a one-line verdict."""

    def __init__(self, path: Path) -> None:
        self.path = path
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text("")
        self.records: list[dict] = []

    def emit(self, record: dict) -> None:
        record = _json_safe(record)
        self.records.append(record)
        with self.path.open("a", encoding="utf-8") as handle:
            handle.write(json.dumps(record, allow_nan=False) + "\n")
        verdict = {True: "PASS", False: "FAIL", None: "info"}[record.get("ok")]
        print(f"[{verdict}] {record['check']}: " + ", ".join(
            f"{k}={v}" for k, v in record.items() if k not in ("check", "ok") and not isinstance(v, (dict, list))))


def _json_safe(value):
    """Non-finite floats as strings ("nan", "inf"): JSON has no such numbers."""
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    return value


def agreement(ours: np.ndarray, theirs: np.ndarray, tol: float = 1e-3) -> dict[str, float]:
    """Share of pixels within ``tol``, largest difference, non-finite count (arrays of one shape)."""
    diff = np.abs(ours.astype(np.float64) - theirs.astype(np.float64))
    finite = np.isfinite(diff)
    return {"within_pct": round(100 * float(np.mean(finite & (diff <= tol))), 4),
            "max_abs": float(diff[finite].max()) if finite.any() else float("nan"), "nonfinite": int((~finite).sum())}


def _case(index: int) -> tuple[tuple, dict[str, np.ndarray]]:
    inputs = np.load(REFERENCE_DIR / f"case{index}_inputs.npz")
    image = lambda a: torch.from_numpy(np.ascontiguousarray(a)).permute(2, 0, 1)[None].float()  # noqa: E731
    args = (image(inputs["left"]), image(inputs["right"]), torch.from_numpy(inputs["hint_disparity"])[None, None],
            float(inputs["conversion_rate"]))
    return args, dict(np.load(REFERENCE_DIR / f"case{index}_eval_outputs.npz"))


def check_env(results: Results, device: torch.device) -> bool:
    """Record the software and the device; False when the device is CUDA and there is none."""
    record = {"check": "env", "torch": torch.__version__, "cuda_build": torch.version.cuda,
              "cuda_available": torch.cuda.is_available(), "device": str(device)}
    if device.type == "cuda" and torch.cuda.is_available():
        props = torch.cuda.get_device_properties(device)
        record |= {"gpu": props.name, "capability": f"{props.major}.{props.minor}",
                   "gpu_memory_gib": round(props.total_memory / 2**30, 1), "cudnn": torch.backends.cudnn.version(),
                   "cudnn_allow_tf32": torch.backends.cudnn.allow_tf32,
                   "matmul_allow_tf32": torch.backends.cuda.matmul.allow_tf32}
    available = device.type != "cuda" or torch.cuda.is_available()
    record["ok"] = available
    if not available:
        record["error"] = "no CUDA device"
    results.emit(record)
    return available


def check_parity(results: Results, model: DepthModel, cpu_model: DepthModel | None, cases: tuple[int, ...]) -> None:
    """fp32 ``predict`` on the device against the fixture and, off the CPU, against our CPU result."""
    for index in cases:
        args, expected = _case(index)
        ours = {k: v[0].cpu().numpy() for k, v in model.predict(*args).items()}
        record: dict = {"check": f"parity/case{index}", "size": list(ours["depth"].shape)}
        record["vs_fixture"] = {key: agreement(ours[key], expected[name]) for key, name in PARITY_OUTPUTS.items()}
        if cpu_model is not None:
            cpu = {k: v[0].numpy() for k, v in cpu_model.predict(*args).items()}
            record["vs_cpu"] = {key: agreement(ours[key], cpu[key]) for key in PARITY_OUTPUTS}
        record["ok"] = all(a["within_pct"] >= 99.9 for a in record["vs_fixture"].values())
        results.emit(record)


def _synchronize(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def check_speed(results: Results, model: DepthModel, size: tuple[int, int], warmup: int, runs: int) -> None:
    """Frames per second and peak device memory of ``predict`` per precision on one synthetic frame."""
    device = model.device
    left, right, hint, focal_baseline = synthetic_frame(*size)
    left, right, hint = left.to(device), right.to(device), hint.to(device)
    for precision in PRECISIONS:
        record: dict = {"check": f"speed/{precision}", "size": list(size), "runs": runs}
        if not has_native_kernels(device.type, precision):
            results.emit(record | {"ok": None, "skipped": f"no {precision} kernels on this {device.type}"})
            continue
        try:
            call: Callable[[], dict] = lambda: model.predict(left, right, hint, focal_baseline, precision=precision)  # noqa: E731
            for _ in range(warmup):
                call()
            if device.type == "cuda":
                torch.cuda.reset_peak_memory_stats(device)
            _synchronize(device)
            start = time.perf_counter()
            for _ in range(runs):
                out = call()
            _synchronize(device)
            seconds = (time.perf_counter() - start) / runs
            nonfinite = int(sum((~torch.isfinite(v)).sum().item() for v in out.values()))
            record |= {"fps": round(1 / seconds, 2), "ms_per_frame": round(1000 * seconds, 1), "nonfinite": nonfinite,
                       "ok": nonfinite == 0}
            if device.type == "cuda":
                record["peak_memory_gib"] = round(torch.cuda.max_memory_allocated(device) / 2**30, 2)
        except Exception as exc:  # a failing precision is a result, not the end of the run
            record |= {"ok": False, "error": f"{type(exc).__name__}: {exc}"[:400]}
        results.emit(record)


def _cli(args: list[str], timeout: float) -> tuple[int | None, str, str]:
    """Run ``python -m sdgdepth_cli ARGS``; (exit status or None on timeout, stdout, stderr)."""
    try:
        done = subprocess.run([sys.executable, "-m", "sdgdepth_cli", *args], cwd=ROOT, capture_output=True,
                              text=True, timeout=timeout)
    except subprocess.TimeoutExpired as exc:
        return None, exc.stdout or "", f"timed out after {timeout:.0f} s"
    return done.returncode, done.stdout, done.stderr


def _last_json(text: str) -> dict:
    lines = [line for line in text.strip().splitlines() if line.startswith("{")]
    return json.loads(lines[-1]) if lines else {}


def _failure(record: dict, rc: int | None, stderr: str) -> dict:
    return record | {"ok": False, "rc": rc, "stderr_tail": stderr.strip()[-600:]}


def check_infer(results: Results, work: Path, device: str, timeout: float) -> Path | None:
    """``prepare`` the sample frames, then ``infer`` them on ``device``; returns the manifest."""
    prepared = work / "prepared"
    rc, _, err = _cli(["prepare", str(SAMPLE), "--layout", "kitti-completion", "--split", "train",
                       "--out", str(prepared), "--json"], timeout)
    if rc != 0:
        results.emit(_failure({"check": "infer_cli", "step": "prepare"}, rc, err))
        return None
    manifest = prepared / "manifest.jsonl"
    start = time.perf_counter()
    rc, out, err = _cli(["infer", str(manifest), "--out", str(work / "depth"), "--device", device, "--json"], timeout)
    summary = _last_json(out)
    record = {"check": "infer_cli", "seconds": round(time.perf_counter() - start, 1), "device": summary.get("device"),
              "written": summary.get("written")}
    results.emit(record | {"ok": True} if rc == 0 and summary.get("written") == 3 else _failure(record, rc, err))
    return manifest


def check_train(results: Results, manifest: Path, work: Path, device: str, preset: str, crop: str,
                timeout: float) -> None:
    """Two training steps (3 frames, batches of 2) on ``device``; the saved model must reload."""
    out_dir = work / "train"
    rc, out, err = _cli(["train", "--data", str(manifest), "--out", str(out_dir), "--preset", preset, "--epochs", "1",
                         "--batch-size", "2", "--crop", crop, "--milestones", "1", "--device", device, "--json"], timeout)
    summary = _last_json(out)
    record = {"check": "train_cli", "preset": preset, "crop": crop, "steps": summary.get("steps")}
    if rc != 0 or summary.get("steps") != 2:
        results.emit(_failure(record, rc, err))
        return
    reloaded = load_model(out_dir / "model.pt", device=device)
    results.emit(record | {"ok": reloaded.preset == preset})


def main(argv: list[str] | None = None) -> int:
    prefer_huge_pages()  # the allocator setting of the sdgdepth command, before any tensor
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, required=True, help="JSON lines file to write")
    parser.add_argument("--device", default="cuda", help="cuda, cuda:N or cpu (cpu: to test this script)")
    parser.add_argument("--tiny", action="store_true", help="small sizes and few calls (minutes on a CPU)")
    parser.add_argument("--runs", type=int, default=None, help="timed calls per precision (default 20; tiny: 1)")
    options = parser.parse_args(argv)
    results = Results(options.out)
    device = torch.device("cuda:0" if options.device == "cuda" else options.device)
    start = time.perf_counter()
    if not check_env(results, device):
        results.emit({"check": "summary", "ok": False, "failed": ["env"]})
        return 2
    if device.type == "cuda":
        torch.backends.cudnn.benchmark = True
    tiny = options.tiny
    model = load_model(authors_state_dict(), preset="official", device=device)
    cpu_model = None if device.type == "cpu" else load_model(authors_state_dict(), preset="official", device="cpu")
    check_parity(results, model, cpu_model, (0,) if tiny else (0, 1))
    del cpu_model
    check_speed(results, model, (128, 256) if tiny else (384, 1280), 1 if tiny else 3,
                options.runs or (1 if tiny else 20))
    del model
    with tempfile.TemporaryDirectory(prefix="bench_gpu_") as scratch:
        work = Path(scratch)
        manifest = check_infer(results, work, options.device, 300)
        if manifest is not None:
            check_train(results, manifest, work, options.device, "lite" if tiny else "official",
                        "128x256" if tiny else "256x512", 300)
    failed = [r["check"] for r in results.records if r.get("ok") is False]
    results.emit({"check": "summary", "ok": not failed, "failed": failed, "device": str(device), "tiny": tiny,
                  "seconds": round(time.perf_counter() - start, 1)})
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
