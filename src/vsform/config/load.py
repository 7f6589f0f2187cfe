"""Loading scenario files: YAML (duplicate keys refused) or TOML, validated into a :class:`Scenario`.

A syntax error names the file and gives the line and column, then the line itself and a caret under
the place, each on its own line. A file of another kind (a sweep or a tuning file given where a scenario
is expected, or the other way round) is named as such (:func:`file_kind`, :func:`expect_kind`).
"""

from __future__ import annotations

import re
import tomllib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml
from pydantic import ValidationError

from vsform.config.overrides import _blame, apply_overrides, trace_overrides
from vsform.config.scenario import MAX_FILE_BYTES, Scenario
from vsform.config.validation import format_validation_error
from vsform.errors import ExpressionError, ScenarioError

# ---------------------------------------------------------------------------------------------------
# Loading
# ---------------------------------------------------------------------------------------------------


def scenario_from_dict(data: Any, source: str = "<scenario>", overrides: Sequence[str] = ()) -> Scenario:
    """Validate plain data into a :class:`Scenario`, after applying ``--set``-style ``overrides``.

    Raises
    ------
    ScenarioError
        Naming ``source``, the field path, the rule and what was received (and the override, if one
        set the field).
    """
    if not isinstance(data, dict):
        raise ScenarioError(f"{source}: expected a mapping of keys at the top level (name: ..., duration: ..., "
                            f"robots: ...); got {type(data).__name__ if data is not None else 'an empty file'}")
    traces = trace_overrides(data, overrides) if overrides else []
    if overrides:
        data = apply_overrides(data, overrides)
    try:
        return Scenario.model_validate(data)
    except ValidationError as exc:
        raise ScenarioError(_blame(format_validation_error(exc, source, data=data), overrides, source,
                                   traces)) from None
    except ExpressionError as exc:
        raise ScenarioError(f"{source}: {exc}") from None


