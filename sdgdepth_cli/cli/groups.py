"""Option groups: a frozen dataclass whose fields are options of a command, handed to it as one parameter.

Each field of a group is one click option, described by its metadata: ``flag`` (the long name
without its dashes; ``on/off`` for a pair), ``help``, and optionally ``aliases`` (short names),
``click`` (further :func:`click.option` settings: type, callback, metavar, ...) and ``text`` (how a
value is written on the command line, for an option whose callback parses it). The option's
default is the field's, handed to click as the command line writes it, so it is written once; a
boolean field with one flag is a flag that gives the other value. :func:`option` makes such
fields, and :class:`~sdgdepth_cli.model.ablation.Ablation`'s carry the same metadata. A group
checks itself in ``__post_init__``, so a command receives checked parts, each of which names
where every one of its options goes.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import MISSING, Field, field, fields
from typing import Any, TypeVar

import click

F = TypeVar("F", bound=Callable[..., Any])


def option(flag: str, *, help: str | None, default: Any = MISSING, text: Callable[[Any], Any] | None = None,
           aliases: tuple[str, ...] = (), **settings: Any) -> Any:
    """A field of an option group that is the option ``--flag`` (required without a ``default``);
    ``settings`` go to :func:`click.option`."""
    return field(default=default, metadata={"flag": flag, "help": help, "text": text, "aliases": aliases,
                                            "click": settings})


class FieldOption(click.Option):
    """A click option that sets the field ``source`` of the option group ``group``."""

    def __init__(self, *args: Any, group: type, source: Field[Any], **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.group, self.source = group, source


def command_line_default(source: Field[Any]) -> Any:
    """The default of the field ``source`` as the command line writes it (None: it has none)."""
    if source.default is MISSING:
        return None
    text = source.metadata.get("text")
    return text(source.default) if text else source.default


def field_option(group: type, source: Field[Any], name: str) -> Callable[[F], F]:
    """The click option of the field ``source`` of ``group``, passing its value as parameter ``name``."""
    meta = source.metadata
    settings = dict(meta.get("click", {}))
    default = command_line_default(source)
    one_flag = isinstance(source.default, bool) and "/" not in meta["flag"]
    if one_flag:
        settings.update(is_flag=True, flag_value=not source.default)
    shown = default not in (None, "", ())
    if default is not None and default != ():
        settings["default"] = default
    settings.setdefault("show_default", shown and not one_flag)
    settings.setdefault("required", source.default is MISSING)
    flags = "/".join(f"--{part}" for part in meta["flag"].split("/"))
    return click.option(flags, *meta.get("aliases", ()), name, cls=FieldOption, group=group, source=source,
                        help=meta["help"], **settings)


def option_group(group: type, name: str) -> Callable[[F], F]:
    """One option per field of the frozen dataclass ``group`` on a command, which receives them as
    one ``group``, its parameter ``name``; a group refused by its ``__post_init__`` stops the command
    before it starts (the groups of the decorators above first)."""
    sources = fields(group)

    def decorate(command: F) -> F:
        @functools.wraps(command)
        def with_group(*args: Any, **kwargs: Any) -> Any:
            values = {source.name: kwargs.pop(f"{name}__{source.name}") for source in sources}
            return command(*args, **kwargs, **{name: group(**values)})

        for source in reversed(sources):  # click lists the options of a command bottom-up
            with_group = field_option(group, source, f"{name}__{source.name}")(with_group)
        return with_group  # type: ignore[return-value]

    return decorate
