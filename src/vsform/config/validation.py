"""Validation errors translated for people: one line per problem, naming the file, the field path,
the rule and the value received; the schema walked for field paths, labels, known keys and types."""

from __future__ import annotations

import difflib
import re
import types
import typing
from collections.abc import Sequence
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ValidationError
from pydantic_core import PydanticUndefined

from vsform import registry
from vsform.config.scenario import Scenario
from vsform.errors import short_repr as _short

# ---------------------------------------------------------------------------------------------------
# The schema, walked: field paths of errors, tuple labels, known keys, and types for --set coercion.
# ---------------------------------------------------------------------------------------------------

_TYPE_TAGS = {"float", "int", "str", "bool", "none", "list", "tuple", "dict"}


def _strip(ann: Any) -> Any:
    """``Annotated[X, ...]`` -> ``X``."""
    while typing.get_origin(ann) is Annotated:
        ann = typing.get_args(ann)[0]
    return ann


def _is_union(ann: Any) -> bool:
    return typing.get_origin(ann) in (typing.Union, types.UnionType)


def _members(ann: Any) -> list[Any]:
    """Members of a union other than None (a non-union is its own single member)."""
    ann = _strip(ann)
    if _is_union(ann):
        return [_strip(a) for a in typing.get_args(ann) if a is not type(None)]
    return [ann]


def _is_model(ann: Any) -> bool:
    return isinstance(ann, type) and issubclass(ann, BaseModel)


def _tag_of(model: Any) -> Any:
    """The tag of a union member: its ``type`` default, or its ``union_tag`` (a registered extension's)."""
    field = model.model_fields.get("type")
    if field is not None and field.default is not PydanticUndefined:
        return field.default
    return getattr(model, "union_tag", None)


def _descend(ann: Any, part: Any) -> tuple[Any, bool]:
    """The annotation one step below ``ann`` along ``part``; second item: whether the step is a union tag
    (a part of pydantic's location that is not part of the user's path)."""
    members = _members(ann)
    if isinstance(part, str) and len(members) > 1:
        for m in members:
            if _is_model(m) and _tag_of(m) == part:
                return m, True
        for m in members:
            name = getattr(m, "__name__", None) or str(m)
            if part == name or part.split("[")[0] in _TYPE_TAGS or part.startswith(("function-", "literal[")):
                return (m if part == name else None), True
    for m in members:
        if _is_model(m) and isinstance(part, str):
            if part in m.model_fields:
                return m.model_fields[part].annotation, False
            return None, False
        origin = typing.get_origin(m)
        if isinstance(part, int) and origin in (list, tuple, Sequence):
            args = typing.get_args(m)
            if origin is tuple and args and args[-1] is not Ellipsis:
                return (args[part] if part < len(args) else None), False
            return (args[0] if args else None), False
        if isinstance(part, str) and origin is dict:
            return typing.get_args(m)[1], False
    if isinstance(part, str) and (part.split("[")[0] in _TYPE_TAGS or part.startswith("function-")):
        return None, True
    return None, False


def _field_info(model: Any, loc: Sequence[Any]) -> Any:
    """The pydantic FieldInfo of the last key of ``loc`` (or None)."""
    ann: Any = model
    info = None
    for part in loc:
        for m in _members(ann):
            if _is_model(m) and isinstance(part, str) and part in m.model_fields:
                info = m.model_fields[part]
                break
        else:
            if not isinstance(part, int):
                info = None
        ann, _ = _descend(ann, part)
    return info


def _user_loc(model: Any, loc: Sequence[Any]) -> tuple[list[Any], list[Any]]:
    """Pydantic's location -> (the user's path parts, the annotation at each part)."""
    ann: Any = model
    parts: list[Any] = []
    anns: list[Any] = []
    for part in loc:
        nxt, is_tag = _descend(ann, part) if ann is not None else (None, False)
        if is_tag:
            ann = nxt
            continue
        parts.append(part)
        anns.append(nxt)
        ann = nxt
    return parts, anns


def format_path(parts: Sequence[Any]) -> str:
    """``('robots', 1, 'pose')`` -> ``robots[2].pose`` (list indices shown 1-based)."""
    out = ""
    for part in parts:
        if isinstance(part, int):
            out += f"[{part + 1}]"
        else:
            out += f".{part}" if out else str(part)
    return out


