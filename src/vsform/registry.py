"""Where vsform finds a user's own law, plant, reference and run metric by the key a scenario names.

Four groups, each an entry-point group of the same name, so that an installed package extends vsform
without vsform knowing it::

    [project.entry-points."vsform.laws"]
    vd-cos = "mylab.laws:VdCosLaw"

or registered from Python, for this process only::

    vsform.register("vsform.laws", "vd-cos", VdCosLaw)

What a group's entries are is defined in :mod:`vsform.core.extension` (the protocols); this module only
keeps names. A registered entry is a *factory*: called with a scenario's ``parameters`` as keyword
arguments it returns the object (a class whose ``__init__`` takes the parameters is the usual form).

:func:`origin` says where an entry came from: a process that starts other processes (``vsform launch``)
can hand them only what they can find themselves, i.e. entries of installed entry points.
"""

from __future__ import annotations

import difflib
import importlib
import inspect
import sys
import typing
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any, Literal

import pydantic

from vsform.errors import ScenarioError, short_repr

LAWS = "vsform.laws"
PLANTS = "vsform.plants"
REFERENCES = "vsform.references"
METRICS = "vsform.metrics"
GROUPS = (LAWS, PLANTS, REFERENCES, METRICS)

_WHAT = {LAWS: "control law", PLANTS: "plant", REFERENCES: "reference", METRICS: "run metric"}
Origin = Literal["entry point", "python"]
RESERVED = {LAWS: frozenset({"kinematic", "dynamic", "paper"}), PLANTS: frozenset({"ideal", "mujoco"}),
            REFERENCES: frozenset({"unicycle", "path"}), METRICS: frozenset()}
"""The paper's own keys (the scenario's ``law``, ``plant.type``, ``reference.type``): never registered."""


@dataclass(frozen=True)
class Entry:
    """A registered factory, its key and where it came from (``value``: 'module:attr' of an entry point)."""

    group: str
    key: str
    factory: Callable[..., Any]
    origin: Origin
    value: str = ""


_registered: dict[str, dict[str, Entry]] = {g: {} for g in GROUPS}
_entry_points: dict[str, dict[str, metadata.EntryPoint]] | None = None


def _check_group(group: str) -> None:
    if group not in GROUPS:
        raise ScenarioError(f"registry: unknown group {group!r}; expected one of {', '.join(GROUPS)}")


def register(group: str, key: str, factory: Callable[..., Any], *, replace: bool = False,
             origin: Origin = "python") -> Callable[..., Any]:
    """Register ``factory`` under ``key`` in ``group`` (this process only; see the module docstring).

    A key already taken raises unless ``replace``; the paper's own keys (:data:`RESERVED`) cannot be taken.
    Returns ``factory``.
    """
    _check_group(group)
    if not isinstance(key, str) or not key or not key.replace("-", "").replace("_", "").replace(".", "").isalnum():
        raise ScenarioError(f"registry: {_WHAT[group]} key: expected letters, digits, '-', '_' or '.'; got {key!r}")
    if not callable(factory):
        raise ScenarioError(f"registry: {_WHAT[group]} {key!r}: expected a class or a callable; got {factory!r}")
    if key in RESERVED[group]:
        raise ScenarioError(f"registry: {key!r} is vsform's own {_WHAT[group]} and cannot be replaced")
    old = _registered[group].get(key)
    if old is not None and not replace and old.factory is not factory:
        raise ScenarioError(f"registry: {_WHAT[group]} {key!r} is already registered ({old.origin}); "
                            "pass replace=True to replace it")
    _registered[group][key] = Entry(group, key, factory, origin)
    return factory


def unregister(group: str, key: str) -> None:
    """Forget a key registered from Python (tests, notebooks)."""
    _check_group(group)
    entry = _registered[group].get(key)
    if entry is not None and entry.origin == "python":
        del _registered[group][key]


def _installed() -> dict[str, dict[str, metadata.EntryPoint]]:
    global _entry_points
    if _entry_points is None:
        found: dict[str, dict[str, metadata.EntryPoint]] = {g: {} for g in GROUPS}
        for group in GROUPS:
            for ep in metadata.entry_points(group=group):
                found[group].setdefault(ep.name, ep)
        _entry_points = found
    return _entry_points


def keys(group: str) -> list[str]:
    """Every key of ``group``: vsform's own, registered from Python and installed entry points."""
    _check_group(group)
    return sorted(set(_registered[group]) | set(_installed()[group]))


