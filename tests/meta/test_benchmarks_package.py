"""``benchmarks/`` is a suite whose scripts run as ``python -m benchmarks.<name>``: none of them
edits the import path, imports a sibling by its bare name (which only works with the script's own
folder on the path) or takes a private name (``_x``) from another benchmark module. Scripts are
``bench_*`` (speed, memory) or ``eval_*`` (quality), share code through ``benchmarks/common/``
only (never another script, never ``tests/``; ``tools/`` alike), each has a row in the index
``benchmarks/README.md``, and every committed results file says which code produced it."""

from __future__ import annotations

import ast
import json
import re
from pathlib import Path

from tests.fixtures.source_tree import write_tree

ROOT = Path(__file__).resolve().parents[2]
BENCHMARKS = ROOT / "benchmarks"
PACKAGE = "benchmarks"
FOLDERS = (BENCHMARKS, BENCHMARKS / "common", ROOT / "tools")
INDEX_LINES = 100


def scripts() -> list[Path]:
    """The measuring scripts: ``benchmarks/*.py`` but the package's ``__init__``."""
    return sorted(path for path in BENCHMARKS.glob("*.py") if path.name != "__init__.py")


def imported(path: Path) -> list[str]:
    """Every module ``path`` imports by absolute name (``from x import y`` gives ``x.y`` and ``x``)."""
    names = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            names += [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and not node.level and node.module:
            names += [node.module, *(f"{node.module}.{alias.name}" for alias in node.names)]
    return names


def sharing_violations(paths: list[Path], root: Path = ROOT) -> list[str]:
    """``"file: imports M"`` for each import of ``tests`` or of a benchmark module outside
    ``benchmarks.common`` by a script or tool."""
    found = []
    for path in paths:
        for name in dict.fromkeys(imported(path)):
            top = name.split(".")
            if top[0] == "tests" or (top[0] == PACKAGE and len(top) > 1 and top[1] != "common"):
                found.append(f"{path.relative_to(root)}: imports {name}")
    return found


def violations(folder: Path = BENCHMARKS) -> list[str]:
    """``"file:line: reason"`` for each mention of the import path and each sibling import by bare
    name or of a private name, in the modules of ``folder`` (the package ``benchmarks``)."""
    siblings = {path.stem for path in folder.glob("*.py")}
    found = []
    for path in sorted(folder.glob("*.py")):
        text = path.read_text(encoding="utf-8")
        found += [f"{path.name}:{number}: mentions sys.path"
                  for number, line in enumerate(text.splitlines(), 1) if "sys.path" in line]
        for node in ast.walk(ast.parse(text, str(path))):
            found += [f"{path.name}:{node.lineno}: {reason}" for reason in _import_problems(node, siblings)]
    return found


def _import_problems(node: ast.AST, siblings: set[str]) -> list[str]:
    if isinstance(node, ast.Import):
        return [f"imports the sibling {alias.name} by its bare name" for alias in node.names
                if alias.name.split(".")[0] in siblings]
    if not isinstance(node, ast.ImportFrom):
        return []
    module = node.module or ""
    if not node.level and module.split(".")[0] in siblings:
        return [f"imports from the sibling {module} by its bare name"]
    if node.level or module == PACKAGE or module.startswith(PACKAGE + "."):
        return [f"imports the private name {alias.name} from {'.' * node.level}{module}" for alias in node.names
                if alias.name.startswith("_")]
    return []


def test_benchmarks_import_each_other_as_a_package_and_only_public_names():
    found = [problem for folder in FOLDERS for problem in violations(folder)]
    assert not found, "benchmarks/ must run with python -m, without path edits or private imports:\n" + "\n".join(found)


def test_each_kind_of_violation_is_named(tmp_path):
    files = {
        "__init__.py": "",
        "harness.py": "def _private(): pass\ndef public(): pass\n",
        "good.py": "import sys\nfrom benchmarks.common.harness import public\nfrom benchmarks import harness\nprint(sys.argv)\n",
        "patched.py": "import sys\nsys.path.insert(0, 'x')\n",
        "bare.py": "from harness import public\nimport harness\n",
        "private.py": "from benchmarks.common.harness import _private\nfrom .harness import _private as p\n",
    }
    write_tree(tmp_path, files)
    assert violations(tmp_path) == [
        "bare.py:1: imports from the sibling harness by its bare name",
        "bare.py:2: imports the sibling harness by its bare name",
        "patched.py:2: mentions sys.path",
        "private.py:1: imports the private name _private from benchmarks.common.harness",
        "private.py:2: imports the private name _private from .harness",
    ]


def test_scripts_are_bench_or_eval_and_share_code_through_common_only():
    assert [p.name for p in scripts() if not p.name.startswith(("bench_", "eval_"))] == []
    tools = sorted(path for path in (ROOT / "tools").glob("*.py") if path.name != "__init__.py")
    common = sorted((BENCHMARKS / "common").glob("*.py"))
    found = sharing_violations(scripts() + tools) + [
        f"{path.relative_to(ROOT)}: imports {name}" for path in common for name in imported(path)
        if name.split(".")[0] == "tests" or re.match(r"benchmarks\.(bench|eval)_", name)]
    assert not found, "scripts share code through benchmarks/common only:\n" + "\n".join(found)


def test_an_import_of_another_script_or_of_tests_is_named(tmp_path):
    script = tmp_path / "bench_x.py"
    script.write_text("from benchmarks.common.harness import report\nfrom benchmarks.eval_real import sdgdepth\n"
                      "import tests.fixtures.frames\n")
    assert sharing_violations([script], tmp_path) == ["bench_x.py: imports benchmarks.eval_real",
                                                      "bench_x.py: imports benchmarks.eval_real.sdgdepth",
                                                      "bench_x.py: imports tests.fixtures.frames"]


def test_the_index_is_short_and_has_a_row_for_every_script():
    index = (BENCHMARKS / "README.md").read_text(encoding="utf-8")
    assert len(index.splitlines()) <= INDEX_LINES
    rows = [line for line in index.splitlines() if line.startswith("| ")]
    missing = [p.stem for p in scripts() if not any(f"`{p.stem}" in row for row in rows)]
    assert missing == [], "scripts without a row in benchmarks/README.md"


def test_every_committed_result_names_the_code_that_produced_it():
    unnamed = []
    for path in sorted((BENCHMARKS / "results").rglob("*.json")):
        record = json.loads(path.read_text(encoding="utf-8"))
        provenance = record.get("provenance", {})
        if not ({"commit", "versions"} <= set(record) or {"committed_in", "torch_pinned", "sdgdepth"} <= set(provenance)):
            unnamed.append(str(path.relative_to(ROOT)))
    assert unnamed == [], "results files without commit and versions"
