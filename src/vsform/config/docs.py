"""``docs/scenario.md`` generated from the scenario schema: every key, its type, unit and default.

Run ``python -m vsform.config.docs`` after changing the schema (``--check`` exits 1 when the file is stale;
the test suite runs that check). The text comes from the pydantic models of :mod:`vsform.config.scenario`
and from the field descriptions, whose trailing ``[unit]`` is the unit column.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import typing
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel
from pydantic_core import PydanticUndefined

from vsform.config import scenario as sc_mod
from vsform.config.network import Channel
from vsform.expr import ALLOWED_FUNCTIONS
from vsform.io import atomic_path

DOC_PATH = Path(__file__).resolve().parents[3] / "docs" / "scenario.md"

_VALIDATOR_NAMES = {
    "_real": "number",
    "_int": "integer",
    "_expr": "number or expression in t",
    "_const": "number or constant expression",
    "_robot_ref": "robot (number or name)",
}
_UNIT = re.compile(r"\s*\[([^\[\]]+)\]")


def _validator_name(ann: Any) -> str | None:
    if typing.get_origin(ann) is not Annotated:
        return None
    for meta in typing.get_args(ann)[1:]:
        func = getattr(meta, "func", None)
        name = getattr(func, "__name__", None)
        if name in _VALIDATOR_NAMES and getattr(func, "__module__", "") == sc_mod.__name__:
            return _VALIDATOR_NAMES[name]
    return None


def _anchor(model: type[BaseModel]) -> str:
    return model.__name__.lower()


def type_text(ann: Any, models: list[type[BaseModel]] | None = None) -> str:
    """A reader's name for an annotation (``number``, ``[number, number]``, ``list of Edge``...).

    Models met on the way are appended to ``models`` (to give them sections of their own).
    """
    named = _validator_name(ann)
    if named is not None:
        return named
    while typing.get_origin(ann) is Annotated:
        ann = typing.get_args(ann)[0]
    origin = typing.get_origin(ann)
    args = typing.get_args(ann)
    if ann is type(None):
        return "null"
    if isinstance(ann, type) and issubclass(ann, BaseModel):
        if models is not None and ann not in models:
            models.append(ann)
        return f"[{ann.__name__}](#{_anchor(ann)})"
    if origin in (typing.Union, getattr(__import__("types"), "UnionType", None)):
        parts = [type_text(a, models) for a in args if a is not type(None)]
        out = " or ".join(parts)
        return out + " or null" if type(None) in args else out
    if origin is Literal:
        return " \\| ".join(json.dumps(a) for a in args)
    if origin is tuple:
        if args and args[-1] is Ellipsis:
            return f"list of {type_text(args[0], models)}"
        return "[" + ", ".join(type_text(a, models) for a in args) + "]"
    if origin in (list, typing.Sequence, __import__("collections.abc").abc.Sequence):
        return f"list of {type_text(args[0], models)}" if args else "list"
    if origin is dict:
        return f"mapping of {type_text(args[0], models)} to {type_text(args[1], models)}" if args else "mapping"
    plain = {float: "number", int: "integer", str: "text", bool: "true/false"}
    return plain.get(ann, getattr(ann, "__name__", str(ann)))


def _flow(value: Any) -> str:
    """A default as a reader would write it in YAML flow style."""
    if isinstance(value, BaseModel):
        value = value.model_dump(mode="json")
    if isinstance(value, tuple):
        value = list(value)
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k}: {_flow(v)}" for k, v in value.items()) + "}"
    if isinstance(value, list):
        return "[" + ", ".join(_flow(v) for v in value) + "]"
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)
    return repr(value)


def _field_type_text(field: Any) -> str:
    """The type of a field; pydantic moves a top-level ``Annotated`` validator into ``field.metadata``."""
    for meta in field.metadata:
        func = getattr(meta, "func", None)
        name = getattr(func, "__name__", None)
        if name in _VALIDATOR_NAMES and getattr(func, "__module__", "") == sc_mod.__name__:
            base = _VALIDATOR_NAMES[name]
            args = typing.get_args(field.annotation)
            return base + " or null" if type(None) in args else base
    return type_text(field.annotation)


def _channel_keys() -> set[str]:

    return set(Channel.model_fields)


def _default_text(field: Any) -> str:
    if field.is_required():
        return "**required**"
    if field.default_factory is not None:
        value = field.default_factory()
    elif field.default is PydanticUndefined:
        return ""
    else:
        value = field.default
    if isinstance(value, BaseModel) and value == type(value).model_construct():
        return "see its section"
    if isinstance(value, BaseModel):
        dumped = {k: v for k, v in value.model_dump(mode="json").items() if v is not None}
        return f"`{_flow(dumped)}`"
    return f"`{_flow(value)}`"


def split_unit(description: str | None) -> tuple[str, str]:
    """``"mass m_i [kg] (default 1)"`` -> (``"mass m_i (default 1)"``, ``"kg"``); ``[-]`` means dimensionless."""
    text = description or ""
    units = [m for m in _UNIT.finditer(text) if not m.group(1).strip().isdigit()]
    if not units:
        return text, ""
    m = units[-1]
    unit = m.group(1).strip()
    rest = (text[: m.start()] + text[m.end():]).strip()
    return rest, "1 (dimensionless)" if unit == "-" else unit


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ") if "\\|" not in text else text.replace("\n", " ")


def _paths(root: type[BaseModel]) -> dict[type[BaseModel], list[str]]:
    """For every model reachable from ``root``, the key paths where it appears (``robots[].gains``)."""
    found: dict[type[BaseModel], list[str]] = {root: [""]}
    queue: list[tuple[type[BaseModel], str]] = [(root, "")]
    while queue:
        model, prefix = queue.pop(0)
        for key, field in model.model_fields.items():
            for sub, suffix in _models_in(field.annotation):
                path = f"{prefix}.{key}{suffix}" if prefix else f"{key}{suffix}"
                if sub not in found:
                    found[sub] = []
                    queue.append((sub, path))
                if path not in found[sub]:
                    found[sub].append(path)
    return found


def _models_in(ann: Any, suffix: str = "") -> list[tuple[type[BaseModel], str]]:
    while typing.get_origin(ann) is Annotated:
        ann = typing.get_args(ann)[0]
    if isinstance(ann, type) and issubclass(ann, BaseModel):
        return [(ann, suffix)]
    origin = typing.get_origin(ann)
    out: list[tuple[type[BaseModel], str]] = []
    for a in typing.get_args(ann):
        if a is Ellipsis:
            continue
        inner = "[]" if origin in (list, tuple) or str(origin).endswith("Sequence") else ""
        out += _models_in(a, suffix + inner)
    return out


def scenario_reference() -> str:
    """The text of ``docs/scenario.md``."""
    root = sc_mod.Scenario
    paths = _paths(root)
    out = [
        "# Scenario files: every key",
        "",
        "<!-- Generated from the schema in src/vsform/scenario.py by `python -m vsform.config.docs`; do not edit. -->",
        "",
        "A scenario is a YAML (`.yaml`, `.yml`) or TOML (`.toml`) file; `vsform new FILE` writes a commented",
        "starter, `examples/scenarios/` has one commented file per feature and `scenarios/` the shipped cases.",
        "Unknown keys are errors (the message suggests the nearest known key); every error names the file,",
        "the field path, the rule and the value received.",
        "",
        "- **number**: `2.5`, `-1`, `1.0e-9`, or a constant expression such as `\"pi/3\"` (evaluated once).",
        "- **number or expression in t**: a number or text such as `\"0.2*sin(t)\"`; `t` is time [s]. Allowed:",
        "  numbers, `t`, `pi`, `e`, `+ - * / **` (constant exponents), parentheses and "
        + ", ".join(f"`{f}`" for f in ALLOWED_FUNCTIONS) + ".",
        "  Nothing else (names, attributes, strings, lambdas, comprehensions) is accepted; nothing is evaluated",
        "  as Python. Derivatives are taken symbolically (at a kink of `abs`, the derivative almost everywhere).",
        "  Each must be defined and finite, with the derivatives the laws take, over the whole run [0, duration]:",
        "  `1/(3 - t)` in a 40 s run is refused, naming the field and t = 3 s.",
        "- **number or constant expression**: the same without `t`; kept as written in the resolved scenario.",
        "- **robot (number or name)**: `2` (1-based) or the robot's `name` (default names `r1`, `r2`, ...).",
        "- **list of X**: a YAML list; in messages, items are numbered from 1 (`robots[2]` is the second robot).",
        "",
        "On the command line, `--set key.path=value` changes a field before validation (the same rules apply):",
        "`--set duration=20`, `--set 'robots[2].gains.c_x=3'`, `--set 'robots[scout].mass=2.5'` (a robot by its name),",
        "`--set 'robots[1].pose=[0, 0, pi/2]'`, `--set 'graph={topology: ring}'`, `--set 'perturbations=[]'`",
        "(quote what has brackets or spaces: shells expand or split them).",
        "Values are YAML; a text field takes the text as written. An index one past the end appends an item.",
        "",
        "Units: `1 (dimensionless)` marks a pure number; an empty unit cell means none applies.",
        "",
    ]
    for model, where in paths.items():
        title = "the top level" if where == [""] else ", ".join(f"`{w}`" for w in where)
        out.append(f"## {model.__name__}")
        out.append("")
        out.append(f'<a id="{_anchor(model)}"></a>Where: {title}.')
        out.append("")
        doc = " ".join((model.__doc__ or "").strip().split("\n\n")[0].split())
        if doc:
            out.append(doc)
            out.append("")
        out.append("| key | type | unit | default | description |")
        out.append("|---|---|---|---|---|")
        for key, field in model.model_fields.items():
            desc, unit = split_unit(field.description)
            bounds = []
            for meta in field.metadata:
                for attr, sym in (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<="), ("min_length", "at least")):
                    v = getattr(meta, attr, None)
                    if v is not None:
                        bounds.append(f"{sym} {v:g}" if attr != "min_length" else f"{sym} {v} item(s)")
            kind = _field_type_text(field)
            if bounds:
                kind += " (" + ", ".join(bounds) + ")"
            default = _default_text(field)
            if model.__name__ == "LinkChannel" and key in _channel_keys():
                default = "the network's"  # keys not given keep the network's value (LinkChannel's doc)
            out.append(f"| `{key}` | {_cell(kind)} | {_cell(unit)} | {_cell(default)} | {_cell(desc)} |")
        out.append("")
    return "\n".join(out).rstrip() + "\n"


def main(argv: list[str] | None = None) -> int:
    """Write (or with ``--check`` compare) docs/scenario.md. Exit 1 when ``--check`` finds it stale."""
    parser = argparse.ArgumentParser(prog="python -m vsform.config.docs", description=__doc__.splitlines()[0])
    parser.add_argument("path", nargs="?", type=Path, default=DOC_PATH, help="the file (default docs/scenario.md)")
    parser.add_argument("--check", action="store_true", help="only compare; exit 1 if the file is stale")
    args = parser.parse_args(argv)
    text = scenario_reference()
    if args.check:
        current = args.path.read_text(encoding="utf-8") if args.path.exists() else ""
        if current != text:
            print(f"{args.path} is stale: run `python -m vsform.config.docs`", file=sys.stderr)
            return 1
        print(f"{args.path} is up to date")
        return 0

    with atomic_path(args.path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    print(f"wrote {args.path}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
