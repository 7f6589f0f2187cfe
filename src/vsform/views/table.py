"""Metric tables as the views read them: a sweep's CSV table as rows, and which of its columns are
parameters and which metrics.

The names of the metric columns of a vsform sweep's table (:data:`METRICS`, then a column per run metric
of the scenario's own, :func:`registered_metric_columns`) and the rule for its parameter columns
(:func:`table_roles`) are here, below the sweep that writes them (:mod:`vsform.sweep`
imports them), so that the sweep's report knows a sweep's table without importing the sweep: it reads the
sweep as plain data from ``sweep.json``.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any, TypeGuard

from vsform.errors import ScenarioError

METRICS = (
    "I_pre", "I_peak", "t_peak", "I_integral", "recovery_time", "I_final", "e_peak", "e_final",
    "net_loss_rate", "net_coupling_in_use", "net_mean_age", "net_fallback",
)
"""Metric columns of a sweep's table (measured by :func:`vsform.sweep.run_metrics`)."""

ID_COLUMNS = frozenset({"run", "run_id", "id", "index", "seed", "repeat", "status", "engine", "path", "dir",
                        "directory", "error", "wall_s", "overrides"})
"""Sweep columns that are neither parameters nor metrics unless named explicitly (a sweep's bookkeeping:
which run, which repeat and seed, how it ended, which simulator made it)."""


def registered_metric_columns(base: Mapping[str, Any] | None, given: Iterable[Any] = ()) -> list[str]:
    """The columns of the run metrics of the scenario's own (registered, ``metrics: [KEY, ...]``) in a sweep's
    table: the keys the base scenario lists, then those of each ``metrics`` list an override gives (the
    sweep's ``set``, a case, a grid value: ``given``), each once, in that order.

    Raises
    ------
    ScenarioError
        If a key is the name of a built-in column (:data:`METRICS`, :data:`ID_COLUMNS`).
    """
    lists = [(base or {}).get("metrics") or [], *given]
    out: list[str] = []
    for keys in lists:
        for key in [keys] if isinstance(keys, str) else keys if isinstance(keys, list | tuple) else []:
            key = str(key)
            if key in METRICS or key.lower() in ID_COLUMNS:
                raise ScenarioError(f"metrics: the run metric {key!r} has the name of a column of vsform's own in "
                                    "a sweep's table; register it under another key")
            if key not in out:
                out.append(key)
    return out


def _sweep_metric_lists(sweep: Mapping[str, Any]) -> list[Any]:
    """The ``metrics`` lists that a sweep's ``set``, ``cases`` and ``grid`` give (plain data)."""
    found: list[Any] = []
    for mapping in [sweep.get("set") or {}, *((sweep.get("cases") or {}).values())]:
        if isinstance(mapping, Mapping) and "metrics" in mapping:
            found.append(mapping["metrics"])
    grid = sweep.get("grid") or {}
    if isinstance(grid, Mapping) and isinstance(grid.get("metrics"), list):
        found += grid["metrics"]
    return found


def table_roles(sweep: Mapping[str, Any], base: Mapping[str, Any] | None = None) -> tuple[list[str], list[str]]:
    """(parameters, metrics): the columns of a sweep's table that it makes from its keys -- ``case``
    (when the sweep has cases), the grid's keys, the samples' keys -- and :data:`METRICS` with the columns of
    the scenario's own metrics (:func:`registered_metric_columns`). The other columns (``run``, ``run_id``,
    ``repeat``, ``seed``, ``status``, ``engine``) are bookkeeping.

    ``sweep``: the sweep as plain data (:class:`vsform.sweep.Sweep` dumped to JSON, as in ``sweep.json``);
    ``base``: its base scenario's data (``sweep.json``'s ``base``; default: ``sweep['base']`` when it is a
    mapping).

    Raises
    ------
    TypeError
        If ``cases``, ``grid`` or ``samples.keys`` is there but not a mapping.
    """
    cases = sweep.get("cases") or {}
    grid = sweep.get("grid") or {}
    samples = sweep.get("samples") or {}
    keys = (samples.get("keys") or {}) if isinstance(samples, Mapping) else None
    if not (isinstance(cases, Mapping) and isinstance(grid, Mapping) and isinstance(keys, Mapping)):
        raise TypeError("a sweep's cases, grid and samples.keys are mappings")
    params = (["case"] if cases else []) + [str(k) for k in grid]
    params += [str(k) for k in keys if k not in params]
    if base is None and isinstance(sweep.get("base"), Mapping):
        base = sweep["base"]
    return params, [*METRICS, *registered_metric_columns(base, _sweep_metric_lists(sweep))]


