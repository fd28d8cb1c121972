"""Every command's options come in groups (:mod:`sdgdepth_cli.cli.groups`): each option of a group
defaults to its dataclass field, an option outside the groups has no default of its own, every
callback takes a few named parameters (no ``**options``), a name means one thing in every
command, and no command module imports another (what two commands share lives in cli/options.py,
cli/runs.py and the like)."""

from __future__ import annotations

import ast
import dataclasses
import inspect
from dataclasses import dataclass
from pathlib import Path

import click
import pytest

from sdgdepth_cli.cli.groups import FieldOption, option, option_group
from sdgdepth_cli.cli.main import main

ROOT = Path(__file__).resolve().parents[2]
CLI = "sdgdepth_cli.cli"
MAX_CALLBACK_PARAMETERS = 8
MEANINGS = {"--jobs": "processes", "--workers": "processes", "--io-threads": "threads", "--threads": "threads"}
"""What an option of this name counts, in every command that shows it."""


def all_commands(group: click.Group = main, path: tuple[str, ...] = ()) -> dict[str, click.Command]:
    """``"infer"``, ``"convert format"``, ... -> the command, every group and subcommand included."""
    found: dict[str, click.Command] = {" ".join(path) or "sdgdepth": group}
    for name, command in group.commands.items():
        if isinstance(command, click.Group):
            found |= all_commands(command, (*path, name))
        else:
            found[" ".join((*path, name))] = command
    return found


COMMANDS = all_commands()


def options_of(command: click.Command) -> list[click.Option]:
    return [param for param in command.params if isinstance(param, click.Option)]


def received_defaults(command: click.Command) -> dict[str, object]:
    """Parameter name -> what ``command`` receives when none of its options is given (parsed as
    given ones are, by their types and callbacks)."""
    return command.make_context(command.name or "command", [], resilient_parsing=True).params


def defaults_off_their_fields(command: click.Command) -> list[str]:
    """The options of ``command``'s groups that do not give their field's default when left out."""
    received = received_defaults(command)
    return [param.opts[0] for param in options_of(command) if isinstance(param, FieldOption)
            and param.source.default is not dataclasses.MISSING and received[param.name] != param.source.default]


@pytest.mark.parametrize("name", COMMANDS)
def test_every_option_of_a_group_defaults_to_its_field(name):
    assert not defaults_off_their_fields(COMMANDS[name])
    required = [param for param in options_of(COMMANDS[name]) if isinstance(param, FieldOption)
                and param.source.default is dataclasses.MISSING]
    assert all(param.required for param in required), "a field without a default is a required option"


@dataclass(frozen=True)
class _Drifted:
    crop: tuple[int, int] = option("crop", default=(2, 4), text=lambda crop: "2x3", help="A crop.",
                                   callback=lambda _ctx, _param, text: tuple(int(v) for v in text.split("x")))


def test_the_default_check_sees_an_option_that_drifted_from_its_field():
    @click.command()
    @option_group(_Drifted, "drifted")
    def command(drifted: _Drifted) -> None:
        """A command whose --crop is written 2x3 on the command line but (2, 4) in its field."""

    assert defaults_off_their_fields(command) == ["--crop"]


@pytest.mark.parametrize("name", COMMANDS)
def test_an_option_outside_the_groups_has_no_default_of_its_own(name):
    received = received_defaults(COMMANDS[name])
    loose = [param for param in options_of(COMMANDS[name]) if not isinstance(param, FieldOption)
             and param.expose_value and not param.required]
    kept = [param.opts[0] for param in loose if received[param.name] not in (None, False, ())]
    assert not kept, f"{name}: options with a default outside an option group: {kept}"


@pytest.mark.parametrize("name", COMMANDS)
def test_every_group_is_a_frozen_dataclass(name):
    for param in options_of(COMMANDS[name]):
        if isinstance(param, FieldOption):
            assert dataclasses.is_dataclass(param.group) and param.group.__dataclass_params__.frozen, param.group


@pytest.mark.parametrize("name", COMMANDS)
def test_every_callback_takes_a_few_named_parameters(name):
    signature = inspect.signature(inspect.unwrap(COMMANDS[name].callback))
    kinds = [p.kind for p in signature.parameters.values()]
    assert inspect.Parameter.VAR_KEYWORD not in kinds and inspect.Parameter.VAR_POSITIONAL not in kinds, name
    assert len(kinds) <= MAX_CALLBACK_PARAMETERS, f"{name}: {len(kinds)} parameters"


def test_the_commands_are_counted_and_infer_gets_its_groups():
    assert {"infer", "train", "adapt", "prepare", "score", "synth", "export", "convert format"} <= set(COMMANDS)
    parameters = inspect.signature(inspect.unwrap(COMMANDS["infer"].callback)).parameters
    assert {"network", "dataset", "outputs", "run"} <= set(parameters)


def test_a_name_means_one_thing_in_every_command():
    for name, command in COMMANDS.items():
        for param in options_of(command):
            meaning = next((MEANINGS[opt] for opt in param.opts if opt in MEANINGS), None)
            if meaning is not None and not param.hidden:
                assert meaning in (param.help or "").lower(), f"{name} {param.opts[0]}: not a number of {meaning}"


def imported_modules(source: str) -> set[str]:
    """Every module ``source`` imports (absolute imports, those inside functions included)."""
    found = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            found |= {node.module, *(f"{node.module}.{alias.name}" for alias in node.names)}
    return found


def command_modules() -> set[str]:
    """The modules the commands (the group ``sdgdepth`` aside) are defined in."""
    return {inspect.unwrap(command.callback).__module__ for command in COMMANDS.values()} - {f"{CLI}.main"}


def imports_of_other_commands(module: str, source: str, commands: set[str]) -> set[str]:
    return imported_modules(source) & (commands - {module})


def test_no_command_module_imports_another():
    commands = command_modules()
    assert {f"{CLI}.infer", f"{CLI}.train", f"{CLI}.convert"} <= commands
    found = {module: imports_of_other_commands(module, (ROOT / f"{module.replace('.', '/')}.py").read_text(), commands)
             for module in sorted(commands)}
    assert not {module: names for module, names in found.items() if names}


def test_the_import_check_sees_lazy_and_from_imports():
    commands = {f"{CLI}.adapt", f"{CLI}.train"}
    lazy = "def f():\n    from sdgdepth_cli.cli.train import out_lock\n"
    assert imports_of_other_commands(f"{CLI}.adapt", lazy, commands) == {f"{CLI}.train"}
    assert imports_of_other_commands(f"{CLI}.adapt", "from sdgdepth_cli.cli import train\n", commands) == {f"{CLI}.train"}
    assert not imports_of_other_commands(f"{CLI}.train", "from sdgdepth_cli.cli.options import F\n", commands)
