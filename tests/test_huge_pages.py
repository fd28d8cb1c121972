"""Importing the package asks PyTorch's allocator for transparent huge pages, unless told otherwise."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

_SHOW = "import os, sdgdepth_cli; print(os.environ['THP_MEM_ALLOC_ENABLE'])"


@pytest.mark.parametrize("given, expected", [(None, "1"), ("0", "0"), ("1", "1")])
def test_the_allocator_setting_defaults_to_huge_pages_and_keeps_the_caller_s(given, expected):
    env = {key: value for key, value in os.environ.items() if key != "THP_MEM_ALLOC_ENABLE"}
    if given is not None:
        env["THP_MEM_ALLOC_ENABLE"] = given
    done = subprocess.run([sys.executable, "-c", _SHOW], capture_output=True, text=True, env=env, check=True)
    assert done.stdout.strip() == expected
