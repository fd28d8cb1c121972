"""What imports no torch: ``sdgdepth --help`` and the help of every command, so that the command
line answers at once, and the option types that the command line may read (their modules say so)."""

from __future__ import annotations

import subprocess
import sys

import click
import pytest

from sdgdepth_cli.cli.main import main
from tests.fixtures.cli import CHILD_ENV

TORCH_FREE_MODULES = ("sdgdepth_cli.model.config", "sdgdepth_cli.training.options")


def command_paths(group: click.Group, path: tuple[str, ...] = ()) -> list[tuple[str, ...]]:
    """``path`` and the path of every command below ``group``, each command of a subgroup included."""
    paths = [path]
    for name, command in group.commands.items():
        paths += command_paths(command, (*path, name)) if isinstance(command, click.Group) else [(*path, name)]
    return paths


def torch_check(setup: str) -> subprocess.CompletedProcess[str]:
    """Run ``setup`` in a fresh interpreter, then fail it (exit 1) if it imported torch."""
    code = f"import sys\n{setup}\nsys.exit('torch was imported' if 'torch' in sys.modules else 0)\n"
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=CHILD_ENV)


@pytest.mark.parametrize("path", command_paths(main), ids=lambda path: " ".join(path) or "sdgdepth")
def test_help_imports_no_torch(path):
    result = torch_check("from sdgdepth_cli.cli.main import main\n"
                         f"try:\n    main([*{list(path)!r}, '--help'])\n"
                         "except SystemExit as end:\n    assert end.code in (0, None), end.code")
    assert result.returncode == 0, result.stderr
    assert "Usage: " in result.stdout


def test_the_option_types_import_no_torch():
    result = torch_check("\n".join(f"import {module}" for module in TORCH_FREE_MODULES))
    assert result.returncode == 0, result.stderr


def test_the_check_fails_once_torch_is_imported():
    assert torch_check("import sdgdepth_cli.model.config\nfrom sdgdepth_cli.model import load_model").returncode == 1


@pytest.mark.slow
def test_the_package_face_offers_the_one_frame_api_without_importing_torch_until_used():
    assert torch_check("import sdgdepth_cli\nassert sdgdepth_cli.__version__ and 'DepthEstimator' in dir(sdgdepth_cli)"
                       ).returncode == 0
    used = subprocess.run([sys.executable, "-c", "from sdgdepth_cli import DepthEstimator; print(DepthEstimator.__name__)"],
                          capture_output=True, text=True, env=CHILD_ENV)
    assert used.returncode == 0 and used.stdout.strip() == "DepthEstimator", used.stderr
    missing = subprocess.run([sys.executable, "-c", "import sdgdepth_cli; sdgdepth_cli.NoSuchName"],
                             capture_output=True, text=True, env=CHILD_ENV)
    assert missing.returncode == 1 and "module 'sdgdepth_cli' has no attribute 'NoSuchName'" in missing.stderr
