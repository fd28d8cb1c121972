"""No docstring or comment of the package carries a measured figure (seconds, "x faster", an RMSE):
such figures go stale with the code and the machine. They live in the files the benchmarks write
(``benchmarks/results/``) and in the docs that cite them; the code names the benchmark instead."""

from __future__ import annotations

import ast
import io
import re
import tokenize
from collections.abc import Iterator
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = ROOT / "sdgdepth_cli"
FIGURE = re.compile("|".join((
    r"\bmeasured\b",
    r"\b\d+(\.\d+)?\s?x (faster|slower)\b",
    r"\b\d+(\.\d+)?\s?(ms|s)\b(?![\^\w])",  # 0.31 s, 44 ms; not the s^2 of a formula
    r"\btook \d",
    r"\b(RMSE|MAE|iRMSE|iMAE)\s+(of\s+)?\d+(\.\d+)?(?![\d./])",  # RMSE 1541; not "iRMSE 1/km" (a unit)
)), re.IGNORECASE)


def prose(source: str) -> Iterator[tuple[int, str]]:
    """``(line, text)`` of every docstring (and other bare string statement) and comment of ``source``."""
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant) and isinstance(node.value.value, str):
            yield node.lineno, node.value.value
    for token in tokenize.generate_tokens(io.StringIO(source).readline):
        if token.type == tokenize.COMMENT:
            yield token.start[0], token.string


def figures(source: str) -> list[tuple[int, str]]:
    return [(line, match.group(0)) for line, text in prose(source) for match in FIGURE.finditer(text)]


def test_no_docstring_or_comment_of_the_package_quotes_a_measured_figure():
    found = {f"{path.relative_to(ROOT)}:{line}": text for path in sorted(PACKAGE.rglob("*.py"))
             for line, text in figures(path.read_text(encoding="utf-8"))}
    assert not found, "measured figures in prose (cite the benchmark instead):\n" + "\n".join(
        f"  {where}: {text!r}" for where, text in found.items())


def test_the_scan_finds_figures_in_docstrings_and_comments_only():
    source = ('"""Takes 0.31 s against 0.55 s."""\n'
              "x = 1  # 3x faster than before\n"
              "def f():\n"
              '    """RMSE 1541 mm, as measured; weights exp(-d^2 / 2 s^2); iRMSE 1/km."""\n'
              '    return "0.5 s in a string value is output, not prose"\n')
    assert [text for _, text in figures(source)] == ["0.31 s", "0.55 s", "RMSE 1541", "measured", "3x faster"]
