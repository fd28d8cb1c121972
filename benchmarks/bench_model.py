"""Speed and peak memory of ``DepthModel.predict`` on one frame (384x1280 by default, KITTI's padded
size), against what the machine can do and, optionally, against the authors' own code.

Prints one JSON object per line: the CPU (``harness.cpu_info``: model, cores, AVX2 to AMX flags), a matrix
product probe (GFLOP/s of ``torch.mm`` on the same thread count, in fp32 and, when it is measured,
bf16), then one line per precision, each measured in its own subprocess so that its peak resident memory is its own: median
wall time of ``--runs`` calls after one warm-up, CPU seconds per call divided by the thread count (a
load-independent estimate of wall time on an idle machine), peak RSS, the network's FLOPs (counted
on one more call, after the peak is taken) and the GFLOP/s achieved, and for reduced precisions the depth deviation from
fp32 on the reference fixture. Variants timed side by side in the same process, alternating call by
call: ``--unfolded`` (the network with its batch norms, as trained) and ``--reference DIR`` (a
CPU-runnable copy of the authors' repository, never part of this one; its fp32 forward pass, with
the same weights and inputs), ``--exported FILE`` (an ONNX or TorchScript file of ``sdgdepth export``
for the frame's size, through onnxruntime or TorchScript, fp32 only). Peak RSS is taken before any variant is loaded. The CPU line also
says whether PyTorch's allocator uses transparent huge pages (``huge_pages``: on unless
``THP_MEM_ALLOC_ENABLE=0``, see ``sdgdepth_cli/runtime/heap.py``); the reference, in the same process,
shares that setting, and it gains more from it than this network does.

    python -m benchmarks.bench_model --threads 2 --runs 3 [--preset official] [--reference DIR] [--processes 5]
    python -m benchmarks.bench_model --preset guided --height 375 --width 1242 --precisions fp32 \
        --exported guided.onnx --exported guided.pt

Every line is also saved in ``bench_model.json`` under ``--results DIR`` (default: outside the checkout; the committed one is ``benchmarks/results/bench_model.json``).
"""

from __future__ import annotations

import argparse
import functools
import importlib
import importlib.machinery
import importlib.util
import json
import os
import resource
import statistics
import subprocess
import sys
import time
from argparse import Namespace
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING

from benchmarks.common.harness import add_results_option, cpu_info, seconds, write_results
from benchmarks.common.timing import load_preset, synthetic_frame
from sdgdepth_cli.runtime.heap import prefer_huge_pages

if TYPE_CHECKING:

    pass

REFERENCE_PACKAGE = "core"
REFERENCE_MODULE = "core.sdg_depth.net"
REFERENCE_ARGS = {  # the paper configuration (the repository's scripts/eval.sh and its parser defaults)
    "max_disp": 192, "guided_flag": 1, "cfnet_confidence_value": 0.4, "gsm_validhint": "conf_04",
    "gaussian_h": 2.0, "gaussian_w": 8.0, "refine_spn_r": 4, "refine_spn_resolution": 4,
    "refine_spn_conf_pixel": "sparse_valid_all", "refine_spn_offset_flag": 1, "refine_spn_offset_range": 1.0,
    "disp_to_depth_convert_flag": 1, "disp_to_depth_convert_resolution": 2, "disp_to_depth_convert_gate": 0.1,
    "disp_to_depth_convert_disp_range": 0.2, "disp_to_depth_convert_depth_range": 0.6, "expand_flag": 1,
    "hints_density": 0.05, "more_bottom": 0.0, "mixed_precision": False,
}


def matmul_probe(threads: int, size: int, bf16: bool = True, repeats: int = 3) -> dict[str, float]:
    """Best-of-``repeats`` GFLOP/s of a ``size`` x ``size`` ``torch.mm`` in fp32 and, with ``bf16``,
    in bf16: what this machine's matrix units reach on ``threads`` threads right now. Without bf16
    instructions a bf16 probe takes minutes (0.3 GFLOP/s on an AVX2-only EPYC), so ``main`` asks for
    it only when bf16 is measured."""
    import torch

    torch.set_num_threads(threads)
    result = {}
    dtypes = {"fp32": torch.float32} | ({"bf16": torch.bfloat16} if bf16 else {})
    for name, dtype in dtypes.items():
        a, b = torch.randn(size, size, dtype=dtype), torch.randn(size, size, dtype=dtype)
        torch.mm(a, b)
        best = min(seconds(lambda: torch.mm(a, b)) for _ in range(repeats))
        result[f"mm_{name}_gflops"] = round(2 * size**3 / best / 1e9, 1)
    return result