class _UniqueKeyLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that refuses a key repeated in one mapping (PyYAML silently keeps the last)."""


def _construct_unique_mapping(loader: _UniqueKeyLoader, node: yaml.MappingNode, deep: bool = False) -> Any:
    seen: dict[Any, int] = {}
    for key_node, _ in node.value:
        if key_node.tag == "tag:yaml.org,2002:merge":
            continue
        key = loader.construct_object(key_node, deep=True)
        try:
            first = seen.setdefault(key, key_node.start_mark.line + 1)
        except TypeError:  # an unhashable key: construct_mapping reports it
            continue
        if first != key_node.start_mark.line + 1:
            raise yaml.constructor.ConstructorError(
                None, None, f"found the key {key!r} twice (first on line {first}); give each key once",
                key_node.start_mark)
    return loader.construct_mapping(node, deep=deep)


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_unique_mapping)


def read_scenario_data(path: str | Path) -> dict[str, Any]:
    """The plain data of a YAML (``.yaml``/``.yml``) or TOML (``.toml``) scenario file, not yet validated.

    Raises
    ------
    ScenarioError
        If the file is missing, unreadable, too large or not valid YAML/TOML.
    """
    p = Path(path)
    source = str(path)
    if p.suffix.lower() not in (".yaml", ".yml", ".toml"):
        raise ScenarioError(f"{source}: expected a .yaml, .yml or .toml file; got the suffix {p.suffix or '(none)'!r}")
    try:
        size = p.stat().st_size
        if p.is_dir():
            raise ScenarioError(f"{source}: is a directory, not a scenario file")
        if size > MAX_FILE_BYTES:
            raise ScenarioError(f"{source}: file too large ({size} bytes; at most {MAX_FILE_BYTES})")
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ScenarioError(f"{source}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"{source}: cannot read: {exc}") from None
    if p.suffix.lower() == ".toml":
        try:
            data: Any = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ScenarioError(_toml_error_text(source, text, exc)) from None
    else:
        try:
            loader = _UniqueKeyLoader(text)  # a SafeLoader subclass: no Python objects
            try:
                data = loader.get_single_data()
            finally:
                loader.dispose()
        except yaml.YAMLError as exc:
            raise ScenarioError(_yaml_error_text(source, text, exc)) from None
    if not isinstance(data, dict):
        raise ScenarioError(f"{source}: expected a mapping of keys at the top level (name: ..., duration: ..., "
                            f"robots: ...); got {type(data).__name__ if data is not None else 'an empty file'}")
    return data


def _excerpt(text: str, line: int, column: int, width: int = 100) -> list[str]:
    """The 0-based ``line`` of ``text`` and a caret under its 0-based ``column``, indented (tabs shown as
    spaces so the caret stays under its character; a long line cut around the column)."""
    lines = text.splitlines()
    if not 0 <= line < len(lines):
        return []
    shown = lines[line].replace("\t", " ")
    column = max(0, min(column, len(shown)))
    start = max(0, column - width // 2) if len(shown) > width else 0
    cut = shown[start:start + width]
    prefix = "..." if start > 0 else ""
    suffix = "..." if start + width < len(shown) else ""
    return [f"    {prefix}{cut}{suffix}", "    " + " " * (len(prefix) + column - start) + "^"]


def _where(line: int, column: int) -> str:
    return f"  at line {line + 1}, column {column + 1}:"


def _yaml_error_text(source: str, text: str, exc: yaml.YAMLError) -> str:
    """``SOURCE: invalid YAML: PROBLEM``, then the line and column, the line and a caret, on their own lines."""
    problem = getattr(exc, "problem", None)
    mark = getattr(exc, "problem_mark", None)
    if problem is None:  # a YAMLError without a position
        return f"{source}: invalid YAML: {' '.join(str(exc).split())}"
    head = f"{source}: invalid YAML: {problem}"
    context = getattr(exc, "context", None)
    context_mark = getattr(exc, "context_mark", None)
    if context:
        on = (f" on line {context_mark.line + 1}" if context_mark is not None and mark is not None
              and context_mark.line != mark.line else "")
        head += f" ({context}{on})"
    if mark is None:
        return head
    return "\n".join([head, _where(mark.line, mark.column), *_excerpt(text, mark.line, mark.column)])


def _toml_error_text(source: str, text: str, exc: tomllib.TOMLDecodeError) -> str:
    """As :func:`_yaml_error_text`, for TOML (tomllib gives the position at the end of its message)."""
    message = str(exc)
    m = re.search(r"\s*\(at line (\d+), column (\d+)\)\s*$", message)
    if m is None:
        return f"{source}: invalid TOML: {message}"
    line, column = int(m.group(1)) - 1, int(m.group(2)) - 1
    return "\n".join([f"{source}: invalid TOML: {message[:m.start()]}", _where(line, column),
                      *_excerpt(text, line, column)])


FileKind = str
"""One of ``"scenario"``, ``"sweep"``, ``"tuning"`` or ``"unknown"``."""

_COMMANDS = {"scenario": "vsform run", "sweep": "vsform sweep", "tuning": "vsform tune"}


def file_kind(data: Any) -> FileKind:
    """What a file's top-level keys say it is: a scenario (``robots``, or ``formation``: robots generated
    instead of listed), a tuning file (``base`` with ``gains`` or ``objective``), a sweep file (``base``
    otherwise), or ``"unknown"``."""
    if not isinstance(data, dict):
        return "unknown"
    robots = "robots" in data or "formation" in data
    if "base" in data and not robots:
        return "tuning" if ("gains" in data or "objective" in data) else "sweep"
    if robots:
        return "scenario"
    return "unknown"


def expect_kind(data: Any, source: str, wanted: FileKind) -> None:
    """Raise a :class:`ScenarioError` that says what the file is, if it is a scenario, a sweep or a tuning
    file other than ``wanted`` (an ``"unknown"`` file is left to the schema's own messages)."""
    kind = file_kind(data)
    if kind in ("unknown", wanted):
        return
    article = {"scenario": "a scenario", "sweep": "a sweep file", "tuning": "a tuning file"}
    message = f"{source}: this is {article[kind]}, not {article[wanted]}: run it with `{_COMMANDS[kind]} {source}`"
    if wanted in ("sweep", "tuning") and kind == "scenario":
        message += (f"; {article[wanted]} names a scenario as its base (base: {Path(source).name}) and adds what "
                    f"varies (see `{_COMMANDS[wanted]} --help`)")
    raise ScenarioError(message)


def load_scenario(path: str | Path, overrides: Sequence[str] = ()) -> Scenario:
    """Read a scenario from a YAML (``.yaml``/``.yml``) or TOML (``.toml``) file.

    Parameters
    ----------
    path : the file
    overrides : ``key.path=value`` texts applied before validation (as ``vsform run --set``)

    Raises
    ------
    ScenarioError
        If the file is missing, unreadable, not valid YAML/TOML, or does not satisfy the schema.
    """
    data = read_scenario_data(path)
    expect_kind(data, str(path), "scenario")
    return scenario_from_dict(data, str(path), overrides)