def _labels(info: Any) -> str:
    """The ``(x, y, theta)`` of a field's description, if any."""
    desc = getattr(info, "description", None) or ""
    m = re.search(r"\(([^()]*,[^()]*)\)", desc)
    return f" ({m.group(1)})" if m else ""


def _known_keys(model: Any, parts: Sequence[Any]) -> list[str]:
    """Field names valid at the mapping that holds the last of ``parts``."""
    ann: Any = model
    for part in parts[:-1]:
        ann, _ = _descend(ann, part)
        if ann is None:
            return []
    keys: list[str] = []
    for m in _members(ann):
        if _is_model(m):
            keys += [k for k in m.model_fields if k not in keys]
    return keys


def _literal_values(ann: Any) -> list[Any]:
    out: list[Any] = []
    for m in _members(ann):
        if typing.get_origin(m) is Literal:
            out += list(typing.get_args(m))
    return out


def _lookup(data: Any, loc: Sequence[Any]) -> Any:
    cur = data
    for part in loc:
        try:
            cur = cur[part]
        except (KeyError, IndexError, TypeError):
            return None
    return cur


def _bound_text(kind: str, ctx: dict[str, Any]) -> str:
    sym = {"greater_than": ">", "greater_than_equal": ">=", "less_than": "<", "less_than_equal": "<="}[kind]
    key = {"greater_than": "gt", "greater_than_equal": "ge", "less_than": "lt", "less_than_equal": "le"}[kind]
    bound = ctx.get(key)
    shown = f"{bound:g}" if isinstance(bound, int | float) else str(bound)
    return f"expected a number {sym} {shown}"


