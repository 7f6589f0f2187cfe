"""Self-contained interactive reports: one HTML file per run, one per sweep (plotly offline).

A run's report (:func:`build_report`, :func:`write_report`) holds, in one file that makes no network
request when opened (plotly.js is embedded, ``include_plotlyjs=True``):

* an animation of the robots (arrows along their headings), their desired places, the virtual
  structure's outline, the virtual centre and the communication graph drawn between neighbours, in a
  view that follows the formation and in an overview of the whole paths, with a time slider and
  play/pause;
* the formation index I(t) of Eq. (43), each robot's position error ||(xe, ye)|| and heading error
  thetae of Eq. (14), with a time cursor driven by the same slider (a click on these plots moves it);
* the check report of Theorem 3.1 / 3.2 (:func:`vsform.sim.check.check`), a few metrics, the scenario's
  own registered metrics (``metrics: [KEY, ...]``: value, unit and description, computed by
  :func:`vsform.views.metrics.user_metrics` or read from ``summary.json``, which holds the same values) and
  the resolved scenario itself.

A sweep's report (:func:`build_sweep_report`, :func:`write_sweep_report`) shows its metrics as small
multiples (one row of panels per metric; the parameters as the x axis, colours, columns and line styles,
categorical ones as categories: :func:`vsform.views.figure.sweep_layout`), what each metric means, and the
metric table, which scrolls with its header and first column in view.

This module writes the pages; the figures are built by :mod:`vsform.views.figure` (what goes in them,
decimation, frames), the tables read by :mod:`vsform.views.table`, and the page's style sheet and scripts
are package files (``vsform/views/assets``). Reports are built from results only; nothing here simulates.

plotly is an optional dependency (``pip install 'vsform[viewer]'``).
"""

from __future__ import annotations

import html
import json
import math
from collections.abc import Mapping, Sequence
from functools import cache
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from vsform.config.load import scenario_from_dict
from vsform.core.metrics import peak
from vsform.errors import DamagedFileError, ScenarioError, VsformError
from vsform.io import atomic_path, plain_data
from vsform.result import Result, formation_index, load_result, tracking_error_norm
from vsform.sim.check import check
from vsform.views.figure import (
    METRIC_MEANINGS,
    UID_CENTRE,
    UID_CURSOR,
    UID_DESIRED,
    UID_LINKS,
    UID_OVERVIEW_ROBOTS,
    UID_ROBOTS,
    UID_STRUCTURE,
    UID_UNCOUPLED,
    ReportLimits,
    SweepLayout,
    decimate,
    format_value,
    graph_edges,
    metric_title,
    report_figure,
    sweep_figure,
    sweep_layout,
    virtual_centre,
)
from vsform.views.frames import frame_indices, structure_outline
from vsform.views.metrics import metric_block, metric_keys
from vsform.views.table import ID_COLUMNS, has_value, is_number, read_rows, read_table_roles, sweep_columns

__all__ = [
    "ID_COLUMNS",
    "REPORT_NAME",
    "SWEEP_REPORT_NAME",
    "UID_CENTRE",
    "UID_CURSOR",
    "UID_DESIRED",
    "UID_LINKS",
    "UID_OVERVIEW_ROBOTS",
    "UID_ROBOTS",
    "UID_STRUCTURE",
    "UID_UNCOUPLED",
    "ReportLimits",
    "build_report",
    "build_sweep_report",
    "check_dict",
    "decimate",
    "frame_indices",
    "graph_edges",
    "read_rows",
    "report_directory",
    "report_figure",
    "run_metrics",
    "structure_outline",
    "sweep_columns",
    "sweep_figure",
    "sweep_layout",
    "virtual_centre",
    "write_report",
    "write_sweep_report",
]

REPORT_NAME = "report.html"
"""File name of a run's report inside its directory."""

SWEEP_REPORT_NAME = "sweep-report.html"
"""Default file name of a sweep's report."""


@cache
def _asset(name: str) -> str:
    """A file of the page (``vsform/views/assets/NAME``: its style sheet and scripts), as text."""
    return resources.files("vsform.views").joinpath("assets", name).read_text(encoding="utf-8")


