"""How ``vsform --help`` and each command's help read: commands in the order a user meets them, plain
metavariables (``FILE``, ``DIR``, ``N``; no ``<bool>``, ``<list[str]>`` or ``{file}``), paragraphs
wrapped by the terminal rather than by the source's line breaks."""

from __future__ import annotations

import inspect
from typing import Any

import typer.core

ORDER = ("new", "check", "run", "plot", "animate", "report", "paper", "sweep", "tune", "launch")
"""The commands, in the order a user meets them (others follow, alphabetically)."""


def _paragraphs(text: str | None) -> str | None:
    """Each paragraph of a docstring on one line (blank lines keep paragraphs apart; a paragraph whose
    lines start with a space or a bullet keeps its breaks)."""
    if not text:
        return text
    out = []
    for para in inspect.cleandoc(text).split("\n\n"):
        lines = para.split("\n")
        if len(lines) > 1 and any(line.startswith((" ", "- ", "* ")) for line in lines[1:]):
            out.append(para)
        else:
            out.append(" ".join(line.strip() for line in lines))
    return "\n\n".join(out)


def _no_type(ctx: Any = None) -> None:
    return None


def _plain_metavars(params: list[Any]) -> list[Any]:
    """Give every parameter a metavariable a user reads: none for a flag (not ``<bool>``), the name in
    capitals for an argument or option that has none (not ``<path>``, ``<list[str]>``, ``{file}``)."""
    for p in params:
        if p.param_type_name == "argument" and "display_type_rich" not in vars(p):
            p.display_type_rich = _no_type  # the name says what it is: not "FILE <path>"
        if p.metavar is not None:
            continue
        if p.param_type_name == "option" and (getattr(p, "is_flag", False) or getattr(p, "count", False)):
            p.metavar = ""  # a flag takes no value: show none
        else:
            p.metavar = (p.name or "value").upper()
    return params


class Command(typer.core.TyperCommand):
    """A command whose help has no Python type placeholders and no hard line breaks inside paragraphs."""

    def tidy(self) -> None:
        self.help = _paragraphs(self.help)
        if self.short_help:
            self.short_help = _paragraphs(self.short_help)

    def get_params(self, ctx: Any) -> list[Any]:
        return _plain_metavars(super().get_params(ctx))

    def collect_usage_pieces(self, ctx: Any) -> list[str]:
        pieces = [self.options_metavar] if self.options_metavar else []
        for p in self.get_params(ctx):
            if p.param_type_name == "argument":
                name = p.metavar or (p.name or "ARG").upper()
                if p.nargs != 1:
                    name += "..."
                pieces.append(name if p.required else f"[{name}]")
        return pieces


class Group(typer.core.TyperGroup):
    """The root command: subcommands listed in :data:`ORDER`, each a :class:`Command`."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.help = _paragraphs(self.help)
        for cmd in self.commands.values():
            if type(cmd) is typer.core.TyperCommand:
                cmd.__class__ = Command  # same state, tidier help (commands registered without cls= too)
            if isinstance(cmd, Command):
                cmd.tidy()

    def get_params(self, ctx: Any) -> list[Any]:
        return _plain_metavars(super().get_params(ctx))

    def list_commands(self, ctx: Any) -> list[str]:
        names = list(super().list_commands(ctx))
        rank = {name: k for k, name in enumerate(ORDER)}
        return sorted(names, key=lambda n: (rank.get(n, len(ORDER)), n))
