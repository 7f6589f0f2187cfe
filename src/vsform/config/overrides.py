"""``--set key.path=value`` overrides, typed by the schema and applied before validation."""

from __future__ import annotations

import copy
import difflib
import re
import typing
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import yaml
from pydantic import BaseModel

from vsform.config.scenario import Scenario
from vsform.config.validation import _descend, _members, format_path
from vsform.errors import ScenarioError
from vsform.errors import short_repr as _short

# ---------------------------------------------------------------------------------------------------
# --set key.path=value overrides
# ---------------------------------------------------------------------------------------------------

_SEGMENT = re.compile(r"\s*(?:\.?\s*([A-Za-z_][A-Za-z0-9_]*|\d+)|\[\s*([^\[\]]+?)\s*\])\s*")


def parse_override(text: str) -> tuple[list[str | int], str]:
    """Split ``key.path=value`` into path parts and the value text.

    Path parts are keys (``graph.coupling.ct_x``), 1-based indices (``robots[2]``, ``robots.2``) and robot
    names in brackets (``robots[leader]``); indices and names are resolved against the data later.

    Raises
    ------
    ScenarioError
        If there is no ``=`` or the path is malformed.
    """
    if not isinstance(text, str) or "=" not in text:
        raise ScenarioError(f"--set {_short(text)}: expected key.path=value, e.g. --set duration=20")
    key, value = text.split("=", 1)
    key = key.strip()
    parts: list[str | int] = []
    pos = 0
    while pos < len(key):
        m = _SEGMENT.match(key, pos)
        if not m or m.end() == pos or (pos == 0 and key.startswith(".")):
            raise ScenarioError(f"--set {_short(text)}: malformed key path {key!r} at {key[pos:]!r}; "
                                "expected e.g. robots[2].gains.c_x")
        name, bracket = m.group(1), m.group(2)
        token = name if name is not None else bracket
        if token.isdigit():
            if int(token) < 1:
                raise ScenarioError(f"--set {_short(text)}: indices are 1-based; got {token}")
            parts.append(int(token))
        else:
            parts.append(token)
        pos = m.end()
    if not parts or isinstance(parts[0], int):
        raise ScenarioError(f"--set {_short(text)}: expected a key path such as duration or robots[2].pose")
    return parts, value


def _wants_text(ann: Any) -> bool:
    """Whether a field takes text as it is (names, descriptions, literals)."""
    members = _members(ann)
    return bool(members) and all(m is str or typing.get_origin(m) is Literal for m in members)


def _accepts_text(ann: Any) -> bool:
    return any(m is str for m in _members(ann))


def _coerce(value_text: str, ann: Any, where: str) -> Any:
    """The value of a ``--set``, typed by the schema: YAML for numbers/lists/mappings, text for text."""
    if ann is not None and _wants_text(ann):
        return value_text.strip()
    try:
        value = yaml.safe_load(value_text) if value_text.strip() else None
    except yaml.YAMLError as exc:
        raise ScenarioError(f"{where}: invalid value: {exc}".replace("\n", " ")) from None
    if ann is not None and _accepts_text(ann) and (value is None or isinstance(value, bool)) and value_text.strip():
        return value_text.strip()
    return value


@dataclass(frozen=True)
class OverrideTrace:
    """Where one ``--set`` landed: its text, the path it set as messages write it (``robots[4].pose``,
    1-based, names resolved), and the first item or mapping it created, if it added one (``robots[4]``
    for an appended robot; ``network`` when the scenario had none)."""

    text: str
    path: str
    added: str | None = None


def trace_overrides(
    data: dict[str, Any], overrides: Sequence[str], model: type[BaseModel] | None = None
) -> list[OverrideTrace]:
    """Where each of ``overrides`` lands in ``data`` (see :class:`OverrideTrace`); raises as
    :func:`apply_overrides` does."""
    return _apply(data, overrides, model)[1]


def apply_overrides(
    data: dict[str, Any], overrides: Sequence[str], model: type[BaseModel] | None = None
) -> dict[str, Any]:
    """A copy of ``data`` with every ``key.path=value`` of ``overrides`` set, in order.

    Values are YAML (``5``, ``[1, 2, pi/3]``, ``{c_x: 2}``), typed by the schema: a text field keeps the text
    as written. List items are numbered from 1, robots may be named (``robots[leader].mass=2``), and
    the index one past the end appends. Nothing is evaluated: expressions stay text, checked later by
    the same validation as a file.

    Raises
    ------
    ScenarioError
        Naming the override, if its path does not fit the data.
    """
    return _apply(data, overrides, model)[0]


