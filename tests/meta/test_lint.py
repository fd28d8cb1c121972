"""The one linter: ``ruff check`` with the rules of pyproject.toml passes on the whole checkout,
so every ``python -m pytest`` (and so ``.ci/run``) lints as well."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _ruff(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "ruff", "check", "--no-cache", *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=300)


def test_ruff_passes_on_the_checkout() -> None:
    done = _ruff(".")
    assert done.returncode == 0, done.stdout + done.stderr


def test_ruff_reads_the_projects_rules(tmp_path) -> None:
    sample = tmp_path / "sample.py"
    sample.write_text("import os\nimport sys  # noqa: E731\n")  # an unused import, a noqa no rule reads
    done = _ruff("--config", str(ROOT / "pyproject.toml"), str(sample))
    assert done.returncode == 1 and "F401" in done.stdout and "RUF100" in done.stdout