def check_dict(check_report: Any) -> dict[str, Any] | None:
    """A check report as plain data: a :class:`~vsform.core.conditions.CheckReport`, its ``to_dict()``, or a
    summary (as in ``summary.json``) holding one under ``check`` / ``check_report`` / ``conditions``."""
    if check_report is None:
        return None
    if hasattr(check_report, "to_dict"):
        return dict(check_report.to_dict())
    if isinstance(check_report, Mapping):
        if "conditions" in check_report:
            return dict(check_report)
        for key in ("check", "check_report", "conditions_report"):
            inner = check_report.get(key)
            if isinstance(inner, Mapping) and "conditions" in inner:
                return dict(inner)
    return None


# ----------------------------------------------------------------------------------------------------
# HTML
# ----------------------------------------------------------------------------------------------------


def _check_html(report: dict[str, Any] | None, note: str) -> str:
    if report is None:
        return f"<p class='note'>{html.escape(note or 'no check report')}</p>"
    ok = bool(report.get("ok"))
    conds = report.get("conditions") or []
    n_bad = sum(1 for c in conds if not c.get("holds") and not c.get("informational"))
    head = (f"<p><span class='badge {'ok' if ok else 'bad'}'>{'all conditions hold' if ok else f'{n_bad} violated'}"
            f"</span>Theorem {html.escape(str(report.get('theorem', '?')))} "
            f"({html.escape(str(report.get('law', '?')))} law)</p>")
    rows = []
    for c in conds:
        if c.get("informational"):
            cls, word = "info", "info"
        else:
            cls, word = ("ok", "holds") if c.get("holds") else ("bad", "violated")
        values = c.get("values") or {}
        vals = "; ".join(f"{html.escape(str(k))} = {html.escape(format_value(v))}" for k, v in values.items())
        rows.append(f"<tr><td><span class='badge {cls}'>{word}</span></td><td>{html.escape(str(c.get('name', '')))}"
                    f"</td><td>{html.escape(str(c.get('detail', '')))}</td><td>{vals}</td></tr>")
    return (head + "<table><tr><th>verdict</th><th>condition</th><th>detail</th><th>values</th></tr>"
            + "".join(rows) + "</table>")


def _metrics_table(metrics: Mapping[str, Any]) -> str:
    rows = "".join(
        f"<tr><td>{html.escape(str(k))}</td><td class='num'>{html.escape(format_value(v))}</td></tr>"
        for k, v in metrics.items()
    )
    return f"<table><tr><th>quantity</th><th>value</th></tr>{rows}</table>"


def _registered_table(block: Mapping[str, Mapping[str, Any]]) -> str:
    """The scenario's own metrics: key, value (6 digits shown; the exact value in ``data-value``), unit,
    description."""
    def value(k: str, m: Mapping[str, Any]) -> str:
        if m.get("value") is None:  # it failed in the run that wrote summary.json: say so, do not invent one
            return f"<td class='failed'>{html.escape(str(m.get('error', 'not computed')))}</td>"
        return (f"<td class='num' data-metric='{html.escape(str(k), quote=True)}' data-value='{float(m['value'])!r}'>"
                f"{html.escape(format_value(float(m['value'])))}</td>")

    rows = "".join(
        f"<tr><td>{html.escape(str(k))}</td>{value(k, m)}"
        f"<td>{html.escape(str(m.get('unit', '') or ''))}</td>"
        f"<td>{html.escape(str(m.get('description', '') or ''))}</td></tr>"
        for k, m in block.items()
    )
    return (f"<table id='run-metrics'><tr><th>metric</th><th>value</th><th>unit</th><th>description</th></tr>"
            f"{rows}</table>")


def run_metrics(result: Result, index: np.ndarray | None = None) -> dict[str, Any]:
    """A few numbers of a run for the report: I of Eq. (43) at the start, its peak and its end value;
    the largest position error ||(xe, ye)|| and heading error |thetae| of Eq. (14) at the end.
    ``index``: I(t) when already computed."""
    idx = formation_index(result) if index is None else np.asarray(index)
    en = tracking_error_norm(result)
    t_peak, i_peak = peak(result.t, idx, float(result.t[0]))
    return {
        "robots": result.n_robots,
        "law": result.law,
        "samples": result.n_t,
        "duration [s]": float(result.t[-1]) if result.n_t else 0.0,
        "I(0) [m²]": float(idx[0]),
        "peak I [m²]": i_peak,
        "time of peak I [s]": t_peak,
        "I at the end [m²]": float(idx[-1]),
        "max ‖(xe, ye)‖ at the end [m]": float(en[-1].max()),
        "max |θe| at the end [rad]": float(np.abs(result.error[-1, :, 2]).max()),
    }


