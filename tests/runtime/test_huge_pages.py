"""The sdgdepth command asks PyTorch's allocator for huge pages; importing the package changes nothing."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

VARIABLE = "THP_MEM_ALLOC_ENABLE"
_IMPORT = f"import os, sdgdepth_cli, sdgdepth_cli.model, sdgdepth_cli.cli.main; print(os.environ.get('{VARIABLE}', 'unset'))"
_COMMAND = ("import os, sys\nfrom sdgdepth_cli.cli.main import main\ntry:\n    main(['convert', '--help'])\n"
            f"except SystemExit:\n    pass\nsys.stderr.write(os.environ.get('{VARIABLE}', 'unset'))")


def _environment(given: str | None) -> dict[str, str]:
    env = {key: value for key, value in os.environ.items() if key != VARIABLE}
    if given is not None:
        env[VARIABLE] = given
    return env


def test_importing_the_package_leaves_the_environment_alone():
    done = subprocess.run([sys.executable, "-c", _IMPORT], capture_output=True, text=True, env=_environment(None),
                          check=True)
    assert done.stdout.strip() == "unset"


@pytest.mark.parametrize("given, expected", [(None, "1"), ("0", "0"), ("1", "1")])
def test_the_command_defaults_to_huge_pages_and_keeps_the_caller_s_setting(given, expected):
    done = subprocess.run([sys.executable, "-c", _COMMAND], capture_output=True, text=True, env=_environment(given),
                          check=True)
    assert done.stderr.strip() == expected
