"""What the benchmarks share: the CPU they ran on, the timing of calls, and their figures saved
under ``benchmarks/results/`` with the command, the date and the machine that produced them, so
that a figure the documentation quotes can be traced to its run."""

from __future__ import annotations

import argparse
import json
import os
import shlex
import statistics
import sys
import time
from collections.abc import Callable
from datetime import datetime, timezone
from pathlib import Path

from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.io.atomic import write_text_atomic

RESULTS = Path(__file__).resolve().parent / "results"
"""Where :func:`write_results` writes unless told otherwise: the files the documentation cites."""
CPU_FLAGS = {"avx2": "AVX2", "fma": "FMA", "avx512f": "AVX-512 F", "avx512bw": "AVX-512 BW", "avx512vl": "AVX-512 VL",
             "avx512_vnni": "AVX512_VNNI", "avx512_bf16": "AVX512_BF16", "amx_tile": "AMX", "amx_bf16": "AMX-BF16"}
"""The ``/proc/cpuinfo`` flags that decide fp32 and bf16 speed, by the names the figures give them."""


def cpu_info() -> dict[str, object]:
    """CPU model name, logical core count and whether each of :data:`CPU_FLAGS` is there (Linux
    ``/proc/cpuinfo``)."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return {"cpu": "unknown (no /proc/cpuinfo)", "logical_cpus": os.cpu_count()}
    fields = dict(line.split(":", 1) for line in text.split("\n\n")[0].splitlines() if ":" in line)
    fields = {k.strip(): v.strip() for k, v in fields.items()}
    flags = set(fields.get("flags", "").split())
    return {"cpu": fields.get("model name", "unknown"), "logical_cpus": os.cpu_count(),
            **{name: flag in flags for flag, name in CPU_FLAGS.items()}}


def seconds(call: Callable[[], object]) -> float:
    """Wall-clock seconds of one ``call()``."""
    start = time.perf_counter()
    call()
    return time.perf_counter() - start


def alternating_medians(calls: dict[str, Callable[[], object]], repeats: int, warmup: int = 0) -> dict[str, float]:
    """Median wall-clock seconds of each of ``calls``, made in turn ``repeats`` times after
    ``warmup`` untimed rounds: a change of the machine's load then meets every call alike."""
    times: dict[str, list[float]] = {name: [] for name in calls}
    for round_ in range(warmup + repeats):
        for name, call in calls.items():
            elapsed = seconds(call)
            if round_ >= warmup:
                times[name].append(elapsed)
    return {name: statistics.median(values) for name, values in times.items()}


class BenchmarkError(Exception):
    """A step that cannot go on; its message is one line naming the file or command."""


def report(name: str, measure: Callable[[], dict], table: Callable[[dict], str], options: argparse.Namespace) -> None:
    """The end of a script that prints a Markdown table: run ``measure`` (a :class:`BenchmarkError`,
    or the package's :class:`~sdgdepth_cli.core.errors.InputError` on a bad file, ends the script with
    ``name: message``, exit status 1), print ``table`` of its figures, write
    them as JSON to ``options.out`` when given and to the results file in ``options.results``
    (:func:`write_results`)."""
    try:
        figures = measure()
    except (BenchmarkError, InputError) as exc:
        sys.exit(f"{name}: {exc}")
    print(table(figures))
    if options.out:
        options.out.write_text(json.dumps(figures, indent=2) + "\n", encoding="utf-8")
    write_results(name, figures, sys.argv[1:], options.results)


def add_results_option(parser: argparse.ArgumentParser) -> None:
    """``--results DIR``: the folder :func:`write_results` writes into (default ``benchmarks/results``)."""
    parser.add_argument("--results", type=Path, default=RESULTS, metavar="DIR",
                        help="folder of this benchmark's results file NAME.json (default: benchmarks/results)")


def write_results(name: str, figures: dict, argv: list[str], folder: Path = RESULTS,
                  threads: int | None = None) -> Path:
    """Write ``folder/<name>.json``: the benchmark's name, its command line (``python -m
    benchmarks.<name>`` and ``argv``), the UTC date, :func:`cpu_info`, the torch ``threads`` where
    they matter (else null) and ``figures``. The file appears whole or not at all
    (:func:`~sdgdepth_cli.io.atomic.write_text_atomic`), replacing the one of an earlier run; returns its path."""
    record = {"benchmark": name, "command": f"python -m benchmarks.{name} {shlex.join(argv)}".rstrip(),
              "date": datetime.now(timezone.utc).isoformat(timespec="seconds"), "cpu": cpu_info(),
              "threads": threads, "figures": figures}
    path = folder / f"{name}.json"
    write_text_atomic(path, json.dumps(record, indent=2) + "\n")
    return path
