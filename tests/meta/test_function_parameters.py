"""No function of the package takes more than MAX_PARAMETERS parameters and no module is longer than
MAX_MODULE_LINES: a long parameter list is a request that wants to be a frozen dataclass (each
command builds one from its options), a long module holds several concepts."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = ROOT / "sdgdepth_cli"
MAX_PARAMETERS = 10
MAX_MODULE_LINES = 400


def parameter_counts(source: str) -> dict[str, int]:
    """``name`` -> parameters of each function and method of ``source`` (``self``/``cls`` not
    counted; ``*args`` and ``**kwargs`` one each)."""
    counts = {}
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            a = node.args
            names = [p.arg for p in (*a.posonlyargs, *a.args, *a.kwonlyargs)] + [p.arg for p in (a.vararg, a.kwarg) if p]
            counts[node.name] = len([n for n in names if n not in ("self", "cls")])
    return counts


def test_no_function_takes_more_than_the_limit():
    many = {f"{path.relative_to(ROOT)}::{name}": n for path in sorted(PACKAGE.rglob("*.py"))
            for name, n in parameter_counts(path.read_text(encoding="utf-8")).items() if n > MAX_PARAMETERS}
    assert not many, f"functions with more than {MAX_PARAMETERS} parameters (pass a request):\n" + "\n".join(
        f"  {name}: {n}" for name, n in sorted(many.items()))


def test_no_module_is_longer_than_the_limit():
    long = {str(path.relative_to(ROOT)): n for path in sorted(PACKAGE.rglob("*.py"))
            if (n := len(path.read_text(encoding="utf-8").splitlines())) > MAX_MODULE_LINES}
    assert not long, f"modules over {MAX_MODULE_LINES} lines (one concept each):\n" + "\n".join(
        f"  {path}: {n} lines" for path, n in sorted(long.items()))


def test_the_count_takes_every_kind_of_parameter_but_self():
    source = ("class A:\n"
              "    def m(self, a, /, b, *args, c, **kwargs): pass\n"
              "def f(x, y=1): pass\n")
    assert parameter_counts(source) == {"m": 5, "f": 2}