def _message(err: Any, model: Any, data: Any, parts: list[Any], anns: list[Any]) -> tuple[list[Any], str]:
    """The user's path and the sentence for one pydantic error."""
    kind = err["type"]
    got = err.get("input")
    ctx = err.get("ctx") or {}
    ann = anns[-1] if anns else model
    info = _field_info(model, parts) if parts else None
    parent_info = _field_info(model, parts[:-1]) if len(parts) > 1 else None
    parent_ann = anns[-2] if len(anns) > 1 else model

    def tuple_len(members: Any) -> int | None:
        for m in _members(members):
            args = typing.get_args(m)
            if typing.get_origin(m) is tuple and args and args[-1] is not Ellipsis:
                return len(args)
        return None

    def items(n: int, members: Any) -> str:
        m = _members(members)[0]
        args = [_strip(a) for a in typing.get_args(m)]
        numeric = all(set(_members(a)) & {float, int} for a in args)
        return f"{n} number{'s' if n != 1 else ''}" if numeric else f"{n} item{'s' if n != 1 else ''}"

    # a fixed-length tuple (pose, place, ...) given the wrong number of items
    if kind == "missing" and parts and isinstance(parts[-1], int) and tuple_len(parent_ann):
        n = tuple_len(parent_ann)
        value = _lookup(data, parts[:-1]) if data is not None else None
        have = len(value) if isinstance(value, list | tuple) else "fewer"
        return parts[:-1], f"expected {items(n, parent_ann)}{_labels(parent_info)}; got {have}"  # type: ignore[arg-type]
    if kind in ("too_long", "too_short", "tuple_too_long", "tuple_too_short") and tuple_len(ann):
        n = tuple_len(ann)
        return parts, f"expected {items(n, ann)}{_labels(info)}; got {ctx.get('actual_length', '?')}"  # type: ignore[arg-type]
    if kind == "too_short":
        return parts, f"expected at least {ctx.get('min_length')} item(s); got {ctx.get('actual_length')}"
    if kind == "too_long":
        return parts, f"expected at most {ctx.get('max_length')} item(s); got {ctx.get('actual_length')}"
    if kind == "extra_forbidden":
        known = _known_keys(model, parts)
        close = difflib.get_close_matches(str(parts[-1]), known, n=1, cutoff=0.5)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        return parts, (f"unknown key{hint}; known keys here: {', '.join(known)}" if known else "unknown key")
    if kind == "missing":
        return parts, "required field missing"
    if kind == "union_tag_invalid":
        models = [m for m in _members(ann) if _is_model(m)]
        tags = [t for t in (_tag_of(m) for m in models if getattr(m, "union_tag", None) is None) if t is not None]
        own = [getattr(m, "registry_group", "") for m in models if getattr(m, "union_tag", None) is not None]
        known = [k for g in own if g for k in registry.keys(g)]
        close = difflib.get_close_matches(str(ctx.get("tag")), [str(t) for t in tags + known], n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        extra = (f" or the key of a registered one ({'known: ' + ', '.join(known) if known else 'none registered'}; "
                 "vsform --import FILE.py registers yours; docs/extending.md)") if own else ""
        return [*parts, "type"], (f"expected one of {', '.join(map(repr, tags))}{extra}; got "
                                  f"{_short(ctx.get('tag'))}{hint}")
    if kind == "union_tag_not_found":
        return parts, ("expected a 'type' key: 'unicycle' (keys v, omega, start), 'path' (keys x, y) or the key of "
                       "a registered reference (docs/extending.md)")
    if kind == "literal_error":
        values = _literal_values(ann)
        close = difflib.get_close_matches(str(got), [str(v) for v in values], n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        return parts, f"expected one of {', '.join(map(repr, values))}; got {_short(got)}{hint}"
    if kind in ("greater_than", "greater_than_equal", "less_than", "less_than_equal"):
        return parts, f"{_bound_text(kind, ctx)}; got {_short(got)}"
    if kind == "finite_number":
        return parts, f"expected a finite number; got {_short(got)}"
    if kind in ("float_type", "float_parsing"):
        return parts, f"expected a number; got {_short(got)}"
    if kind in ("int_type", "int_parsing", "int_from_float"):
        return parts, f"expected a whole number; got {_short(got)}"
    if kind in ("bool_type", "bool_parsing"):
        return parts, f"expected true or false; got {_short(got)}"
    if kind in ("string_type",):
        return parts, f"expected text; got {_short(got)}"
    if kind in ("list_type", "tuple_type"):
        n = tuple_len(ann)
        what = f"a list of {items(n, ann)}{_labels(info)}" if n else "a list"
        return parts, f"expected {what}; got {_short(got)}"
    if kind in ("model_type", "model_attributes_type", "dict_type"):
        keys = _known_keys(model, [*parts, "?"])
        what = f" (keys {', '.join(keys)})" if keys else ""
        return parts, f"expected a mapping of keys{what}; got {_short(got)}"
    text = err["msg"]
    if text.startswith("Value error, "):
        text = text[len("Value error, "):]
    elif kind.startswith("vs_") or kind == "value_error":
        pass
    elif got is not None:
        text = f"{text}; got {_short(got)}"
    return parts, text


def format_validation_error(
    exc: ValidationError,
    source: str,
    model: type[BaseModel] | None = None,
    data: Any = None,
    max_lines: int = 20,
) -> str:
    """One line per problem: ``source: field.path: rule; got value``.

    Parameters
    ----------
    exc : the pydantic error
    source : the file (or other origin) named first on every line
    model : the model validated (default :class:`Scenario`)
    data : the data validated (used to count the items of a short list)
    max_lines : at most this many lines, then a count of the rest
    """
    model = model or Scenario
    seen: dict[str, str] = {}
    under: list[str] = []
    listed: set[str] = set()
    for err in exc.errors():
        parts, anns = _user_loc(model, err["loc"])
        parts, text = _message(err, model, data, parts, anns)
        if err["type"] == "extra_forbidden":
            parent = format_path(parts[:-1])
            if parent in listed:  # the known keys of a mapping are listed once
                text = text.split("; known keys here: ")[0]
            listed.add(parent)
        path = format_path(parts)
        if not path and re.match(r"^[\w.\[\]]+: ", text):
            path, text = text.split(": ", 1)
        if path in seen or any(path.startswith(u + "[") or path.startswith(u + ".") for u in under):
            continue
        if "expected" in text and path and text.startswith("expected") and "number" in text and "got" in text:
            under.append(path)
        seen[path] = text
    lines = [f"{source}: {p}: {t}" if p else f"{source}: {t}" for p, t in seen.items()]
    if len(lines) > max_lines:
        lines = [*lines[:max_lines], f"{source}: ... and {len(lines) - max_lines} more problem(s)"]
    return "\n".join(lines)


