"""The docs' quality tables are the renderings of the results files they name (``tools/tables.py``),
and every results file the docs cite exists: a figure in the docs can be traced to the run that
measured it, and a rerun that changes it shows up here until the docs follow."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from tools.tables import figures, render

ROOT = Path(__file__).resolve().parents[2]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
MARKED_TABLE = re.compile(r"<!-- results-table: (\S+)(?: (\S+))? -->\n((?:\|.*\|\n)+)")
CITED = re.compile(r"benchmarks/results/[\w./-]+\.json")
NETWORK_FIGURE = re.compile(r"RMSE (\d+) mm / MAE (\d+) mm \(`(benchmarks/results/[\w./-]+\.json)`\)")
"""A sentence's figure of the network on a set, e.g. ``RMSE 1542 mm / MAE 235 mm (`FILE`)``."""


def marked_tables(text: str) -> list[tuple[str, str | None, str]]:
    """``(kind, results file or None, table text)`` of each marked table of ``text``."""
    return [(kind, path or None, table.rstrip("\n")) for kind, path, table in MARKED_TABLE.findall(text)]


@pytest.mark.parametrize("page", DOCS, ids=lambda p: str(p.relative_to(ROOT)))
def test_each_marked_table_is_its_results_file_rendered(page):
    text = page.read_text(encoding="utf-8")
    assert text.count("<!-- results-table:") == len(marked_tables(text)), f"{page}: a marker without a table after it"
    for kind, path, table in marked_tables(text):
        assert table == render(kind, path), f"{page}: the {kind} table of {path} differs from its rendering"


@pytest.mark.parametrize("page", DOCS, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_cited_results_file_exists(page):
    missing = [path for path in CITED.findall(page.read_text(encoding="utf-8")) if not (ROOT / path).is_file()]
    assert not missing, f"{page} cites results files that do not exist: {missing}"


@pytest.mark.parametrize("page", DOCS, ids=lambda p: str(p.relative_to(ROOT)))
def test_the_network_figures_quoted_in_sentences_are_their_files(page):
    for rmse, mae, path in NETWORK_FIGURE.findall(page.read_text(encoding="utf-8")):
        overall = figures(path)["methods"]["model"]["all"]
        assert (int(rmse), int(mae)) == (round(overall["rmse"]), round(overall["mae"])), (page, path)


def test_the_docs_have_marked_tables_and_a_changed_figure_is_caught():
    pages = {page: marked_tables(page.read_text(encoding="utf-8")) for page in DOCS}
    kind, path, table = next(table for tables in pages.values() for table in tables)
    assert table == render(kind, path)
    changed = table.replace("|", "| 1", 1)
    marker = f"<!-- results-table: {kind}{' ' + path if path else ''} -->"
    assert marked_tables(f"{marker}\n{changed}\n")[0][2] != render(kind, path)
