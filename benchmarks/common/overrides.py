"""``--set FIELD=VALUE``: a preset's config with some fields changed, for benchmarks that compare
variants of one network."""

from __future__ import annotations

import ast
from dataclasses import fields, replace

from sdgdepth_cli.model.config import ModelConfig


def parse_override(text: str) -> tuple[str, object]:
    """``name=value`` -> (name, python value); ``a,b`` becomes a tuple."""
    name, _, raw = text.partition("=")
    value = ast.literal_eval(raw if "," not in raw else f"({raw},)")
    return name, value


def with_overrides(config: ModelConfig, texts: list[str]) -> ModelConfig:
    """``config`` with each ``field=value`` of ``texts`` applied; ``prior.field=value`` sets a
    field of a nested config. ValueError naming an unknown field."""
    for text in texts:
        name, value = parse_override(text)
        outer, _, inner = name.partition(".")
        if outer not in {f.name for f in fields(config)}:
            raise ValueError(f"unknown config field: {outer}")
        if inner:
            nested = getattr(config, outer)
            if nested is None or inner not in {f.name for f in fields(nested)}:
                raise ValueError(f"unknown config field: {name}")
            value = replace(nested, **{inner: value})
        config = replace(config, **{outer: value})
    return config
