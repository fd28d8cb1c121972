"""The layers of ``docs/architecture.md``, enforced: every import in ``sdgdepth_cli`` (lazy ones
inside functions included) goes to the module's own unit or to a lower layer. The table in that
file is the rule; this test reads it, so the documented rule and the checked one cannot drift.
Inside a unit, where the layers allow any import, no modules may import each other round."""

from __future__ import annotations

import ast
import re
from pathlib import Path
from typing import NamedTuple

from tests.fixtures.source_tree import write_tree

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = "sdgdepth_cli"
ARCHITECTURE = ROOT / "docs" / "architecture.md"
_ROW = re.compile(r"^\|\s*(\d+)\s*\|\s*([\w ]+?)\s*\|([^|]*)\|")


class Layer(NamedTuple):
    rank: int
    name: str


def documented_layers(text: str) -> dict[str, Layer]:
    """``{unit: Layer}`` from the table rows ``| rank | layer | `unit`, `unit` | ... |``."""
    layers = {}
    for line in text.splitlines():
        if row := _ROW.match(line):
            for unit in re.findall(r"`([\w.]+)`", row[3]):
                layers[unit] = Layer(int(row[1]), row[2])
    return layers


def module_name(path: Path, root: Path = ROOT) -> str:
    """``<root>/sdgdepth_cli/io/maps.py`` -> ``sdgdepth_cli.io.maps``; a package is its ``__init__``."""
    parts = path.relative_to(root).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def unit_of(module: str) -> str:
    """The unit a module belongs to: the top-level module or package under ``sdgdepth_cli``."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else PACKAGE


def imported_modules(path: Path, root: Path = ROOT) -> list[str]:
    """Every ``sdgdepth_cli`` module ``path`` imports, relative imports resolved; for
    ``from sdgdepth_cli import x`` the submodule ``x`` where there is one."""
    here = module_name(path, root).split(".")
    package = here if path.name == "__init__.py" else here[:-1]
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            found += [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join([*package[: len(package) - node.level + 1], *filter(None, [base])])
            found += [f"{base}.{alias.name}" if _is_module(root, f"{base}.{alias.name}") else base
                      for alias in node.names]
    return list(dict.fromkeys(name for name in found if name == PACKAGE or name.startswith(PACKAGE + ".")))


def _is_module(root: Path, name: str) -> bool:
    path = root.joinpath(*name.split("."))
    return path.with_suffix(".py").is_file() or (path / "__init__.py").is_file()


def package_modules(root: Path = ROOT) -> list[Path]:
    return sorted((root / PACKAGE).rglob("*.py"))


def violations(layers: dict[str, Layer], root: Path = ROOT) -> list[str]:
    """``"a.b imports c.d: <layer> may not import <layer>"`` for each import against the rule."""
    found = []
    for path in package_modules(root):
        importer = module_name(path, root)
        own = layers[unit_of(importer)]
        for imported in imported_modules(path, root):
            if unit_of(imported) == unit_of(importer):
                continue
            other = layers[unit_of(imported)]
            if other.rank >= own.rank:
                found.append(f"{importer} imports {imported}: {own.name} may not import {other.name}")
    return found


def import_graph(root: Path = ROOT) -> dict[str, list[str]]:
    """``{module: the modules it imports}`` over ``sdgdepth_cli``. Every import statement counts:
    at module level, under ``if TYPE_CHECKING:`` and inside functions alike, since a lazy or
    annotation-only import ties two modules together as much as any. An import names its module
    only, not the packages above it that Python runs first: a package whose ``__init__`` re-exports
    its submodules is no cycle."""
    return {module_name(path, root): imported_modules(path, root) for path in package_modules(root)}


def import_cycles(graph: dict[str, list[str]]) -> list[list[str]]:
    """Each group of modules that import each other round (a strongly connected component of
    ``graph`` with two or more modules, by Tarjan's algorithm), sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    cycles = []

    def visit(module: str) -> None:
        index[module] = low[module] = len(index)
        stack.append(module)
        for imported in graph.get(module, []):
            if imported not in index:
                visit(imported)
                low[module] = min(low[module], low[imported])
            elif imported in stack:
                low[module] = min(low[module], index[imported])
        if low[module] == index[module]:
            component = stack[stack.index(module):]
            del stack[stack.index(module):]
            if len(component) > 1:
                cycles.append(sorted(component))

    for module in graph:
        if module not in index:
            visit(module)
    return sorted(cycles)


def cycle_text(cycle: list[str], graph: dict[str, list[str]]) -> str:
    """``"a imports b, b imports a"``: the imports that close ``cycle``."""
    return ", ".join(f"{module} imports {imported}" for module in cycle for imported in graph[module]
                     if imported in cycle)


def test_every_unit_has_a_documented_layer():
    layers = documented_layers(ARCHITECTURE.read_text(encoding="utf-8"))
    units = {unit_of(module_name(path)) for path in package_modules()}
    assert sorted(units - set(layers)) == [], f"units without a row in {ARCHITECTURE.name}"
    assert sorted(set(layers) - units) == [], f"rows in {ARCHITECTURE.name} naming no unit"


def test_the_package_top_level_holds_only_its_face_and_entry():
    """Every module lives in a package whose row in the table says its layer."""
    loose = sorted(p.name for p in (ROOT / PACKAGE).glob("*.py") if p.name not in ("__init__.py", "__main__.py"))
    assert loose == [], f"modules at the top level of {PACKAGE}: move each into the package of its layer"


def test_imports_follow_the_layers():
    found = violations(documented_layers(ARCHITECTURE.read_text(encoding="utf-8")))
    assert not found, "imports against docs/architecture.md:\n" + "\n".join(found)


def test_upward_peer_lazy_and_relative_imports_are_each_named(tmp_path):
    """A made-up package under the real table: allowed imports pass, each forbidden one is named."""
    files = {
        "__init__.py": "",
        "core/__init__.py": "",
        "core/errors.py": "",
        "io/__init__.py": "",
        "io/maps.py": "from sdgdepth_cli.cli import main\n",  # upward
        "datasets/__init__.py": "from . import record\nfrom ..core.errors import InputError\n",  # own unit, lower
        "datasets/record.py": "import sdgdepth_cli.io.maps\n",
        "model/__init__.py": "def load():\n    from sdgdepth_cli.datasets import record\n",  # lazy, peer
        "inference/__init__.py": "",
        "training/loop.py": "from .. import model\nfrom ..inference import runner\n",  # lower; relative peer
        "cli/__init__.py": "from sdgdepth_cli.training import loop\nfrom sdgdepth_cli import __version__\n",  # the face
    }
    write_tree(tmp_path / PACKAGE, files)
    found = violations(documented_layers(ARCHITECTURE.read_text(encoding="utf-8")), tmp_path)
    assert found == [
        "sdgdepth_cli.cli imports sdgdepth_cli: interface may not import face",
        "sdgdepth_cli.io.maps imports sdgdepth_cli.cli: platform may not import interface",
        "sdgdepth_cli.model imports sdgdepth_cli.datasets.record: domain may not import domain",
        "sdgdepth_cli.training.loop imports sdgdepth_cli.inference: applications may not import applications",
    ]


def test_no_import_cycle_anywhere_type_checking_imports_included():
    graph = import_graph()
    found = [cycle_text(cycle, graph) for cycle in import_cycles(graph)]
    assert not found, "modules that import each other round:\n" + "\n".join(found)


def test_cycles_through_annotation_only_lazy_and_relative_imports_are_each_named(tmp_path):
    """A made-up package: each cycle is named by the imports that close it; a face is none."""
    files = {
        "__init__.py": "",
        "core/__init__.py": "",
        "core/errors.py": "",
        "training/__init__.py": "",
        "training/losses.py": "from typing import TYPE_CHECKING\n\nif TYPE_CHECKING:\n"
                              "    from sdgdepth_cli.training.options import TrainOptions\n",
        "training/options.py": "from sdgdepth_cli.training.losses import LossWeights\n",
        "model/__init__.py": "from sdgdepth_cli.model.network import Net\n",  # a face over its submodules
        "model/network.py": "from sdgdepth_cli.model.config import Config\nfrom sdgdepth_cli.core import errors\n",
        "model/config.py": "",
        "io/__init__.py": "",
        "io/a.py": "def read():\n    from sdgdepth_cli.io import b\n",  # lazy
        "io/b.py": "from sdgdepth_cli.io.c import write\n",
        "io/c.py": "from . import a\n",  # relative
    }
    write_tree(tmp_path / PACKAGE, files)
    graph = import_graph(tmp_path)
    assert [cycle_text(cycle, graph) for cycle in import_cycles(graph)] == [
        "sdgdepth_cli.io.a imports sdgdepth_cli.io.b, sdgdepth_cli.io.b imports sdgdepth_cli.io.c, "
        "sdgdepth_cli.io.c imports sdgdepth_cli.io.a",
        "sdgdepth_cli.training.losses imports sdgdepth_cli.training.options, "
        "sdgdepth_cli.training.options imports sdgdepth_cli.training.losses",
    ]
