"""Every floating-point option of every command refuses NaN and infinities as a command-line error."""

from __future__ import annotations

import click
import pytest

from sdgdepth_cli.cli.main import main
from sdgdepth_cli.cli.options import FiniteFloat
from tests.fixtures.cli import run_cli


def _float_options() -> list[tuple[str, str]]:
    found = []
    for name, command in main.commands.items():
        for sub_name, sub in (getattr(command, "commands", None) or {None: command}).items():
            for param in sub.params:
                if isinstance(param, click.Option) and isinstance(param.type, (click.types.FloatParamType,)):
                    found.append(((name, sub_name) if sub_name else (name,), param.opts[0], param.type))
    return found


def test_every_float_option_is_a_finite_float() -> None:
    options = _float_options()
    assert len(options) >= 10
    plain = [f"{' '.join(cmd)} {opt}" for cmd, opt, kind in options if not isinstance(kind, FiniteFloat)]
    assert not plain, f"options that would take nan: {plain}"


@pytest.mark.parametrize("args", [("score", "p", "--focal-baseline", "nan"), ("score", "p", "--min-depth", "nan"),
                                  ("infer", "m", "--out", "o", "--memory-limit", "nan"),
                                  ("train", "--data", "d", "--out", "o", "--lr", "nan"),
                                  ("adapt", "m", "--out", "o", "--lr", "inf"),
                                  ("convert", "depth-to-disparity", "a", "b", "--focal", "nan", "--baseline", "0.5")])
def test_nan_and_infinity_are_command_line_errors(args: tuple[str, ...], tmp_path) -> None:
    result = run_cli(*args)
    assert result.exit_code == 2, result.output
    assert "not a finite number" in result.output or "nan" in result.output.lower()