def _plotly_html(fig: dict[str, Any], div_id: str, post_script: str | None = None) -> str:
    """The figure as an HTML div with plotly.js inline (no network); a fixed div id keeps the file
    deterministic (the same run gives the same bytes)."""
    try:
        import plotly.io as pio  # optional extra [viewer]: only the HTML report needs plotly
    except ImportError:
        raise VsformError("the HTML report needs plotly: pip install 'vsform[viewer]'") from None
    return pio.to_html(fig, include_plotlyjs=True, full_html=False, auto_play=False, validate=False,
                       config={"displaylogo": False, "responsive": True, "showSendToCloud": False, "scrollZoom": False},
                       post_script=post_script, default_height="auto", div_id=div_id)


def _page(title: str, body: str) -> str:
    # quiet-interrupts.js: plotly.js rejects the promise of an animation that is interrupted (pause, or the
    # slider moved while playing) with no reason, and its buttons do not catch it: the browser would report
    # an "Uncaught (in promise) undefined" error at every pause. Only that reason-less rejection is silenced.
    return (f"<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'>"
            f"<meta name='viewport' content='width=device-width, initial-scale=1'>"
            f"<title>{html.escape(title)}</title><style>\n{_asset('report.css')}</style>"
            f"<script>\n{_asset('quiet-interrupts.js')}</script></head>"
            f"<body>\n{body}\n</body></html>\n")


def _seek_script(times: Sequence[float]) -> str:
    """seek.js: a click on a point of the time plots moves the slider (and everything) to the nearest frame
    of ``times``; ``{plot_id}`` is plotly's placeholder for the figure's div."""
    return "\n" + _asset("seek.js").replace("__FRAME_TIMES__", json.dumps([float(x) for x in times]))