def lookup(group: str, key: str, where: str = "") -> Entry:
    """The entry of ``key``; a :class:`ScenarioError` naming ``where`` and the known keys if there is none,
    or if its entry point cannot be loaded (with the cause)."""
    _check_group(group)
    entry = _registered[group].get(key)
    if entry is not None:
        return entry
    ep = _installed()[group].get(key)
    prefix = f"{where}: " if where else ""
    if ep is None:
        names = [*(sorted(RESERVED[group]) if group != LAWS else []), *keys(group)]
        close = difflib.get_close_matches(str(key), names, n=1, cutoff=0.6)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise ScenarioError(
            f"{prefix}no {_WHAT[group]} is registered as {key!r}{hint}; known: {', '.join(names) or 'none'}. "
            "Register one with "
            f"vsform.register({group!r}, {key!r}, factory) (on the command line: vsform --import FILE.py that does) "
            f"or an entry point in the group {group!r} (docs/extending.md)")
    try:
        factory = ep.load()
    except Exception as exc:
        raise ScenarioError(f"{prefix}the {_WHAT[group]} {key!r} (entry point {ep.value}) cannot be loaded: "
                            f"{type(exc).__name__}: {exc}") from exc
    entry = Entry(group, key, factory, "entry point", ep.value)
    _registered[group][key] = entry
    return entry


def refresh() -> None:
    """Read the installed entry points again (after installing a package in a running process)."""
    global _entry_points
    _entry_points = None
    for group in GROUPS:  # entries loaded from entry points are looked up again (the package may have changed)
        for key in [k for k, e in _registered[group].items() if e.origin == "entry point"]:
            del _registered[group][key]


def _parameter_model(factory: Callable[..., Any], name: str) -> type[pydantic.BaseModel] | None:
    """A pydantic model of ``factory``'s keyword parameters (annotations and defaults), or None when its
    signature cannot be read or takes ``**kwargs`` (then the parameters are passed as they are)."""
    try:
        sig = inspect.signature(factory)
    except (TypeError, ValueError):
        return None
    try:
        hints = typing.get_type_hints(factory.__init__ if inspect.isclass(factory) else factory)
    except Exception:
        hints = {}
    fields: dict[str, Any] = {}
    for p in sig.parameters.values():
        if p.kind is p.VAR_KEYWORD:
            return None
        if p.kind in (p.VAR_POSITIONAL, p.POSITIONAL_ONLY):
            continue
        fields[p.name] = (hints.get(p.name, Any), ... if p.default is p.empty else p.default)
    return pydantic.create_model(  # type: ignore[call-overload,no-any-return]
        f"{name}Parameters", __config__=pydantic.ConfigDict(extra="forbid", arbitrary_types_allowed=True),
        **fields)


def instantiate(group: str, key: str, parameters: Mapping[str, Any] | None, where: str) -> Any:
    """The object of ``key`` built with ``parameters``: checked against the factory's signature first,
    so a misspelt or mistyped parameter is a :class:`ScenarioError` naming ``where.parameters.NAME``."""
    entry = lookup(group, key, f"{where}.type")
    params = dict(parameters or {})
    model = _parameter_model(entry.factory, key.replace("-", "_").replace(".", "_"))
    if model is not None:
        try:
            params = dict(model.model_validate(params))
        except pydantic.ValidationError as exc:
            err = exc.errors()[0]
            loc = ".".join(str(x) for x in err["loc"])
            what = "unknown parameter" if err["type"] == "extra_forbidden" else err["msg"]
            takes = ", ".join(model.model_fields) or "no parameters"
            raise ScenarioError(f"{where}.parameters.{loc}: {what}; got {short_repr(err.get('input'))} (the "
                                f"{_WHAT[group]} {key!r} takes: {takes})") from None
    try:
        return entry.factory(**params)
    except (TypeError, ValueError) as exc:
        raise ScenarioError(f"{where}.parameters: the {_WHAT[group]} {key!r} refused them: {exc}") from None


def import_extension(name: str) -> Any:
    """Import a module by name (``mylab.laws``) or a Python file (``laws.py``) for the registrations it makes
    (``vsform --import``). A file's folder goes first on ``sys.path`` and the file is imported by its stem,
    so processes started from this one (a sweep's spawned workers) import it by the same name.

    Raises
    ------
    ScenarioError
        Naming it: not found, or what its import raised (type and message, one line).
    """
    path = Path(name)
    module = name
    if name.endswith(".py"):
        if not path.is_file():
            raise ScenarioError(f"--import {name}: no such file")
        folder = str(path.resolve().parent)
        if folder not in sys.path:
            sys.path.insert(0, folder)
        module = path.stem
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as exc:
        if exc.name == module or (exc.name and module.startswith(exc.name + ".")):
            raise ScenarioError(f"--import {name}: no module named {module!r} (a module on sys.path, or a .py "
                                "file)") from None
        raise ScenarioError(f"--import {name}: importing it failed: {type(exc).__name__}: {exc}") from None
    except Exception as exc:
        text = " ".join(str(exc).split())
        raise ScenarioError(f"--import {name}: importing it failed: {type(exc).__name__}: {text}") from None
