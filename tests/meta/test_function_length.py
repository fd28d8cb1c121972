"""No function of the package is longer than MAX_LINES, from its ``def`` line to its last line:
a long function hides its steps, and a change to one of them risks the others. Split it into
named steps instead."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = ROOT / "sdgdepth_cli"
MAX_LINES = 60


def function_lengths(root: Path = PACKAGE, base: Path = ROOT) -> dict[str, int]:
    """``path::Qualified.name`` -> lines, for every function and method (nested ones too) in the
    files under ``root``; paths relative to ``base``."""
    lengths: dict[str, int] = {}

    def walk(node: ast.AST, path: str, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                lengths[f"{path}::{prefix}{child.name}"] = child.end_lineno - child.lineno + 1
                walk(child, path, f"{prefix}{child.name}.")
            elif isinstance(child, ast.ClassDef):
                walk(child, path, f"{prefix}{child.name}.")
            else:
                walk(child, path, prefix)

    for file in sorted(root.rglob("*.py")):
        walk(ast.parse(file.read_text(encoding="utf-8"), str(file)), file.relative_to(base).as_posix(), "")
    return lengths


def test_no_function_is_longer_than_the_limit():
    long = {name: n for name, n in function_lengths().items() if n > MAX_LINES}
    assert not long, f"functions over {MAX_LINES} lines (split them into named steps):\n" + "\n".join(
        f"  {name}: {n} lines" for name, n in sorted(long.items()))


def test_the_walk_counts_from_the_def_line_and_finds_methods_and_nested_functions(tmp_path):
    (tmp_path / "m.py").write_text(
        "import functools\n"
        "class A:\n"
        "    @functools.cache\n"
        "    def f(self):\n"
        "        def g():\n"
        "            if True:\n"
        "                def h(): pass\n"
        "        return 1\n", encoding="utf-8")
    assert function_lengths(tmp_path, tmp_path) == {"m.py::A.f": 5, "m.py::A.f.g": 3, "m.py::A.f.g.h": 1}
