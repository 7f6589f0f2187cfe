"""The sweep's metric table: what one run measures (:func:`run_metrics`), the table's columns
(:func:`table_columns`, :func:`table_roles`), its rows from the run records (:func:`table_rows`) and
``table.csv`` / ``table.parquet`` (:func:`write_tables`).

The metric columns (:data:`METRICS`, then one per run metric of the scenario's own:
:func:`vsform.views.table.registered_metric_columns`) and the parameter rule are those of
:mod:`vsform.views.table`, where the sweep's report reads them. The scenario's own metrics are computed by
:func:`vsform.views.metrics.user_metrics`, as for ``summary.json`` and the report.
"""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from vsform.build import build_system
from vsform.config.load import scenario_from_dict
from vsform.config.overrides import parse_override
from vsform.core.metrics import formation_index_of, position_error_norm, response
from vsform.errors import ScenarioError
from vsform.io import atomic_path
from vsform.record import record
from vsform.result import Result
from vsform.sweep.planning import RunSpec
from vsform.sweep.spec import MetricOptions, Sweep
from vsform.views.metrics import MetricError, metric_keys, user_metrics
from vsform.views.table import METRICS, read_table_roles, registered_metric_columns
from vsform.views.table import table_roles as _roles_of

__all__ = ["METRICS", "Recorded", "read_table_roles", "run_metrics", "table_columns", "table_roles", "table_rows",
           "write_tables"]


@dataclass(frozen=True)
class Recorded:
    """What :func:`run_metrics` reads of a :class:`~vsform.result.Result`, for runs of the fixed-step engine:
    ``t`` (n_t,), ``pose`` (n_t, N, 3), ``place`` (n_t, N, 2), ``error`` (n_t, N, 3) Eq. (14), ``scenario``
    (resolved dict), ``info``. The arrays are those :func:`vsform.record.record` puts in a Result (the
    same functions on the same states; tests/test_sweep.py holds them equal), without the rest of the
    closed loop, and the desired motion of members that share a formation is evaluated once.

    ``states`` (n_t, N, k): the run's whole states, when kept. The scenario's own metrics read a whole
    :class:`~vsform.result.Result`, which :func:`result_of` records from them -- from ``pose`` alone where
    the pose is the whole state (the kinematic unicycle (10))."""

    t: np.ndarray
    pose: np.ndarray
    place: np.ndarray
    error: np.ndarray
    scenario: dict[str, Any]
    info: dict[str, Any]
    states: np.ndarray | None = None


def result_of(run: Result | Recorded, keys: Sequence[str] = ()) -> Result:
    """The :class:`~vsform.result.Result` of a run: a Result as it is; a fixed-step run's :class:`Recorded`
    recorded by :func:`vsform.record.record` from its states (the system built again from its resolved
    scenario: what :func:`vsform.engine.run` would have returned for it).

    Raises
    ------
    MetricError
        Naming the first of ``keys`` (the metrics that need it), when ``run`` keeps only the poses of a
        state that has more (the dynamic unicycle (29)).
    """
    if isinstance(run, Result):
        return run
    system = build_system(scenario_from_dict(dict(run.scenario), "the run's resolved scenario"))
    states = run.states if run.states is not None else run.pose if system.state_size == run.pose.shape[-1] else None
    if states is None:
        key = keys[0] if keys else ""
        raise MetricError(f"the run metric {key!r} reads a whole Result, which this fixed-step run (the {system.law} "
                          f"law, {system.state_size} states per robot) did not keep: run the sweep with engine.kind: "
                          "adaptive", key)
    return record(system, np.asarray(run.t), np.asarray(states), run.scenario, run.info)