def build_report(
    result: Result,
    check_report: Any = None,
    *,
    metrics: Mapping[str, Any] | None = None,
    limits: ReportLimits | None = None,
    registered: Mapping[str, Mapping[str, Any]] | None = None,
) -> str:
    """The HTML text of a run's report (see the module's docstring).

    Parameters
    ----------
    result : the run
    check_report : a :class:`~vsform.core.conditions.CheckReport`, its ``to_dict()``, or a summary holding one
        (``summary.json``); None computes it from ``result.scenario``
    metrics : extra numbers to show (e.g. the ``metrics`` of ``summary.json``), name -> value
    limits : how much of a long run goes in (frames, points)
    registered : the scenario's own metrics as ``summary.json``'s ``metrics`` block ({key: {value, unit,
        description}}); None computes them (:func:`vsform.views.metrics.metric_block`, which raises a
        one-line :class:`~vsform.views.metrics.MetricError` naming a metric that fails)
    """
    limits = limits or ReportLimits()
    block = metric_block(result) if registered is None else registered
    index = formation_index(result)
    fig = report_figure(result, limits, index=index)
    frames = frame_indices(result.t, limits.max_frames,
                           [float(p["time"]) for p in result.scenario.get("perturbations", []) or []])
    div = _plotly_html(fig, "vsform-report", post_script=_seek_script(result.t[frames]))
    report, note = _resolve_check(result, check_report)
    sc = result.scenario
    name = str(sc.get("name", "run"))
    description = str(sc.get("description", "") or "")
    graph_note = ""
    try:
        graph_edges(sc)
    except (VsformError, ValueError, TypeError) as exc:
        graph_note = f"<p class='note'>communication graph not drawn: {html.escape(str(exc))}</p>"
    badges = [f"<span class='badge'>{html.escape(result.law)} law</span>",
              f"<span class='badge'>{result.n_robots} robots</span>",
              f"<span class='badge'>t = 0 … {float(result.t[-1]):g} s</span>"]
    if report is not None:
        badges.append(f"<span class='badge {'ok' if report.get('ok') else 'bad'}'>Theorem "
                      f"{html.escape(str(report.get('theorem', '?')))}: "
                      f"{'conditions hold' if report.get('ok') else 'a condition is violated'}</span>")
    numbers = run_metrics(result, index)
    scenario_text = yaml.safe_dump(sc, sort_keys=False, allow_unicode=True) if sc else "(no scenario recorded)"
    info_text = yaml.safe_dump(plain_data(result.info), sort_keys=False, allow_unicode=True) if result.info else ""
    body = [
        f"<h1>{html.escape(name)}</h1>",
        f"<p class='sub'>{html.escape(description)}</p>" if description else "",
        "<p>" + "".join(badges) + "</p>",
        "<p class='sub'>Drag the slider or press play; click a point of the time plots to jump there. "
        "Arrows: robots along their headings; open circles: desired places; shaded polygon: the virtual "
        "structure; ×: the virtual centre; grey lines: communication links between neighbours.</p>",
        graph_note,
        div,
        "<h2>Check of the stability conditions</h2>",
        _check_html(report, note),
        "<h2>Numbers</h2>",
        _metrics_table(numbers),
    ]
    if block:
        body += ["<h2>Run metrics</h2>", _registered_table(block)]
    if metrics:
        body += ["<h3>Metrics of the run (summary)</h3>", _metrics_table(dict(metrics))]
    body += ["<h2>Scenario (resolved; re-running it reproduces the run)</h2>",
             f"<pre id='scenario'>{html.escape(scenario_text)}</pre>"]
    if info_text:
        body += ["<details><summary>solver information</summary>",
                 f"<pre>{html.escape(info_text)}</pre></details>"]
    body.append("<p class='sub'>vsform — Sadowska et al., Int. J. Control 84(11), 2011.</p>")
    return _page(f"vsform report: {name}", "\n".join(b for b in body if b))


def _resolve_check(result: Result, check_report: Any) -> tuple[dict[str, Any] | None, str]:
    if check_report is not None:
        report = check_dict(check_report)
        return report, "" if report is not None else "the check report given is not one vsform wrote"
    if not result.scenario:
        return None, "no scenario recorded: the conditions were not checked"
    try:
        return check(scenario_from_dict(dict(result.scenario), "result.scenario")).to_dict(), ""
    except (VsformError, ValueError) as exc:
        return None, f"the conditions could not be checked: {exc}"


def write_report(
    result: Result,
    directory: str | Path,
    check_report: Any = None,
    *,
    metrics: Mapping[str, Any] | None = None,
    limits: ReportLimits | None = None,
) -> Path:
    """Write ``directory/report.html`` for a run, atomically (temporary file, then rename).

    ``check_report``: as in :func:`build_report`; when None and ``directory/summary.json`` exists, the
    check report and the metrics stored there are used; otherwise the check is computed. The scenario's
    own metrics are those of ``summary.json``'s ``metrics`` block when it holds the scenario's keys (so a
    metric registered only in the process that ran is still shown), else computed.
    Returns the path written.
    """
    directory = Path(directory)
    try:
        summary = _read_summary(directory / "summary.json")
    except ScenarioError:
        if check_report is None or metrics is None:
            raise
        summary = None  # read only for the registered metrics' block: computed instead
    registered = None
    if summary is not None:
        registered = _summary_block(summary, metric_keys(result))
        if check_report is None:
            check_report = check_dict(summary)
        if metrics is None:
            metrics = _summary_metrics(summary)
    text = build_report(result, check_report, metrics=metrics, limits=limits, registered=registered)
    path = directory / REPORT_NAME
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return path


def report_directory(directory: str | Path, *, limits: ReportLimits | None = None) -> Path:
    """Write ``DIR/report.html`` from ``DIR/result.nc`` and, if present, ``DIR/summary.json``.

    Raises
    ------
    ScenarioError
        If DIR or its result file is missing or unreadable, or summary.json is not JSON.
    """
    directory = Path(directory)
    if not directory.is_dir():
        raise ScenarioError(f"{directory}: no such run directory")
    result = load_result(directory / "result.nc")
    return write_report(result, directory, limits=limits)