def count_flops(call: Callable[[], object]) -> int:
    """FLOPs (2 x multiply-accumulates) of ``call()``, counting the direct oneDNN convolutions of
    :mod:`sdgdepth_cli.model.layers` (plain, transposed, and those that add themselves into a
    tensor), which ``FlopCounterMode`` does not know by itself."""
    import torch
    from torch.utils.flop_counter import FlopCounterMode, conv_flop_count

    def direct(x_shape, w_shape, *args, out_shape, **kwargs) -> int:
        return conv_flop_count(x_shape, w_shape, out_shape, transposed=False)

    def transposed(x_shape, w_shape, *args, out_shape, **kwargs) -> int:
        return conv_flop_count(x_shape, w_shape, out_shape, transposed=True)

    def added_into(into_shape, x_shape, w_shape, *args, out_shape, **kwargs) -> int:
        return conv_flop_count(x_shape, w_shape, out_shape, transposed=False)

    counter = FlopCounterMode(display=False, custom_mapping={
        torch.ops.aten.mkldnn_convolution: direct,
        torch.ops.mkldnn._convolution_transpose_pointwise: transposed,
        torch.ops.mkldnn._convolution_pointwise_: added_into,
    })
    with counter:
        call()
    return counter.get_total_flops()


def import_reference(directory: Path) -> ModuleType:
    """The authors' network module from a copy of their repository at ``directory``; ``SystemExit``
    with one line when the copy is missing or does not import. Their code imports its own modules
    as ``core.*``: that package is looked up in ``directory`` alone and registered under its name,
    so the rest of the import path is neither searched for it nor changed."""
    if not (directory / REFERENCE_PACKAGE / "sdg_depth" / "net.py").is_file():
        raise SystemExit(f"bench_model: --reference {directory}: no core/sdg_depth/net.py there "
                         "(give a CPU-runnable copy of the authors' repository)")
    try:
        spec = importlib.machinery.PathFinder.find_spec(REFERENCE_PACKAGE, [str(directory)])
        package = importlib.util.module_from_spec(spec)
        sys.modules[REFERENCE_PACKAGE] = package
        spec.loader.exec_module(package)
        return importlib.import_module(REFERENCE_MODULE)
    except Exception as exc:  # whatever their code raises: one line, not a traceback
        raise SystemExit(f"bench_model: --reference {directory}: cannot import {REFERENCE_MODULE} ({_one_line(exc)})") from None


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return f"{type(exc).__name__}: {text.splitlines()[0][:200]}" if text else type(exc).__name__


def load_reference(directory: Path, state: dict) -> Callable:
    """The authors' network (see :func:`import_reference`) in eval mode with ``state`` loaded:
    ``f(left, right, hint, focal_baseline) -> depth (B, H, W)``; ``SystemExit`` with one line
    when it cannot be built."""
    import torch

    module = import_reference(directory)
    try:
        network = module.SDGDepth(REFERENCE_ARGS["max_disp"], use_concat_volume=True, args=Namespace(**REFERENCE_ARGS))
        network.load_state_dict(state, strict=True)
    except Exception as exc:
        raise SystemExit(f"bench_model: --reference {directory}: cannot build the authors' network ({_one_line(exc)})") from None
    network.eval()

    @torch.no_grad()
    def run(left, right, hint, focal_baseline):
        return network(left, right, sparse=hint, sparse_mask=(hint > 0).int(), conversion_rate=focal_baseline)[0][-1]

    return run


def _fixture_deviation(model, precision: str) -> dict[str, float]:
    """Depth deviation of ``precision`` from fp32 on the fixture's first case."""
    import numpy as np
    import torch

    from benchmarks.common.reference import REFERENCE_DIR

    case = np.load(REFERENCE_DIR / "case0_inputs.npz")
    image = lambda a: torch.from_numpy(a).permute(2, 0, 1)[None].float()  # noqa: E731
    args = (image(case["left"]), image(case["right"]), torch.from_numpy(case["hint_disparity"])[None, None],
            float(case["conversion_rate"]))
    full = model.predict(*args)["depth"]
    diff = (model.predict(*args, precision=precision)["depth"] - full).abs()
    return {"fixture_depth_max_abs_m": diff.max().item(), "fixture_depth_mean_abs_m": diff.mean().item(),
            "fixture_depth_rel_mean": (diff / full.clamp(min=1e-3)).mean().item()}