def run_metrics(result: Result | Recorded, options: MetricOptions) -> dict[str, float]:
    """The table's metrics of one run (all floats; nan where they do not apply).

    I_pre, I_peak, t_peak, I_integral, recovery_time, I_final, e_peak, e_final: the
    :func:`vsform.core.metrics.response` of the formation index (43) and the position errors (14) to the
    perturbation at ``after`` (I_pre: the mean of I over ``baseline_window`` before ``after``, nan if none;
    t_peak relative to ``after``; the integral from ``after`` to the end [m^2 s]; the errors: the largest
    robot's); net_*: the network's measured loss rate, the fraction of coupling terms in use, the mean age
    of the messages in use [s], and (leader-follower) the fraction of follower steps on the fallback.
    Then one value per run metric of the scenario's own (its ``metrics`` keys, in order), by
    :func:`vsform.views.metrics.user_metrics` on the run's Result (:func:`result_of` for a fixed-step run).

    Raises
    ------
    ScenarioError
        If no output sample lies at or after ``after`` (a ``metrics.after`` past the run's duration, which
        :func:`vsform.sweep.plan` refuses before any run starts), or a metric's key is not registered in
        this process, or is the name of a built-in column.
    MetricError
        Naming the metric, if one raises or returns anything but one finite number (the sweep stops, with
        the table of the runs done written).
    """
    t = np.asarray(result.t)
    jumps = [p["time"] for p in result.scenario.get("perturbations", [])]
    after = options.after if options.after is not None else (min(jumps) if jumps else 0.0)
    if not np.any(t >= after):
        end = result.scenario.get("duration", float(t[-1]) if t.size else 0.0)
        raise ScenarioError(f"metrics.after: expected a time within the duration {end:g} s; got {after:g} (no output "
                            "sample at or after it to measure)")
    index = formation_index_of(result.pose[..., :2], result.place)
    r = response(t, index, position_error_norm(result.error), after, options.baseline_window,
                 options.recovery_fraction)
    net = result.info.get("network", {})
    return {
        "I_pre": r.pre,
        "I_peak": r.peak,
        "t_peak": r.peak_time,
        "I_integral": r.integral,
        "recovery_time": r.recovery_time,
        "I_final": r.final,
        "e_peak": r.error_peak,
        "e_final": r.error_final,
        "net_loss_rate": float(net.get("loss_rate", float("nan"))),
        "net_coupling_in_use": float(net.get("coupling_in_use", float("nan"))),
        "net_mean_age": float(net.get("mean_age_in_use", float("nan"))),
        "net_fallback": float(net.get("follower_fallback", float("nan"))),
        **_registered(result),
    }


def _registered(run: Result | Recorded) -> dict[str, float]:
    keys = metric_keys(run)
    if not keys:
        return {}
    registered_metric_columns({"metrics": keys})  # a key named as a built-in column is refused
    return user_metrics(result_of(run, keys), keys)


def _column_kind(values: Sequence[Any]) -> str:
    if all(isinstance(v, bool) for v in values):
        return "bool"
    if all(isinstance(v, int) and not isinstance(v, bool) for v in values):
        return "int"
    if all(isinstance(v, int | float) and not isinstance(v, bool) for v in values):
        return "float"
    if all(isinstance(v, str) for v in values):
        return "str"
    return "json"


def _cell(value: Any, kind: str) -> Any:
    if kind == "float":
        return float(value)
    if kind == "json":
        return json.dumps(value, sort_keys=True)
    return value


def _override_metric_lists(specs: Sequence[RunSpec]) -> list[Any]:
    """The ``metrics`` lists the runs' overrides set (``metrics=[...]``: a sweep's ``set``, cases, grid)."""
    found: list[Any] = []
    seen: set[str] = set()
    for spec in specs:
        for text in spec.overrides:
            if text in seen or not text.lstrip().startswith("metrics"):
                continue
            seen.add(text)
            path, value = parse_override(text)
            if path == ["metrics"]:
                found.append(yaml.safe_load(value))
    return found