def _apply(
    data: dict[str, Any], overrides: Sequence[str], model: type[BaseModel] | None = None
) -> tuple[dict[str, Any], list[OverrideTrace]]:
    model = model or Scenario
    out = copy.deepcopy(data)
    traces: list[OverrideTrace] = []
    for text in overrides:
        parts, value_text = parse_override(text)
        where = f"--set {_short(text)}"
        cur: Any = out
        ann: Any = model
        user: list[Any] = []
        added: str | None = None
        for k, part in enumerate(parts):
            last = k == len(parts) - 1
            if isinstance(cur, list):
                if isinstance(part, str):
                    names = [(r.get("name") if isinstance(r, dict) else None) or f"r{n + 1}" for n, r in enumerate(cur)]
                    if part not in names:
                        close = difflib.get_close_matches(part, names, n=1)
                        hint = f" (did you mean {close[0]!r}?)" if close else ""
                        listed = ", ".join(names[:12]) + (", ..." if len(names) > 12 else "")
                        raise ScenarioError(f"{where}: {format_path(user)} has no item named {part!r}{hint}; "
                                            f"names are {listed}")
                    idx = names.index(part)
                else:
                    idx = part - 1
                    if idx > len(cur):
                        raise ScenarioError(f"{where}: {format_path(user)} has {len(cur)} item(s); expected an "
                                            f"index in 1..{len(cur)} (or {len(cur) + 1} to append)")
                ann, _ = _descend(ann, idx) if ann is not None else (None, False)
                user.append(idx)
                if idx == len(cur) and added is None:
                    added = format_path(user)
                if last:
                    value = _coerce(value_text, ann, where)
                    if idx == len(cur):
                        cur.append(value)
                    else:
                        cur[idx] = value
                elif idx == len(cur):
                    cur.append({} if isinstance(parts[k + 1], str) else [])
                    cur = cur[idx]
                else:
                    cur = cur[idx]
            elif isinstance(cur, dict):
                if isinstance(part, int):
                    raise ScenarioError(f"{where}: {format_path(user) or 'the scenario'} is a mapping of keys, "
                                        f"not a list; got index {part}")
                ann, _ = _descend(ann, part) if ann is not None else (None, False)
                user.append(part)
                if last:
                    cur[part] = _coerce(value_text, ann, where)
                else:
                    if part not in cur or cur[part] is None:
                        cur[part] = {} if isinstance(parts[k + 1], str) else []
                        if added is None:
                            added = format_path(user)
                    cur = cur[part]
            else:
                raise ScenarioError(f"{where}: {format_path(user)} is {_short(cur)}, which has no "
                                    f"{'item' if isinstance(part, int) else 'key'} {part!r}")
        traces.append(OverrideTrace(text, format_path(user), added))
    return out, traces


def _under(field: str, prefix: str) -> bool:
    """Whether the message path ``field`` is ``prefix`` or lies below it."""
    return field == prefix or field.startswith((prefix + ".", prefix + "["))


def _blame(lines: str, overrides: Sequence[str], source: str, traces: Sequence[OverrideTrace] | None = None) -> str:
    """Add ``(from --set ...)`` to the error lines whose field an override set, and ``(robots[4] was added by
    --set ...)`` to those below an item or mapping that an override created (``traces``: where each
    override landed, :func:`trace_overrides`; without them fields are matched ignoring list indices)."""
    if not overrides:
        return lines
    if traces is not None:
        out = []
        for line in lines.split("\n"):
            rest = line[len(source) + 2:] if line.startswith(source + ": ") else line
            field = rest.split(": ", 1)[0]
            note = ""
            for t in reversed(traces):  # the last override to touch a field wins, as it does when applied
                if _under(field, t.path) or _under(t.path, field):
                    note = f" (from --set {_short(t.text)})"
                    break
                if t.added is not None and _under(field, t.added):  # e.g. a robot appended by --set
                    note = f" ({t.added} was added by --set {_short(t.text)})"
                    break
            out.append(line + note)
        return "\n".join(out)
    paths = []
    for text in overrides:
        try:
            parts, _ = parse_override(text)
        except ScenarioError:
            continue
        paths.append((re.sub(r"\[[^\]]*\]|\.\d+", "", ".".join(str(p) if isinstance(p, str) else f"[{p}]"
                                                               for p in parts).replace(".[", "[")), text))
    out = []
    for line in lines.split("\n"):
        rest = line[len(source) + 2:] if line.startswith(source + ": ") else line
        field = re.sub(r"\[\d+\]", "", rest.split(": ", 1)[0])
        hits = [t for p, t in paths if field == p or field.startswith(p + ".") or p.startswith(field + ".")]
        out.append(line + (f" (from --set {_short(hits[-1])})" if hits else ""))
    return "\n".join(out)


