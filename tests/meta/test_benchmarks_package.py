"""``benchmarks/`` is a package whose scripts run as ``python -m benchmarks.<name>``: none of them
edits the import path, imports a sibling by its bare name (which only works with the script's own
folder on the path) or takes a private name (``_x``) from another benchmark module."""

from __future__ import annotations

import ast
from pathlib import Path

from tests.fixtures.source_tree import write_tree

ROOT = Path(__file__).resolve().parents[2]
BENCHMARKS = ROOT / "benchmarks"
PACKAGE = "benchmarks"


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
    found = violations()
    assert not found, "benchmarks/ must run with python -m, without path edits or private imports:\n" + "\n".join(found)


def test_each_kind_of_violation_is_named(tmp_path):
    files = {
        "__init__.py": "",
        "harness.py": "def _private(): pass\ndef public(): pass\n",
        "good.py": "import sys\nfrom benchmarks.harness import public\nfrom benchmarks import harness\nprint(sys.argv)\n",
        "patched.py": "import sys\nsys.path.insert(0, 'x')\n",
        "bare.py": "from harness import public\nimport harness\n",
        "private.py": "from benchmarks.harness import _private\nfrom .harness import _private as p\n",
    }
    write_tree(tmp_path, files)
    assert violations(tmp_path) == [
        "bare.py:1: imports from the sibling harness by its bare name",
        "bare.py:2: imports the sibling harness by its bare name",
        "patched.py:2: mentions sys.path",
        "private.py:1: imports the private name _private from benchmarks.harness",
        "private.py:2: imports the private name _private from .harness",
    ]