def read_table_roles(directory: str | Path) -> tuple[list[str], list[str]] | None:
    """:func:`table_roles` of the sweep whose output ``directory`` is, from its ``sweep.json``; None when
    there is none or it is not a sweep's (unreadable, or no sweep in it)."""
    try:
        data = json.loads((Path(directory) / "sweep.json").read_text(encoding="utf-8"))
        sweep = data["sweep"]
        if not isinstance(sweep, Mapping) or "base" not in sweep:
            return None
        base = data.get("base")
        return table_roles(sweep, base if isinstance(base, Mapping) else None)
    except (OSError, ValueError, KeyError, TypeError):
        return None


def read_rows(path: str | Path) -> list[dict[str, Any]]:
    """Rows of a CSV table (a sweep's metrics): numbers become floats (ints where integral), empty cells
    None, everything else stays text."""
    path = Path(path)
    try:
        with path.open(newline="", encoding="utf-8") as fh:
            reader = csv.DictReader(fh)
            rows = [{k: _cell(v) for k, v in row.items() if k is not None} for row in reader]
    except FileNotFoundError:
        raise ScenarioError(f"{path}: no such table") from None
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise ScenarioError(f"{path}: cannot read the table ({exc})") from None
    return rows


def _cell(text: str | None) -> Any:
    if text is None:
        return None
    s = text.strip()
    if s == "":
        return None
    low = s.lower()
    if low in ("true", "false"):
        return low == "true"
    try:
        if s.lstrip("+-").isdigit():
            return int(s)
        return float(s)
    except ValueError:
        return s


def is_number(v: Any) -> TypeGuard[int | float]:
    """Whether a cell holds a number (bool is not one)."""
    return isinstance(v, int | float) and not isinstance(v, bool)


def has_value(rows: Sequence[Mapping[str, Any]], column: str) -> bool:
    """Whether a column holds a number other than NaN in some row (a metric that is NaN throughout, such
    as a network metric of runs without a network, says nothing; an infinite recovery time does)."""
    return any(isinstance(v, int | float) and not isinstance(v, bool) and not math.isnan(v)
               for v in (r.get(column) for r in rows))


def sweep_columns(
    rows: Sequence[Mapping[str, Any]],
    parameters: Sequence[str] | None = None,
    metrics: Sequence[str] | None = None,
) -> tuple[list[str], list[str]]:
    """The parameter and metric columns of a sweep table.

    Given explicitly, they are checked against the table. Otherwise they are guessed (for tables that
    are not a vsform sweep's; :func:`vsform.views.report.write_sweep_report` reads a sweep's own from its
    ``sweep.json``): :data:`ID_COLUMNS` (run, run_id, seed, ...) are neither. If the table has columns
    named as the metrics of :data:`METRICS`, those (the ones holding a number other than NaN) are the
    metrics and every other column with values is a parameter. Else a column whose values repeat across
    rows (grid values, a categorical setting) or that holds text is a parameter, and a numeric column whose
    values do not repeat is a metric.

    Raises
    ------
    ScenarioError
        If a column named does not exist, or a metric named is not numeric.
    """
    columns: list[str] = []
    for r in rows:
        for k in r:
            if k not in columns:
                columns.append(k)
    for what, given in (("parameter", parameters), ("metric", metrics)):
        for c in given or ():
            if c not in columns:
                raise ScenarioError(f"sweep table: no {what} column {c!r}; columns are {', '.join(columns)}")
    if metrics is not None:
        for c in metrics:
            if not any(is_number(r.get(c)) for r in rows):
                raise ScenarioError(f"sweep table: metric {c!r} holds no numbers")
    known: list[str] = []
    if metrics is None and parameters is None:
        known = [c for c in columns if c in METRICS]
        metrics = [c for c in known if has_value(rows, c)] if known else None
    if parameters is None:
        chosen = set(metrics or ()) | set(known)
        params = []
        for c in columns:
            if c in chosen or c.lower() in ID_COLUMNS:
                continue
            vals = [r.get(c) for r in rows if r.get(c) is not None]
            if not vals:
                continue
            textual = any(not is_number(v) for v in vals)
            repeats = len({json.dumps(v, sort_keys=True, default=str) for v in vals}) < len(vals)
            if textual or (repeats and metrics is None) or (metrics is not None and c not in chosen):
                params.append(c)
        parameters = params
    if metrics is None:
        metrics = [c for c in columns if c not in parameters and c.lower() not in ID_COLUMNS
                   and any(is_number(r.get(c)) for r in rows)
                   and all(is_number(r.get(c)) or r.get(c) is None for r in rows)]
    return list(parameters), list(metrics)