def _read_summary(path: Path) -> dict[str, Any] | None:
    """A run's summary.json (None where there is none); a damaged one raises DamagedFileError (one line)."""
    if not path.exists():
        return None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DamagedFileError(path, f"not valid JSON (truncated or overwritten?): {exc}") from None
    if not isinstance(data, dict):
        raise DamagedFileError(path, f"expected a JSON object, the run's summary; got a {type(data).__name__}")
    report = check_dict(data)
    conditions = report.get("conditions") if report is not None else None
    if conditions is not None and not (isinstance(conditions, list) and all(
            isinstance(c, Mapping) and isinstance(c.get("values") or {}, Mapping) for c in conditions)):
        raise DamagedFileError(path, "its check report's conditions are not a list of objects with values")
    return data


_SUMMARY_SKIP = frozenset({"check", "check_report", "solver", "overrides", "robots", "scenario", "source"})


def _summary_metrics(summary: Mapping[str, Any]) -> dict[str, Any] | None:
    """The scalar numbers of a run's summary, nested keys joined with dots (``formation_index.peak``);
    the check report, solver statistics, lists and text are left out (shown elsewhere or not numbers)."""
    out: dict[str, Any] = {}

    def walk(prefix: str, obj: Mapping[str, Any]) -> None:
        for k, v in obj.items():
            key = f"{prefix}{k}"
            if not prefix and k in _SUMMARY_SKIP:
                continue
            if isinstance(v, Mapping):
                walk(key + ".", v)
            elif is_number(v):
                out[key] = v

    inner = summary.get("metrics")
    if isinstance(inner, Mapping) and not _is_block(inner):  # an older summary's numbers, nested under metrics
        walk("", inner)
    else:  # the registered metrics' block (or none) is shown in its own table
        walk("", {k: v for k, v in summary.items() if k != "metrics"})
    return out or None


def _is_block(inner: Mapping[str, Any]) -> bool:
    """Whether a summary's ``metrics`` is the block of the scenario's own metrics ({key: {value, ...}})."""
    return all(isinstance(m, Mapping) and "value" in m for m in inner.values())


def _summary_block(summary: Mapping[str, Any], keys: Sequence[str]) -> dict[str, dict[str, Any]] | None:
    """The ``metrics`` block of a run's summary when it holds exactly ``keys`` (the scenario's), each with
    a finite number or, for one that failed in that run, null with its ``error``; None otherwise (then the
    report computes them)."""
    inner = summary.get("metrics")
    if not isinstance(inner, Mapping) or not _is_block(inner) or list(inner) != list(keys):
        return None
    if not all((is_number(m["value"]) and math.isfinite(m["value"])) or (m["value"] is None and "error" in m)
               for m in inner.values()):
        return None
    return {str(k): dict(m) for k, m in inner.items()}


# ----------------------------------------------------------------------------------------------------
# Sweeps
# ----------------------------------------------------------------------------------------------------


def _layout_note(layout: SweepLayout, infinite: bool) -> str:
    roles = [(layout.x, "along x" + (" (categories)" if layout.x in layout.categorical else "")),
             (layout.colour, "colours"), (layout.facet, "columns of panels"), (layout.dash, "line styles")]
    parts = [f"<b>{html.escape(p)}</b> {what}" for p, what in roles if p]
    if layout.averaged:
        parts.append("averaged over " + ", ".join(f"<b>{html.escape(p)}</b>" for p in layout.averaged))
    inf = "; ▲ at the top of a panel: a mean that is infinite (a run that did not recover)" if infinite else ""
    return ("<p class='sub'>" + "; ".join(parts) + ". A point is the mean of its runs (the repeats), its bar "
            f"their range{inf}. Click a legend entry to hide or show its runs.</p>") if parts else ""


def _metric_list(metrics: Sequence[str]) -> str:
    items = [f"<dt>{html.escape(metric_title(m))}</dt><dd>{html.escape(METRIC_MEANINGS[m][1])}</dd>"
             for m in metrics if m in METRIC_MEANINGS]
    return f"<dl class='metrics'>{''.join(items)}</dl>" if items else ""


