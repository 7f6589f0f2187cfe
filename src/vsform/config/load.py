"""Loading scenario files: YAML (duplicate keys refused) or TOML, validated into a :class:`Scenario`."""

from __future__ import annotations

import tomllib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml
from pydantic import ValidationError

from vsform.config.overrides import _blame, apply_overrides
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
    if overrides:
        data = apply_overrides(data, overrides)
    try:
        return Scenario.model_validate(data)
    except ValidationError as exc:
        raise ScenarioError(_blame(format_validation_error(exc, source, data=data), overrides, source)) from None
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
                "while constructing a mapping", node.start_mark,
                f"found the key {key!r} twice (first on line {first}); give each key once", key_node.start_mark)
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
            raise ScenarioError(f"{source}: invalid TOML: {exc}") from None
    else:
        try:
            loader = _UniqueKeyLoader(text)  # a SafeLoader subclass: no Python objects
            try:
                data = loader.get_single_data()
            finally:
                loader.dispose()
        except yaml.YAMLError as exc:
            raise ScenarioError(f"{source}: invalid YAML: {exc}".replace("\n", " ")) from None
    if not isinstance(data, dict):
        raise ScenarioError(f"{source}: expected a mapping of keys at the top level (name: ..., duration: ..., "
                            f"robots: ...); got {type(data).__name__ if data is not None else 'an empty file'}")
    return data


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
    return scenario_from_dict(read_scenario_data(path), str(path), overrides)


