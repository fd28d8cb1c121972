"""The user guide's "Reproducing the paper" commands: one chain per benchmark whose steps feed each other,
using only subcommands, options and choices that exist."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import click

from sdgdepth_cli.cli.main import main

GUIDE = Path(__file__).resolve().parents[2] / "docs" / "guide" / "reproduce.md"


def _page() -> str:
    return GUIDE.read_text(encoding="utf-8")


def _chains(section: str) -> list[list[list[str]]]:
    """The ``sdgdepth`` commands of each ``bash`` block, split into words."""
    blocks = re.findall(r"```bash\n(.*?)```", section, flags=re.DOTALL)
    return [[shlex.split(line) for line in block.splitlines() if line.startswith("sdgdepth ")] for block in blocks]


def _value(words: list[str], option: str) -> str:
    return words[words.index(option) + 1]


def test_each_benchmark_is_one_chain_prepare_infer_score():
    """One block per row of the benchmarks table, in its order: ``prepare`` takes the frames the
    row names, ``infer`` reads the manifest ``prepare`` wrote, and every ``score`` scores what
    ``infer`` wrote against that manifest."""
    section = _page()
    rows = re.findall(r"^\| (?!benchmark |---)[^|]+\| `([^`]+)`", section, flags=re.MULTILINE)
    chains = _chains(section)
    assert rows and len(chains) == len(rows)
    for frames, (prepare, infer, *scores) in zip(rows, chains):
        assert (prepare[1], infer[1]) == ("prepare", "infer") and scores
        splits = _value(prepare, "--split").split(",")
        assert {split.split("/")[-1] for split in splits} == {frames}, (frames, prepare)
        manifest = f"{_value(prepare, '--out')}/manifest.jsonl"
        assert infer[2] == manifest, f"infer reads {infer[2]}, prepare wrote {manifest}"
        for score in scores:
            assert score[1] == "score" and score[2] == _value(infer, "--out"), score
            assert _value(score, "--manifest") == manifest, score


def test_every_reproduce_command_parses():
    commands = [words for chain in _chains(_page()) for words in chain]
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