def build_sweep_report(
    rows: Sequence[Mapping[str, Any]],
    *,
    parameters: Sequence[str] | None = None,
    metrics: Sequence[str] | None = None,
    title: str = "sweep",
) -> str:
    """The HTML text of a sweep's report: small multiples of its metrics (:func:`sweep_figure`), what
    each metric means, and its table (scrolling, its header and first column kept in view); see
    :func:`sweep_columns` for how parameters and metrics are told apart when not given."""
    rows = [dict(r) for r in rows]
    params, mets = sweep_columns(rows, parameters, metrics)
    columns: list[str] = []
    for r in rows:
        for k in r:
            if k not in columns:
                columns.append(k)
    ordered = [c for c in columns if c in params] + [c for c in columns if c in mets] + \
              [c for c in columns if c not in params and c not in mets]
    head = "".join(f"<th>{html.escape(c)}</th>" for c in ordered)
    body_rows = []
    for r in rows:
        cells = []
        for c in ordered:
            v = r.get(c)
            cls = " class='num'" if is_number(v) else ""
            cells.append(f"<td{cls}>{'' if v is None else html.escape(format_value(v))}</td>")
        body_rows.append("<tr>" + "".join(cells) + "</tr>")
    fig = sweep_figure(rows, params, mets)
    parts = [
        f"<h1>{html.escape(title)}</h1>",
        f"<p class='sub'>{len(rows)} runs; parameters: {html.escape(', '.join(params) or 'none')}; "
        f"metrics: {html.escape(', '.join(mets) or 'none')}</p>",
    ]
    if fig is not None:
        infinite = any(is_number(v) and math.isinf(v) for r in rows for v in (r.get(m) for m in mets))
        parts += [_layout_note(sweep_layout(rows, params), infinite), _plotly_html(fig, "vsform-sweep"),
                  _metric_list(mets)]
    else:
        parts.append("<p class='note'>no numeric metric to plot</p>")
    parts += ["<h2>Metric table</h2>",
              f"<div class='tablewrap'><table id='metrics'><thead><tr>{head}</tr></thead><tbody>"
              f"{''.join(body_rows)}</tbody></table></div>",
              "<p class='sub'>vsform — Sadowska et al., Int. J. Control 84(11), 2011.</p>"]
    return _page(f"vsform sweep: {title}", "\n".join(p for p in parts if p))


def write_sweep_report(
    rows: Sequence[Mapping[str, Any]] | str | Path,
    path: str | Path,
    *,
    parameters: Sequence[str] | None = None,
    metrics: Sequence[str] | None = None,
    title: str | None = None,
) -> Path:
    """Write a sweep's report, atomically, from its rows (plain dicts) or a CSV file of them.

    For a CSV file in a sweep's output directory (``table.csv`` next to ``sweep.json``), the parameters
    and metrics not given are the sweep's own (:func:`vsform.views.table.read_table_roles`: ``case``, the
    grid's and samples' keys; the metrics of :data:`vsform.views.table.METRICS` and the scenario's own
    run metrics, those not NaN throughout the table); for other tables they are guessed
    (:func:`vsform.views.table.sweep_columns`).
    """
    path = Path(path)
    if isinstance(rows, str | Path):
        source = Path(rows)
        table = read_rows(source)
        title = title or _sweep_name(source.parent) or source.stem
        if parameters is None or metrics is None:
            roles = read_table_roles(source.parent)
            if roles is not None:
                order = list(dict.fromkeys(k for r in table for k in r))  # the table's columns, in its order
                if parameters is None:
                    parameters = [c for c in order if c in roles[0]]
                if metrics is None:
                    metrics = [c for c in order if c in roles[1] and has_value(table, c)]
    else:
        table = [dict(r) for r in rows]
    text = build_sweep_report(table, parameters=parameters, metrics=metrics, title=title or "sweep")
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return path


def _sweep_name(directory: Path) -> str | None:
    """The name of the sweep whose output ``directory`` is (its ``sweep.json``), if it has one."""
    try:
        name = json.loads((directory / "sweep.json").read_text(encoding="utf-8"))["sweep"]["name"]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return f"sweep {name}" if isinstance(name, str) and name else None