def table_columns(specs: Sequence[RunSpec], engine: bool = False, *,
                  base: Mapping[str, Any] | None = None) -> list[tuple[str, str]]:
    """(name, kind) of every column, from the whole plan (so a partial table has the same schema).

    ``engine``: add the column ``engine`` (``fixed`` or ``adaptive``: which simulator made the row), for
    sweeps with a fixed step. ``base``: the base scenario's data, whose ``metrics`` (and those the runs'
    overrides set) add a float column each after :data:`METRICS`
    (:func:`vsform.views.table.registered_metric_columns`; empty where a run did not measure it).

    Raises
    ------
    ScenarioError
        If a metric's key is the name of another column (a built-in one, a parameter).
    """
    cols = [("run", "int"), ("run_id", "str")]
    if any(s.case is not None for s in specs):
        cols.append(("case", "str"))
    keys: list[str] = []
    for s in specs:
        keys += [k for k, _ in s.values if k not in keys]
    for k in keys:
        vals = [v for s in specs for kk, v in s.values if kk == k]
        cols.append((k, _column_kind(vals)))
    cols += [("repeat", "int"), ("seed", "int"), ("status", "str")]
    if engine:
        cols.append(("engine", "str"))
    cols += [(m, "float") for m in METRICS]
    for m in registered_metric_columns(base, _override_metric_lists(specs)):
        if m in {c for c, _ in cols}:
            raise ScenarioError(f"metrics: the run metric {m!r} has the name of a column of the sweep's table (a "
                                "parameter); register it under another key")
        cols.append((m, "float"))
    return cols


def table_roles(sweep: Sweep, base: Mapping[str, Any] | None = None) -> tuple[list[str], list[str]]:
    """(parameters, metrics): the columns of the sweep's table that :func:`table_columns` makes from its
    keys -- ``case`` (when the sweep has cases), the grid's keys, the samples' keys -- and :data:`METRICS`
    with the scenario's own metrics (``base``: the base scenario's data; default the sweep's ``base`` when it
    is a mapping) (:func:`vsform.views.table.table_roles` of the sweep as plain data). The other columns
    (``run``, ``run_id``, ``repeat``, ``seed``, ``status``, ``engine``) are bookkeeping."""
    return _roles_of(sweep.model_dump(mode="json"), base)


def table_rows(records: Sequence[dict[str, Any]], columns: Sequence[tuple[str, str]]) -> list[dict[str, Any]]:
    """Rows of the table from run records, in plan order; ``run`` and ``repeat`` numbered from 1 (as in
    ``--dry-run`` and the messages; the run files keep the 0-based plan positions they always had, so a
    sweep interrupted before this numbering resumes into the same table)."""
    rows = []
    for rec in sorted(records, key=lambda r: r["run"]):
        flat = {"run": rec["run"] + 1, "run_id": rec["run_id"], "case": rec["case"], "repeat": rec["repeat"] + 1,
                "seed": rec["seed"], "status": rec["status"], "engine": rec.get("engine", "adaptive"),
                **dict(map(tuple, rec["values"])), **rec["metrics"]}
        rows.append({name: (_cell(flat[name], kind) if flat.get(name) is not None else None) for name, kind in columns})
    return rows


def _csv_text(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, bool):
        return "true" if value else "false"
    return str(value)


def write_tables(directory: Path, rows: Sequence[dict[str, Any]], columns: Sequence[tuple[str, str]]) -> Path | None:
    """Write table.csv (and table.parquet when pyarrow is installed) atomically. Returns the Parquet path or None."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow([c for c, _ in columns])
    for row in rows:
        w.writerow([_csv_text(row[c]) for c, _ in columns])
    with atomic_path(directory / "table.csv") as tmp:
        tmp.write_text(buf.getvalue(), encoding="utf-8")
    try:
        import pyarrow as pa  # optional extra [sweep]: Parquet only when it is installed
        import pyarrow.parquet as pq
    except ImportError:
        return None
    types = {"int": pa.int64(), "float": pa.float64(), "str": pa.string(), "bool": pa.bool_(), "json": pa.string()}
    table = pa.table({c: pa.array([r[c] for r in rows], type=types[k]) for c, k in columns})
    path = directory / "table.parquet"
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)
    return path