def measure(options: Namespace) -> dict[str, object]:
    """One precision in this process: timings of ours and of the requested variants, side by side."""
    import torch

    torch.set_num_threads(options.threads)
    model = load_preset(options.preset, inference_only=not options.unfolded)
    left, right, hint, fb = synthetic_frame(options.height, options.width)
    ours = lambda: model.predict(left, right, hint, fb, precision=options.child)  # noqa: E731
    ours()  # warm-up
    variants: dict[str, Callable[[], object]] = {"ours": ours}
    walls: dict[str, list[float]] = {"ours": []}
    cpus: dict[str, list[float]] = {"ours": []}
    for _ in range(options.runs):
        _timed(ours, options.threads, walls["ours"], cpus["ours"])
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6
    flops = count_flops(ours)  # after the peak: the counter's bookkeeping is not the network's memory
    if options.unfolded:  # the bare networks on the same (already padded) frame, same precision
        for name, network in (("unfolded", model.network.eval()), ("folded", model.inference_network)):
            variants[name] = functools.partial(_forward, network, (left, right, hint, torch.tensor([fb])), options.child)
    if options.reference:
        from benchmarks.common.reference import authors_state_dict

        reference = load_reference(Path(options.reference), authors_state_dict())
        variants["reference"] = lambda: reference(left, right, hint, torch.tensor([fb]))
    exported_files = (options.exported or []) if options.child == "fp32" else []  # an exported file runs in fp32
    for path in exported_files:
        from sdgdepth_cli.methods.exported import ExportedModel

        exported = ExportedModel(Path(path))
        variants[f"exported_{exported.engine}"] = functools.partial(exported.predict, left, right, hint, fb)
    if len(variants) > 1:  # alternate call by call so that load changes hit every variant alike
        walls, cpus = {k: [] for k in variants}, {k: [] for k in variants}
        for name in variants:
            variants[name]()  # warm-up
        for _ in range(options.runs):
            for name, call in variants.items():
                _timed(call, options.threads, walls[name], cpus[name])
    wall = {k: statistics.median(v) for k, v in walls.items()}
    cpu = {k: statistics.median(v) for k, v in cpus.items()}
    result: dict[str, object] = {
        "preset": options.preset, "precision": options.child, "size": [options.height, options.width],
        "threads": options.threads, "median_s": round(wall["ours"], 3), "cpu_per_thread_s": round(cpu["ours"], 3),
        "peak_rss_gb": round(peak, 3), "gflop": round(flops / 1e9, 1),
        "achieved_gflops": round(flops / wall["ours"] / 1e9, 1),
        "achieved_gflops_cpu": round(flops / cpu["ours"] / 1e9, 1),
    }
    for name in variants:
        if name != "ours":
            result[f"{name}_median_s"] = round(wall[name], 3)
            result[f"{name}_cpu_per_thread_s"] = round(cpu[name], 3)
    if "reference" in variants:
        result["speedup_vs_reference"] = round(wall["reference"] / wall["ours"], 3)
        result["speedup_vs_reference_cpu"] = round(cpu["reference"] / cpu["ours"], 3)
    for name in variants:
        if name.startswith("exported_"):
            result[f"{name}_vs_ours"] = round(wall[name] / wall["ours"], 3)
    if options.unfolded:
        result["fold_speedup"] = round(wall["unfolded"] / wall["folded"], 3)
        result["fold_speedup_cpu"] = round(cpu["unfolded"] / cpu["folded"], 3)
    if options.child != "fp32" and options.preset == "official":
        result |= _fixture_deviation(model, options.child)
    return result


def _forward(network, inputs: tuple, precision: str) -> None:
    import torch

    dtype = {"bf16": torch.bfloat16, "fp16": torch.float16}.get(precision)
    with torch.no_grad(), torch.autocast("cpu", dtype=dtype, enabled=dtype is not None):
        network(*inputs)


