"""What the benchmarks share: the CPU they ran on, the timing of calls, and their figures saved
with the command, the date, the machine, the git commit and the library versions that produced
them, so that a figure the documentation quotes can be traced to its code and its run.

A rerun writes outside the checkout by default (:data:`RESULTS`), so it never replaces the files
the documentation cites; committing a result is deliberate: ``--results benchmarks/results``."""

from __future__ import annotations

import argparse
import json
import os
import shlex
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from datetime import datetime, timezone
from importlib import metadata
from pathlib import Path

from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.io.atomic import write_text_atomic

CHECKOUT = Path(__file__).resolve().parents[2]
COMMITTED_RESULTS = CHECKOUT / "benchmarks" / "results"
"""The results files the documentation cites."""
RESULTS = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "sdgdepth" / "benchmark-results"
"""Where :func:`write_results` writes unless told otherwise: outside the checkout."""
VERSIONED_PACKAGES = ("sdgdepth", "torch", "numpy", "opencv-python-headless", "onnxruntime")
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


def git_commit(folder: Path = CHECKOUT) -> str:
    """The commit the checkout at ``folder`` is at, with ``+changes`` when its tracked files differ
    from it (a figure of uncommitted code); ``unknown`` outside a git checkout."""
    try:
        head = subprocess.run(["git", "-C", str(folder), "rev-parse", "HEAD"], capture_output=True, text=True,
                              check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(folder), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return head + ("+changes" if dirty else "")


def library_versions() -> dict[str, str | None]:
    """The installed version of each of :data:`VERSIONED_PACKAGES` (None: not installed)."""
    versions: dict[str, str | None] = {}
    for package in VERSIONED_PACKAGES:
        try:
            versions[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            versions[package] = None
    return versions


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
    """``--results DIR``: the folder :func:`write_results` writes into (default :data:`RESULTS`,
    outside the checkout)."""
    parser.add_argument("--results", type=Path, default=RESULTS, metavar="DIR",
                        help=f"folder of this benchmark's results file NAME.json (default: {RESULTS}; "
                             f"benchmarks/results holds the figures the documentation cites)")


def write_results(name: str, figures: dict, argv: list[str], folder: Path = RESULTS,
                  threads: int | None = None, module: str | None = None) -> Path:
    """Write ``folder/<name>.json``: the benchmark's name, its command line (``python -m MODULE``,
    by default ``benchmarks.<name>``, and ``argv``), the UTC date, :func:`git_commit`, :func:`library_versions`, :func:`cpu_info`, the
    torch ``threads`` where they matter (else null) and ``figures``. The file appears whole or not at
    all (:func:`~sdgdepth_cli.io.atomic.write_text_atomic`), replacing the one of an earlier run;
    returns its path."""
    record = {"benchmark": name, "command": f"python -m {module or 'benchmarks.' + name} {shlex.join(argv)}".rstrip(),
              "date": datetime.now(timezone.utc).isoformat(timespec="seconds"), "commit": git_commit(),
              "versions": library_versions(), "cpu": cpu_info(), "threads": threads, "figures": figures}
    path = folder / f"{name}.json"
    write_text_atomic(path, json.dumps(record, indent=2) + "\n")
    return path


NETWORK = "network"


def sdgdepth(*args: str) -> dict:
    """Run ``sdgdepth ARGS --json`` in a fresh process; its JSON summary."""
    command = [sys.executable, "-m", "sdgdepth_cli", *args, "--json"]
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode:
        reason = (done.stderr.strip().splitlines() or ["no message"])[-1]
        raise BenchmarkError(f"sdgdepth {' '.join(args)}: exit {done.returncode} ({reason})")
    return json.loads(done.stdout)


def names_from(text: str, known: tuple[str, ...], option: str) -> tuple[str, ...]:
    """The comma-separated names of ``text``, each one of ``known``."""
    names = tuple(name for name in text.split(",") if name)
    unknown = sorted(set(names) - set(known))
    if unknown or not names:
        raise BenchmarkError(f"{option}: unknown or empty {','.join(unknown)} (known: {', '.join(known)})")
    return names
