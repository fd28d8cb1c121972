"""The blocks of the README and the user guide marked ``<!-- runnable -->`` run as written.

Each page's marked blocks run in order in one fresh folder that holds the repository's
``sample_data`` (so a later block may read what an earlier one wrote): ``bash`` blocks with
``set -euo pipefail``, ``python`` blocks with this interpreter. The environment under test is
already installed, so a block's leading ``pip install ... &&`` (the README's set-up) is not rerun.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs" / "guide").glob("*.md"))]
MARK = "<!-- runnable -->"
_BLOCK = re.compile(re.escape(MARK) + r"\n```(bash|python)\n(.*?)```", re.DOTALL)
_SET_UP = re.compile(r"^pip install [^&\n]*&&\s*", re.MULTILINE)


def runnable_blocks(page: Path) -> list[tuple[str, str]]:
    """``(language, code)`` of each block of ``page`` marked runnable."""
    return [(language, _SET_UP.sub("", code)) for language, code in _BLOCK.findall(page.read_text(encoding="utf-8"))]


def test_every_marked_block_is_found():
    """A mark the pattern misses (a typo, a block in another language) would leave a block untested."""
    for page in PAGES:
        assert page.read_text(encoding="utf-8").count(MARK) == len(runnable_blocks(page)), page


def test_each_guide_page_but_those_needing_data_or_minutes_has_runnable_commands():
    without = {"reproduce.md", "export.md", "performance.md"}  # the paper's datasets; a minutes-long export; benchmarks
    assert runnable_blocks(ROOT / "README.md")
    for page in PAGES[1:]:
        assert bool(runnable_blocks(page)) == (page.name not in without), page.name


@pytest.mark.slow
@pytest.mark.parametrize("page", [p for p in PAGES if runnable_blocks(p)], ids=lambda p: p.name)
def test_runnable_blocks_run_as_written(page, tmp_path):
    (tmp_path / "sample_data").symlink_to(ROOT / "sample_data")
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}",
           "PYTHONPATH": str(ROOT)}
    for language, code in runnable_blocks(page):
        command = ["bash", "-c", "set -euo pipefail\n" + code] if language == "bash" else [sys.executable, "-c", code]
        result = subprocess.run(command, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=900)
        assert result.returncode == 0, f"{page.name}:\n{code}\n{result.stdout[-3000:]}\n{result.stderr[-3000:]}"
    # Run from the repository root, the page writes only under runs/, which git ignores.
    left = sorted(p.name for p in tmp_path.iterdir() if p.name not in ("sample_data", "runs"))
    assert left == [], f"{page.name} writes outside runs/: {left}"
