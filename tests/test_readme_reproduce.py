"""The README's "Reproduce the paper" commands use only subcommands, options and choices that exist."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import click

from sdgdepth_cli.cli.main import main

README = Path(__file__).resolve().parents[1] / "README.md"


def _section_commands(title: str) -> list[list[str]]:
    text = README.read_text(encoding="utf-8")
    section = text.split(f"\n## {title}\n", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```bash\n(.*?)```", section, flags=re.DOTALL)
    return [shlex.split(line) for block in blocks for line in block.splitlines() if line.startswith("sdgdepth ")]


def test_every_reproduce_command_parses():
    commands = _section_commands("Reproduce the paper")
    names = [c[1] for c in commands]
    assert (names.count("prepare"), names.count("infer"), names.count("score")) == (3, 3, 5)
    for words in commands:
        command = main.commands[words[1]]
        options = {opt: param for param in command.params if isinstance(param, click.Option) for opt in param.opts}
        args = iter(words[2:])
        for word in args:
            if not word.startswith("--"):
                continue
            assert word in options, f"{words[1]} has no option {word}"
            param = options[word]
            if not param.is_flag:
                value = next(args)
                if isinstance(param.type, click.Choice):
                    assert value in param.type.choices, f"{word} {value}"
        if words[1] == "score":
            assert words[words.index("--protocol") + 1] == "paper"
        if words[1] == "infer":
            assert words[words.index("--preset") + 1] == "official" and "--weights" in words