def _timed(call: Callable[[], object], threads: int, walls: list[float], cpus: list[float]) -> None:
    wall, cpu = time.perf_counter(), time.process_time()
    call()
    walls.append(time.perf_counter() - wall)
    cpus.append((time.process_time() - cpu) / threads)


def _child(forwarded: list[str], precision: str) -> dict[str, object]:
    """One precision measured in a fresh process (its peak RSS is its own)."""
    done = subprocess.run([sys.executable, "-m", "benchmarks.bench_model", *forwarded, "--child", precision],
                          capture_output=True, text=True)
    if done.returncode:
        raise SystemExit(done.stderr.strip().splitlines()[-1] if done.stderr.strip() else f"{precision} failed")
    return json.loads(done.stdout.strip().splitlines()[-1])


def merge_processes(results: list[dict[str, object]]) -> dict[str, object]:
    """One line from the same measurement in several processes: the median of every number, and
    each process's peak RSS (it varies from process to process with the heap's fragmentation).

    >>> merge_processes([{"precision": "fp32", "peak_rss_gb": 1.4}, {"precision": "fp32", "peak_rss_gb": 1.6},
    ...                  {"precision": "fp32", "peak_rss_gb": 1.5}])
    {'precision': 'fp32', 'peak_rss_gb': 1.5, 'processes': 3, 'peak_rss_gb_each': [1.4, 1.6, 1.5]}
    """
    if len(results) == 1:
        return results[0]
    merged = {key: statistics.median(r[key] for r in results) if isinstance(value, (int, float)) else value
              for key, value in results[0].items()}
    return merged | {"processes": len(results), "peak_rss_gb_each": [r["peak_rss_gb"] for r in results]}


def main(argv: list[str] | None = None) -> None:
    prefer_huge_pages()  # the allocator setting of the sdgdepth command, before any tensor
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--preset", default="official", choices=("official", "lite", "guided"),
                        help="official: the fixture's stand-in weights; lite, guided: the bundled weights")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--height", type=int, default=384)
    parser.add_argument("--width", type=int, default=1280)
    parser.add_argument("--precisions", default="fp32,bf16")
    parser.add_argument("--probe-size", type=int, default=2048, help="matrix side of the torch.mm probe")
    parser.add_argument("--processes", type=int, default=1,
                        help="measure each precision in this many fresh processes; print medians and each peak")
    parser.add_argument("--unfolded", action="store_true", help="also time the network with its batch norms")
    parser.add_argument("--reference", metavar="DIR", help="a CPU-runnable copy of the authors' repository")
    parser.add_argument("--exported", metavar="FILE", action="append",
                        help="a file of `sdgdepth export` for --height x --width, timed beside PyTorch in fp32 "
                             "(repeat for several)")
    add_results_option(parser)
    parser.add_argument("--child", help=argparse.SUPPRESS)
    options = parser.parse_args(argv)
    if options.processes < 1:
        parser.error(f"--processes must be at least 1, got {options.processes}")
    if options.reference and options.preset != "official":
        parser.error("--reference needs --preset official (the authors' architecture)")
    if options.unfolded and (options.height % 128 or options.width % 128):
        parser.error("--unfolded times the bare network: --height and --width must be multiples of 128")
    if options.child:
        print(json.dumps(measure(options)))
        return
    if options.reference:
        import_reference(Path(options.reference))  # fail in one line before anything is timed
    precisions = tuple(options.precisions.split(","))
    machine = {"huge_pages": os.environ.get("THP_MEM_ALLOC_ENABLE") == "1", "load_average": os.getloadavg()[0]}
    print(json.dumps({**cpu_info(), **machine}))
    probe = matmul_probe(options.threads, options.probe_size, bf16="bf16" in precisions)
    print(json.dumps({"threads": options.threads, **probe}))
    forwarded = argv if argv is not None else sys.argv[1:]
    measured = {}
    for precision in precisions:
        measured[precision] = merge_processes([_child(forwarded, precision) for _ in range(options.processes)])
        print(json.dumps(measured[precision]))
    after = {"load_average_after": os.getloadavg()[0]}
    print(json.dumps(after))
    write_results("bench_model", {**machine, "probe": probe, "precisions": measured, **after}, forwarded,
                  options.results, threads=options.threads)


if __name__ == "__main__":
    main()
