"""Self-contained interactive reports: one HTML file per run, one per sweep (plotly offline).

A run's report (:func:`build_report`, :func:`write_report`) holds, in one file that makes no network
request when opened (plotly.js is embedded, ``include_plotlyjs=True``):

* an animation of the robots (arrows along their headings), their desired places, the virtual
  structure's outline, the virtual centre and the communication graph drawn between neighbours, in a
  view that follows the formation and in an overview of the whole paths, with a time slider and
  play/pause;
* the formation index I(t) of Eq. (43), each robot's position error ||(xe, ye)|| and heading error
  thetae of Eq. (14), with a time cursor driven by the same slider (a click on these plots moves it);
* the check report of Theorem 3.1 / 3.2 (:func:`vsform.core.conditions.check`), a few metrics and the
  resolved scenario itself.

Long runs are decimated so that the file stays small: at most ``ReportLimits.max_frames`` animation
frames (the samples at perturbations are always kept) and about ``ReportLimits.max_points`` time-series
points in all (min/max per bucket, so peaks survive). Numbers are rounded to about six significant
digits of the scene's extent. Reports are built from results only; nothing here simulates.

A sweep's report (:func:`build_sweep_report`, :func:`write_sweep_report`) shows the metric table and one
plot per metric against the first numeric parameter, one line per combination of the other parameters.

plotly is an optional dependency (``pip install 'vsform[viewer]'``).
"""

from __future__ import annotations

import csv
import html
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from vsform.errors import ScenarioError, VsformError
from vsform.core.metrics import formation_index, tracking_error_norm
from vsform.result import Result, atomic_path, load_result, plain_data

REPORT_NAME = "report.html"
"""File name of a run's report inside its directory."""

SWEEP_REPORT_NAME = "sweep-report.html"
"""Default file name of a sweep's report."""

ID_COLUMNS = frozenset({"run", "run_id", "id", "index", "seed", "repeat", "status", "engine", "path", "dir",
                        "directory", "error", "wall_s", "overrides"})
"""Sweep columns that are neither parameters nor metrics unless named explicitly (a sweep's bookkeeping:
which run, which repeat and seed, how it ended, which simulator made it)."""

_ROBOT_COLORS = (
    "#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf", "#bcbd22",
    "#7f7f7f", "#393b79", "#ad494a", "#637939", "#e6550d", "#7b4173", "#3182bd", "#31a354", "#756bb1",
    "#636363", "#d6616b",
)

# Trace uids the page's script and the browser tests look up.
UID_ROBOTS = "robots"
UID_DESIRED = "desired"
UID_STRUCTURE = "structure"
UID_CENTRE = "centre"
UID_LINKS = "links"
UID_UNCOUPLED = "links-uncoupled"
UID_OVERVIEW_ROBOTS = "overview-robots"
UID_CURSOR = "cursor"


@dataclass(frozen=True)
class ReportLimits:
    """How much of a run goes into a report.

    Attributes
    ----------
    max_frames : animation frames at most (plus the samples at perturbations)
    max_points : time-series points in all traces together (about); each trace keeps at least 200
    frame_ms : duration of one frame when playing [ms]
    """

    max_frames: int = 300
    max_points: int = 40_000
    frame_ms: int = 50

    def __post_init__(self) -> None:
        if self.max_frames < 2 or self.max_points < 100 or self.frame_ms < 1:
            raise ValueError(f"ReportLimits: max_frames >= 2, max_points >= 100, frame_ms >= 1; got {self}")


# ----------------------------------------------------------------------------------------------------
# Numbers derived from a Result (pure functions, tested on their own)
# ----------------------------------------------------------------------------------------------------


def frame_indices(t: np.ndarray, max_frames: int, keep_times: Iterable[float] = ()) -> np.ndarray:
    """Sample indices of the animation frames: about ``max_frames`` evenly spaced in time, always the
    first and the last, plus, for each time in ``keep_times`` (perturbations), the sample just before
    it and the first sample at or after it. Sorted, unique."""
    t = np.asarray(t, dtype=float)
    n = t.size
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    even = np.unique(np.round(np.linspace(0, n - 1, max_frames)).astype(np.int64))
    base = np.arange(n) if n <= max_frames else even
    extra = []
    for tp in keep_times:
        k = int(np.searchsorted(t, tp, side="left"))
        extra += [k - 1, k]
    idx = np.concatenate([base, np.asarray(extra, dtype=np.int64)])
    return np.unique(idx[(idx >= 0) & (idx < n)])


def decimate(signal: np.ndarray, max_points: int) -> np.ndarray:
    """Indices of a min/max decimation of a 1-D ``signal`` to at most ``max_points`` samples.

    The samples are cut into equal buckets; each bucket keeps its smallest and its largest sample, and
    the first and last samples are kept, so the global extrema (the peak of I(t) after a perturbation)
    survive any decimation. Returns sorted unique indices (all of them when the signal is short).
    """
    y = np.asarray(signal, dtype=float)
    n = y.size
    if n <= max_points:
        return np.arange(n)
    n_buckets = max(1, (max_points - 2) // 2)
    size = math.ceil(n / n_buckets)
    padded = np.concatenate([y, np.full(n_buckets * size - n, y[-1])]).reshape(n_buckets, size)
    finite = np.where(np.isfinite(padded), padded, 0.0)
    offsets = np.arange(n_buckets) * size
    idx = np.concatenate([[0, n - 1], offsets + np.argmin(finite, axis=1), offsets + np.argmax(finite, axis=1)])
    return np.unique(np.clip(idx, 0, n - 1))


def virtual_centre(desired_xy: np.ndarray, place: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """The virtual centre's position and heading recovered from the desired positions, Eq. (12).

    Eq. (12) places robot i at r_di = r_vc + R(theta_vc) p_i, a rigid motion of the places. With
    a_i = p_i - mean(p) and b_i = r_di - mean(r_d), theta_vc = atan2(sum a x b, sum a . b) exactly and
    r_vc = mean(r_d) - R(theta_vc) mean(p) (two-dimensional Procrustes).

    Parameters
    ----------
    desired_xy : (n_t, N, 2) desired positions [m]
    place : (n_t, N, 2) places in the virtual centre's frame [m]

    Returns
    -------
    (n_t, 2) positions [m] and (n_t,) headings [rad] (wrapped), or None when the places of some sample
    coincide (one robot), which leaves the heading undetermined.
    """
    d = np.asarray(desired_xy, dtype=float)
    p = np.broadcast_to(np.asarray(place, dtype=float), d.shape)
    a = p - p.mean(axis=1, keepdims=True)
    b = d - d.mean(axis=1, keepdims=True)
    spread = np.sum(a * a, axis=(1, 2))
    if d.shape[1] < 2 or np.any(spread <= 1e-24 * max(1.0, float(np.max(spread, initial=0.0)))):
        return None
    cross = np.sum(a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0], axis=1)
    dot = np.sum(a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1], axis=1)
    theta = np.arctan2(cross, dot)
    c, s = np.cos(theta), np.sin(theta)
    pm = p.mean(axis=1)
    rot = np.stack([c * pm[:, 0] - s * pm[:, 1], s * pm[:, 0] + c * pm[:, 1]], axis=-1)
    return d.mean(axis=1) - rot, theta


def structure_outline(places: np.ndarray) -> list[int]:
    """Robot indices (0-based) along the outline of the virtual structure: the convex hull of the places
    (counter-clockwise), or, for collinear places, the two extreme robots; [] for a single robot."""
    pts = np.asarray(places, dtype=float)
    n = len(pts)
    if n < 2:
        return []
    centred = pts - pts.mean(axis=0)
    if n >= 3:
        from scipy.spatial import ConvexHull, QhullError

        try:
            return [int(i) for i in ConvexHull(pts).vertices]
        except (QhullError, ValueError):
            pass
    _, _, vt = np.linalg.svd(centred, full_matrices=False)
    along = centred @ vt[0]
    return [int(np.argmin(along)), int(np.argmax(along))]


def graph_edges(scenario: Mapping[str, Any]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The communication graph of a resolved scenario: 0-based edges (E, 2), whether each carries a
    coupling (E,) (False for every edge of a tracking-only scenario), and the gains (E, 3)
    (ct_x, ct_y, ct_theta)."""
    from vsform.config.load import scenario_from_dict
    from vsform.build import build_graph

    sc = scenario_from_dict(dict(scenario), "result.scenario")
    g = build_graph(sc)
    coupled = g.active() & (not sc.tracking_only)
    gains = np.column_stack([g.ct_x, g.ct_y, g.ct_theta]) if g.n_edges else np.zeros((0, 3))
    return g.edges.copy(), np.asarray(coupled, dtype=bool), gains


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
# The run's figure
# ----------------------------------------------------------------------------------------------------


def _decimals(scale: float, digits: int = 6) -> int:
    scale = abs(float(scale))
    if not math.isfinite(scale) or scale == 0.0:
        return digits
    return max(0, digits - int(math.ceil(math.log10(scale))))


def _list(a: np.ndarray, decimals: int) -> list[float | None]:
    r = np.round(np.asarray(a, dtype=float), decimals)
    return [float(x) if math.isfinite(x) else None for x in r.ravel()]


def _color(i: int) -> str:
    return _ROBOT_COLORS[i % len(_ROBOT_COLORS)]


def _heading_angle(theta: np.ndarray) -> np.ndarray:
    """plotly's marker angle (degrees clockwise from up) of an arrow along heading theta (CCW from +x)."""
    return np.mod(90.0 - np.degrees(theta), 360.0)


def _segments(xy: np.ndarray, edges: np.ndarray, decimals: int) -> tuple[list[Any], list[Any]]:
    """x and y of line segments between robots (None between segments), for one sample."""
    xs: list[Any] = []
    ys: list[Any] = []
    for i, j in edges:
        xs += [*_list(xy[[i, j], 0], decimals), None]
        ys += [*_list(xy[[i, j], 1], decimals), None]
    return xs, ys


def _range(lo: float, hi: float, pad: float = 0.05) -> list[float]:
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return [-1.0, 1.0]
    if hi - lo <= 1e-12 * max(1.0, abs(hi)):
        w = max(abs(hi), 1.0) * 0.1
        return [lo - w, hi + w]
    m = (hi - lo) * pad
    return [lo - m, hi + m]


@dataclass(frozen=True)
class _Scene:
    """The numbers the figure is drawn from (decimated)."""

    frames: np.ndarray  # sample indices of the frames
    edges: np.ndarray  # (E, 2)
    coupled: np.ndarray  # (E,)
    gains: np.ndarray  # (E, 3)
    outline: list[int]
    centre: np.ndarray | None  # (n_t, 2)
    index: np.ndarray  # I(t), (n_t,)
    error_norm: np.ndarray  # (n_t, N)
    jumps: list[float]
    graph_note: str


def _scene(result: Result, limits: ReportLimits, index: np.ndarray | None = None) -> _Scene:
    jumps = sorted(float(p["time"]) for p in result.scenario.get("perturbations", []) or [] if "time" in p)
    frames = frame_indices(result.t, limits.max_frames, jumps)
    note = ""
    try:
        edges, coupled, gains = graph_edges(result.scenario)
    except (VsformError, ValueError, TypeError) as exc:
        edges, coupled, gains = np.zeros((0, 2), dtype=np.int64), np.zeros(0, dtype=bool), np.zeros((0, 3))
        note = f"communication graph not drawn: {exc}"
    if edges.size and edges.max() >= result.n_robots:
        edges, coupled, gains = np.zeros((0, 2), dtype=np.int64), np.zeros(0, dtype=bool), np.zeros((0, 3))
        note = "communication graph not drawn: its robots do not match the result's"
    vc = virtual_centre(result.desired[..., :2], result.place)
    return _Scene(
        frames=frames, edges=edges, coupled=coupled, gains=gains, outline=structure_outline(result.place[0]),
        centre=None if vc is None else vc[0], index=formation_index(result) if index is None else index,
        error_norm=tracking_error_norm(result),
        jumps=jumps, graph_note=note,
    )


def report_figure(
    result: Result, limits: ReportLimits | None = None, *, index: np.ndarray | None = None
) -> dict[str, Any]:
    """The report's plotly figure as a plain dict (data, layout, frames), ready for ``plotly.io``.

    Panels: the formation in a window that follows it (robots, desired places, the structure's outline,
    the virtual centre, the graph's links), an overview of the whole paths, I(t) of Eq. (43), the
    position errors ||(xe, ye)|| and the heading errors thetae of Eq. (14). One frame per decimated
    sample moves the robots, the places, the outline, the links, the follow window and the time cursors.
    ``index``: I(t) of Eq. (43) when already computed (it costs O(N^2 n_t)).
    """
    try:
        from plotly.subplots import make_subplots
    except ImportError:
        raise VsformError("the HTML report needs plotly: pip install 'vsform[viewer]'") from None

    limits = limits or ReportLimits()
    sc = _scene(result, limits, index)
    n = result.n_robots
    t = result.t
    names = list(result.names)
    pos = result.pose[..., :2]
    des = result.desired[..., :2]
    all_xy = np.concatenate([pos.reshape(-1, 2), des.reshape(-1, 2)])
    finite_xy = all_xy[np.all(np.isfinite(all_xy), axis=1)]
    if finite_xy.size == 0:
        finite_xy = np.zeros((1, 2))
    lo, hi = finite_xy.min(axis=0), finite_xy.max(axis=0)
    extent = float(max(hi - lo)) or 1.0
    dx = _decimals(extent)
    dt = _decimals(max(abs(float(t[-1])), 1e-9) if t.size else 1.0, 7)
    colors = [_color(i) for i in range(n)]
    show_names = n <= 12

    # Follow window: centred on the desired places' centroid; wide enough for the places at all times
    # and for the robots in most frames (robots far away early on stay visible in the overview).
    fk = sc.frames
    centroid = des[fk].mean(axis=1)
    des_spread = np.max(np.abs(des[fk] - centroid[:, None, :]), initial=0.0)
    rob_spread = np.max(np.abs(pos[fk] - centroid[:, None, :]), axis=(1, 2)) if fk.size else np.zeros(1)
    half = 1.15 * max(float(des_spread), float(np.quantile(rob_spread, 0.8)) if rob_spread.size else 0.0)
    if not math.isfinite(half) or half <= 0:
        half = max(extent, 1.0) * 0.1

    fig = make_subplots(
        rows=4, cols=2, column_widths=[0.56, 0.44], horizontal_spacing=0.07, vertical_spacing=0.06,
        specs=[[{"rowspan": 4}, {}], [None, {}], [None, {}], [None, {}]],
        subplot_titles=("formation (view follows it)", "overview: whole paths",
                        "formation index I(t), Eq. (43)  [m²]", "position error ‖(xe, ye)‖ per robot  [m]",
                        "heading error θe per robot  [rad]"),
    )
    k0 = int(fk[0]) if fk.size else 0

    def robot_marker(k: int, size: int) -> dict[str, Any]:
        return {"symbol": "arrow", "size": size, "color": colors,
                "angle": _list(_heading_angle(result.pose[k, :, 2]), 2), "line": {"width": 1, "color": "#222"}}

    animated: list[dict[str, Any]] = []  # traces moved by frames, in order

    def add(trace: dict[str, Any], row: int, col: int, moving: bool) -> None:
        fig.add_trace(trace, row=row, col=col)
        if moving:
            animated.append(trace)

    coupled_edges = sc.edges[sc.coupled] if sc.edges.size else sc.edges
    loose_edges = sc.edges[~sc.coupled] if sc.edges.size else sc.edges

    def edge_text(edges_sel: np.ndarray, gains_sel: np.ndarray) -> list[str]:
        out = []
        for (i, j), g in zip(edges_sel.tolist(), gains_sel.tolist(), strict=True):
            label = f"{names[i]}–{names[j]}: c̃x={g[0]:g}, c̃y={g[1]:g}, c̃θ={g[2]:g}"
            out += [label, label, ""]
        return out

    lx, ly = _segments(pos[k0], coupled_edges, dx)
    add({"type": "scatter", "uid": UID_LINKS, "name": "links (coupled)", "x": lx, "y": ly, "mode": "lines",
         "line": {"color": "#555", "width": 1.5}, "hoverinfo": "text",
         "text": edge_text(coupled_edges, sc.gains[sc.coupled] if sc.edges.size else sc.gains)}, 1, 1, True)
    ux, uy = _segments(pos[k0], loose_edges, dx)
    add({"type": "scatter", "uid": UID_UNCOUPLED, "name": "links (no coupling)", "x": ux, "y": uy, "mode": "lines",
         "line": {"color": "#999", "width": 1, "dash": "dot"}, "hoverinfo": "skip",
         "visible": True if loose_edges.size else "legendonly"}, 1, 1, True)
    ring = [*sc.outline, sc.outline[0]] if len(sc.outline) > 2 else list(sc.outline)

    def outline_xy(k: int) -> tuple[list[Any], list[Any]]:
        return _list(des[k, ring, 0], dx), _list(des[k, ring, 1], dx)

    ox, oy = outline_xy(k0)
    add({"type": "scatter", "uid": UID_STRUCTURE, "name": "virtual structure", "x": ox, "y": oy, "mode": "lines",
         "line": {"color": "rgba(80,80,200,0.55)", "width": 1.5}, "fill": "toself",
         "fillcolor": "rgba(120,120,230,0.08)", "hoverinfo": "skip"}, 1, 1, True)
    add({"type": "scatter", "uid": UID_DESIRED, "name": "desired places", "x": _list(des[k0, :, 0], dx),
         "y": _list(des[k0, :, 1], dx), "mode": "markers",
         "marker": {"symbol": "circle-open", "size": 12, "color": colors, "line": {"width": 2}},
         "text": [f"desired place of {s}" for s in names], "hoverinfo": "text"}, 1, 1, True)
    if sc.centre is not None:
        add({"type": "scatter", "uid": UID_CENTRE, "name": "virtual centre", "x": _list(sc.centre[k0:k0 + 1, 0], dx),
             "y": _list(sc.centre[k0:k0 + 1, 1], dx), "mode": "markers",
             "marker": {"symbol": "x-thin", "size": 11, "line": {"width": 2, "color": "#333"}},
             "hoverinfo": "name"}, 1, 1, True)
    add({"type": "scatter", "uid": UID_ROBOTS, "name": "robots", "x": _list(pos[k0, :, 0], dx),
         "y": _list(pos[k0, :, 1], dx), "mode": "markers+text" if show_names else "markers",
         "marker": robot_marker(k0, 16), "text": names, "textposition": "top center",
         "textfont": {"size": 10}, "hovertemplate": "%{text}<br>x=%{x}<br>y=%{y}<extra></extra>"}, 1, 1, True)

    # Overview: whole paths (static), desired centre path, and the robots now.
    path_points = max(200, limits.max_points // (8 * n))
    for i in range(n):
        # a path bends where x or y turns: keep both coordinates' extrema
        path_idx = np.union1d(decimate(pos[:, i, 0], path_points // 2), decimate(pos[:, i, 1], path_points // 2))
        fig.add_trace({"type": "scatter", "name": names[i], "legendgroup": names[i], "showlegend": False,
                       "x": _list(pos[path_idx, i, 0], dx), "y": _list(pos[path_idx, i, 1], dx), "mode": "lines",
                       "line": {"color": colors[i], "width": 1}, "opacity": 0.6, "hoverinfo": "skip"}, row=1, col=2)
    if sc.centre is not None:
        path_idx = np.union1d(decimate(sc.centre[:, 0], path_points), decimate(sc.centre[:, 1], path_points))
        fig.add_trace({"type": "scatter", "name": "virtual centre path", "showlegend": False,
                       "x": _list(sc.centre[path_idx, 0], dx), "y": _list(sc.centre[path_idx, 1], dx),
                       "mode": "lines", "line": {"color": "#333", "width": 1, "dash": "dash"},
                       "hoverinfo": "skip"}, row=1, col=2)
    add({"type": "scatter", "uid": UID_OVERVIEW_ROBOTS, "name": "robots (overview)", "showlegend": False,
         "x": _list(pos[k0, :, 0], dx), "y": _list(pos[k0, :, 1], dx), "mode": "markers",
         "marker": robot_marker(k0, 10), "text": names, "hoverinfo": "text"}, 1, 2, True)

    # Time series: I(t), ||(xe, ye)||, thetae; decimated, min/max preserving.
    per_trace = max(200, limits.max_points // (2 * n + 1))
    i_idx = decimate(sc.index, per_trace)
    fig.add_trace({"type": "scatter", "name": "I(t)", "showlegend": False, "x": _list(t[i_idx], dt),
                   "y": _list(sc.index[i_idx], _decimals(float(np.nanmax(np.abs(sc.index), initial=1.0)), 7)),
                   "mode": "lines", "line": {"color": "#222", "width": 1.5},
                   "hovertemplate": "t=%{x} s<br>I=%{y}<extra></extra>"}, row=2, col=2)
    e_scale = _decimals(float(np.nanmax(sc.error_norm, initial=1.0)), 7)
    th_err = result.error[..., 2]
    th_scale = _decimals(float(np.nanmax(np.abs(th_err), initial=1.0)), 7)
    for i in range(n):
        e_idx = decimate(sc.error_norm[:, i], per_trace)
        fig.add_trace({"type": "scatter", "name": names[i], "legendgroup": names[i], "showlegend": show_names,
                       "x": _list(t[e_idx], dt), "y": _list(sc.error_norm[e_idx, i], e_scale), "mode": "lines",
                       "line": {"color": colors[i], "width": 1.2},
                       "hovertemplate": f"{html.escape(names[i])}<br>t=%{{x}} s<br>‖e‖=%{{y}} m<extra></extra>"},
                      row=3, col=2)
        h_idx = decimate(th_err[:, i], per_trace)
        fig.add_trace({"type": "scatter", "name": names[i], "legendgroup": names[i], "showlegend": False,
                       "x": _list(t[h_idx], dt), "y": _list(th_err[h_idx, i], th_scale), "mode": "lines",
                       "line": {"color": colors[i], "width": 1.2},
                       "hovertemplate": f"{html.escape(names[i])}<br>t=%{{x}} s<br>θe=%{{y}} rad<extra></extra>"},
                      row=4, col=2)
    ranges = {
        2: _range(float(np.nanmin(sc.index, initial=0.0)), float(np.nanmax(sc.index, initial=1.0))),
        3: _range(float(np.nanmin(sc.error_norm, initial=0.0)), float(np.nanmax(sc.error_norm, initial=1.0))),
        4: _range(float(np.nanmin(th_err, initial=0.0)), float(np.nanmax(th_err, initial=1.0))),
    }
    for row in (2, 3, 4):
        add({"type": "scatter", "uid": f"{UID_CURSOR}-{row}", "name": "time cursor", "showlegend": False,
             "x": [float(t[k0]), float(t[k0])], "y": ranges[row], "mode": "lines",
             "line": {"color": "#e4572e", "width": 2}, "hoverinfo": "skip"}, row, 2, True)

    fig.update_layout(template="plotly_white")
    fig_dict = fig.to_plotly_json()
    data = fig_dict["data"]
    layout: dict[str, Any] = fig_dict["layout"]
    anim_ids = [next(k for k, tr in enumerate(data) if tr.get("uid") == a["uid"]) for a in animated]

    # Axes: equal scale on both planes; fixed ranges so that nothing rescales while playing.
    c0 = centroid[0] if fk.size else np.zeros(2)
    layout["xaxis"].update({"title": {"text": "x [m]"}, "range": _list(c0[0] + np.array([-half, half]), dx)})
    layout["yaxis"].update({"title": {"text": "y [m]"}, "range": _list(c0[1] + np.array([-half, half]), dx),
                            "scaleanchor": "x", "scaleratio": 1})
    layout["xaxis2"].update({"range": _range(lo[0], hi[0])})
    layout["yaxis2"].update({"range": _range(lo[1], hi[1]), "scaleanchor": "x2", "scaleratio": 1})
    t_range = _range(float(t[0]), float(t[-1]), 0.01) if t.size else [0.0, 1.0]
    for row, ax in ((2, "3"), (3, "4"), (4, "5")):
        layout[f"xaxis{ax}"].update({"range": t_range, **({"matches": "x5"} if ax != "5" else {})})
        layout[f"yaxis{ax}"].update({"range": ranges[row]})
    layout["xaxis5"]["title"] = {"text": "t [s]"}
    shapes = []
    for tp in sc.jumps:
        for ax in ("3", "4", "5"):
            shapes.append({"type": "line", "xref": f"x{ax}", "yref": f"y{ax} domain", "x0": tp, "x1": tp, "y0": 0,
                           "y1": 1, "line": {"color": "#888", "width": 1, "dash": "dot"}})
    layout["shapes"] = shapes

    frames = []
    steps = []
    for m, k in enumerate(fk.tolist()):
        name = f"f{m}"
        fd: list[dict[str, Any]] = []
        for a in animated:
            uid = a["uid"]
            if uid == UID_LINKS:
                x, y = _segments(pos[k], coupled_edges, dx)
                fd.append({"x": x, "y": y})
            elif uid == UID_UNCOUPLED:
                x, y = _segments(pos[k], loose_edges, dx)
                fd.append({"x": x, "y": y})
            elif uid == UID_STRUCTURE:
                x, y = outline_xy(k)
                fd.append({"x": x, "y": y})
            elif uid == UID_DESIRED:
                fd.append({"x": _list(des[k, :, 0], dx), "y": _list(des[k, :, 1], dx)})
            elif uid == UID_CENTRE and sc.centre is not None:
                fd.append({"x": _list(sc.centre[k:k + 1, 0], dx), "y": _list(sc.centre[k:k + 1, 1], dx)})
            elif uid in (UID_ROBOTS, UID_OVERVIEW_ROBOTS):
                # frames merge into the traces: only the moving attributes travel
                fd.append({"x": _list(pos[k, :, 0], dx), "y": _list(pos[k, :, 1], dx),
                           "marker": {"angle": _list(_heading_angle(result.pose[k, :, 2]), 2)}})
            else:  # a time cursor
                row = int(uid.rsplit("-", 1)[1])
                fd.append({"x": [float(np.round(t[k], dt))] * 2, "y": ranges[row]})
        c = centroid[m]
        frames.append({
            "name": name, "data": fd, "traces": anim_ids,
            "layout": {"xaxis": {"range": _list(c[0] + np.array([-half, half]), dx)},
                       "yaxis": {"range": _list(c[1] + np.array([-half, half]), dx)}},
        })
        steps.append({"label": f"{t[k]:.6g}", "method": "animate",
                      "args": [[name], {"mode": "immediate", "frame": {"duration": 0, "redraw": True},
                                        "transition": {"duration": 0}}]})

    layout.update({
        "height": 880, "margin": {"l": 60, "r": 20, "t": 40, "b": 70}, "hovermode": "closest",
        "legend": {"x": 0.005, "y": 0.995, "xanchor": "left", "yanchor": "top", "bgcolor": "rgba(255,255,255,0.8)",
                   "bordercolor": "#ddd", "borderwidth": 1, "font": {"size": 10}},
        "sliders": [{"active": 0, "steps": steps, "x": 0.16, "len": 0.84, "y": 0, "yanchor": "top", "pad": {"t": 30},
                     "currentvalue": {"prefix": "t = ", "suffix": " s", "visible": True, "xanchor": "left"},
                     "transition": {"duration": 0}}],
        "updatemenus": [{"type": "buttons", "direction": "left", "showactive": False, "x": 0.0, "y": 0,
                         "xanchor": "left", "yanchor": "top", "pad": {"t": 38, "r": 10},
                         "buttons": [
                             {"label": "▶ play", "method": "animate",
                              "args": [None, {"frame": {"duration": limits.frame_ms, "redraw": True},
                                              "fromcurrent": True, "transition": {"duration": 0},
                                              "mode": "immediate"}]},
                             {"label": "❚❚ pause", "method": "animate",
                              "args": [[None], {"frame": {"duration": 0, "redraw": False},
                                                "transition": {"duration": 0}, "mode": "immediate"}]},
                         ]}],
    })
    return {"data": data, "layout": layout, "frames": frames}


# ----------------------------------------------------------------------------------------------------
# HTML
# ----------------------------------------------------------------------------------------------------

_CSS = """
body { font-family: system-ui, -apple-system, 'Segoe UI', sans-serif; margin: 0 auto; max-width: 1400px;
       padding: 0 16px 40px; color: #222; }
h1 { font-size: 1.5em; margin: 18px 0 4px; } h2 { font-size: 1.15em; margin-top: 28px; }
.sub { color: #555; margin: 0 0 8px; } .note { color: #a33; }
.badge { display: inline-block; padding: 1px 8px; border-radius: 10px; font-size: 0.85em; margin-right: 6px;
         background: #eee; }
.ok { background: #d9f2d9; color: #135713; } .bad { background: #f8d7d7; color: #7a1212; }
.info { background: #e3ecf7; color: #1d3f66; }
table { border-collapse: collapse; font-size: 0.9em; } td, th { border: 1px solid #ddd; padding: 3px 8px;
         text-align: left; vertical-align: top; } th { background: #f5f5f5; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
pre { background: #f7f7f7; border: 1px solid #e5e5e5; padding: 10px; overflow: auto; max-height: 480px;
      font-size: 0.85em; }
.tablewrap { overflow: auto; max-height: 520px; }
"""

# Clicking a point of the time plots moves the slider (and everything) to the nearest frame.
_SEEK_JS = """
var gd = document.getElementById('{plot_id}');
var times = %s;
gd.on('plotly_click', function (ev) {
  var p = ev && ev.points && ev.points[0];
  if (!p || !p.xaxis || ['x3', 'x4', 'x5'].indexOf(p.xaxis._id) < 0) { return; }
  var best = 0;
  for (var m = 1; m < times.length; m++) {
    if (Math.abs(times[m] - p.x) < Math.abs(times[best] - p.x)) { best = m; }
  }
  Plotly.animate(gd, ['f' + best], {mode: 'immediate', frame: {duration: 0, redraw: true},
                                   transition: {duration: 0}});
});
"""


def _fmt(value: Any) -> str:
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, list | tuple):
        return ", ".join(_fmt(v) for v in value)
    return str(value)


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
        vals = "; ".join(f"{html.escape(str(k))} = {html.escape(_fmt(v))}" for k, v in values.items())
        rows.append(f"<tr><td><span class='badge {cls}'>{word}</span></td><td>{html.escape(str(c.get('name', '')))}"
                    f"</td><td>{html.escape(str(c.get('detail', '')))}</td><td>{vals}</td></tr>")
    return (head + "<table><tr><th>verdict</th><th>condition</th><th>detail</th><th>values</th></tr>"
            + "".join(rows) + "</table>")


def _metrics_table(metrics: Mapping[str, Any]) -> str:
    rows = "".join(
        f"<tr><td>{html.escape(str(k))}</td><td class='num'>{html.escape(_fmt(v))}</td></tr>"
        for k, v in metrics.items()
    )
    return f"<table><tr><th>quantity</th><th>value</th></tr>{rows}</table>"


def run_metrics(result: Result, index: np.ndarray | None = None) -> dict[str, Any]:
    """A few numbers of a run for the report: I of Eq. (43) at the start, its peak and its end value;
    the largest position error ||(xe, ye)|| and heading error |thetae| of Eq. (14) at the end.
    ``index``: I(t) when already computed."""
    idx = formation_index(result) if index is None else np.asarray(index)
    en = tracking_error_norm(result)
    k = int(np.argmax(idx)) if idx.size else 0
    return {
        "robots": result.n_robots,
        "law": result.law,
        "samples": result.n_t,
        "duration [s]": float(result.t[-1]) if result.n_t else 0.0,
        "I(0) [m²]": float(idx[0]),
        "peak I [m²]": float(idx[k]),
        "time of peak I [s]": float(result.t[k]),
        "I at the end [m²]": float(idx[-1]),
        "max ‖(xe, ye)‖ at the end [m]": float(en[-1].max()),
        "max |θe| at the end [rad]": float(np.abs(result.error[-1, :, 2]).max()),
    }


def _plotly_html(fig: dict[str, Any], div_id: str, post_script: str | None = None) -> str:
    """The figure as an HTML div with plotly.js inline (no network); a fixed div id keeps the file
    deterministic (the same run gives the same bytes)."""
    try:
        import plotly.io as pio
    except ImportError:
        raise VsformError("the HTML report needs plotly: pip install 'vsform[viewer]'") from None
    return pio.to_html(fig, include_plotlyjs=True, full_html=False, auto_play=False, validate=False,
                       config={"displaylogo": False, "responsive": True, "showSendToCloud": False, "scrollZoom": False},
                       post_script=post_script, default_height="auto", div_id=div_id)


# plotly.js rejects the promise of an animation that is interrupted (pause, or the slider moved while
# playing) with no reason, and its buttons do not catch it: the browser would report an "Uncaught (in
# promise) undefined" error at every pause. Only that reason-less rejection is silenced.
_INTERRUPT_JS = """
window.addEventListener('unhandledrejection', function (ev) {
  if (ev.reason === undefined) { ev.preventDefault(); }
});
"""


def _page(title: str, body: str) -> str:
    return (f"<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'>"
            f"<meta name='viewport' content='width=device-width, initial-scale=1'>"
            f"<title>{html.escape(title)}</title><style>{_CSS}</style><script>{_INTERRUPT_JS}</script></head>"
            f"<body>\n{body}\n</body></html>\n")


def build_report(
    result: Result,
    check_report: Any = None,
    *,
    metrics: Mapping[str, Any] | None = None,
    limits: ReportLimits | None = None,
) -> str:
    """The HTML text of a run's report (see the module's docstring).

    Parameters
    ----------
    result : the run
    check_report : a :class:`~vsform.core.conditions.CheckReport`, its ``to_dict()``, or a summary holding one
        (``summary.json``); None computes it from ``result.scenario``
    metrics : extra numbers to show (e.g. the ``metrics`` of ``summary.json``), name -> value
    limits : how much of a long run goes in (frames, points)
    """
    limits = limits or ReportLimits()
    index = formation_index(result)
    fig = report_figure(result, limits, index=index)
    frames = frame_indices(result.t, limits.max_frames,
                           [float(p["time"]) for p in result.scenario.get("perturbations", []) or []])
    seek = _SEEK_JS % json.dumps([float(x) for x in result.t[frames]])
    div = _plotly_html(fig, "vsform-report", post_script=seek)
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
    from vsform.sim.check import check
    from vsform.config.load import scenario_from_dict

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
    check report and the metrics stored there are used; otherwise the check is computed.
    Returns the path written.
    """
    directory = Path(directory)
    if check_report is None or metrics is None:
        summary = _read_summary(directory / "summary.json")
        if summary is not None:
            if check_report is None:
                check_report = check_dict(summary)
            if metrics is None:
                metrics = _summary_metrics(summary)
    text = build_report(result, check_report, metrics=metrics, limits=limits)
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
    if not path.exists():
        return None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ScenarioError(f"{path}: not a JSON summary ({exc})") from None
    return data if isinstance(data, dict) else None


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
            elif _is_number(v):
                out[key] = v

    inner = summary.get("metrics")
    walk("", inner if isinstance(inner, Mapping) else summary)
    return out or None


# ----------------------------------------------------------------------------------------------------
# Sweeps
# ----------------------------------------------------------------------------------------------------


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


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _has_value(rows: Sequence[Mapping[str, Any]], column: str) -> bool:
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
    are not a vsform sweep's; :func:`write_sweep_report` reads a sweep's own from its ``sweep.json``):
    :data:`ID_COLUMNS` (run, run_id, seed, ...) are neither. If the table has columns named as the
    metrics of :data:`vsform.sweep.METRICS`, those (the ones holding a number other than NaN) are the metrics and every
    other column with values is a parameter. Else a column whose values repeat across rows (grid
    values, a categorical setting) or that holds text is a parameter, and a numeric column whose values
    do not repeat is a metric.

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
            if not any(_is_number(r.get(c)) for r in rows):
                raise ScenarioError(f"sweep table: metric {c!r} holds no numbers")
    known: list[str] = []
    if metrics is None and parameters is None:
        from vsform.sweep import METRICS

        known = [c for c in columns if c in METRICS]
        metrics = [c for c in known if _has_value(rows, c)] if known else None
    if parameters is None:
        chosen = set(metrics or ()) | set(known)
        params = []
        for c in columns:
            if c in chosen or c.lower() in ID_COLUMNS:
                continue
            vals = [r.get(c) for r in rows if r.get(c) is not None]
            if not vals:
                continue
            textual = any(not _is_number(v) for v in vals)
            repeats = len({json.dumps(v, sort_keys=True, default=str) for v in vals}) < len(vals)
            if textual or (repeats and metrics is None) or (metrics is not None and c not in chosen):
                params.append(c)
        parameters = params
    if metrics is None:
        metrics = [c for c in columns if c not in parameters and c.lower() not in ID_COLUMNS
                   and any(_is_number(r.get(c)) for r in rows)
                   and all(_is_number(r.get(c)) or r.get(c) is None for r in rows)]
    return list(parameters), list(metrics)


def sweep_figure(
    rows: Sequence[Mapping[str, Any]], parameters: Sequence[str], metrics: Sequence[str]
) -> dict[str, Any] | None:
    """One panel per metric against the first numeric parameter (else the first parameter); markers for
    every run, a line through the mean per value; one colour per combination of the other parameters
    (legend shared across panels)."""
    from plotly.subplots import make_subplots

    if not metrics or not rows:
        return None
    cols = 2 if len(metrics) > 1 else 1
    nrows = math.ceil(len(metrics) / cols)
    fig = make_subplots(rows=nrows, cols=cols, subplot_titles=list(metrics), vertical_spacing=min(0.12, 0.5 / nrows))
    numeric = [p for p in parameters if all(_is_number(r.get(p)) or r.get(p) is None for r in rows)]
    xname = numeric[0] if numeric else (parameters[0] if parameters else None)
    others = [p for p in parameters if p != xname]

    def key(r: Mapping[str, Any]) -> str:
        return ", ".join(f"{p}={_fmt(r.get(p))}" for p in others) if others else "all runs"

    groups: dict[str, list[Mapping[str, Any]]] = {}
    for r in rows:
        groups.setdefault(key(r), []).append(r)
    for gi, (gname, grows) in enumerate(groups.items()):
        color = _color(gi)
        for mi, metric in enumerate(metrics):
            row, col = mi // cols + 1, mi % cols + 1
            pts: list[tuple[Any, float]] = []
            for k, r in enumerate(grows):
                x, y = (r.get(xname) if xname else k), r.get(metric)
                if x is not None and isinstance(y, int | float) and _is_number(y) and math.isfinite(y):
                    pts.append((x, float(y)))
            if not pts:
                continue
            xs = [p[0] for p in pts]
            ys = [p[1] for p in pts]
            fig.add_trace({"type": "scatter", "mode": "markers", "x": xs, "y": ys, "name": gname,
                           "legendgroup": gname, "showlegend": False, "marker": {"color": color, "size": 7,
                                                                                 "opacity": 0.6}},
                          row=row, col=col)
            means: dict[Any, list[float]] = {}
            for x, y in pts:
                means.setdefault(x, []).append(y)
            try:
                order = sorted(means)
            except TypeError:
                order = list(means)
            fig.add_trace({"type": "scatter", "mode": "lines", "x": order,
                           "y": [float(np.mean(means[x])) for x in order], "name": gname, "legendgroup": gname,
                           "showlegend": mi == 0, "line": {"color": color}}, row=row, col=col)
            fig.update_xaxes(title_text=xname or "run", row=row, col=col)
    fig.update_layout(height=max(360, 320 * nrows), template="plotly_white", margin={"l": 60, "r": 20, "t": 50,
                                                                                       "b": 40},
                      legend={"title": {"text": ", ".join(others) or None}} if others else {})
    return fig.to_plotly_json()


def build_sweep_report(
    rows: Sequence[Mapping[str, Any]],
    *,
    parameters: Sequence[str] | None = None,
    metrics: Sequence[str] | None = None,
    title: str = "sweep",
) -> str:
    """The HTML text of a sweep's report: its metric table and one plot per metric (see
    :func:`sweep_columns` for how parameters and metrics are told apart when not given)."""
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
            cls = " class='num'" if _is_number(v) else ""
            cells.append(f"<td{cls}>{'' if v is None else html.escape(_fmt(v))}</td>")
        body_rows.append("<tr>" + "".join(cells) + "</tr>")
    fig = sweep_figure(rows, params, mets)
    parts = [
        f"<h1>{html.escape(title)}</h1>",
        f"<p class='sub'>{len(rows)} runs; parameters: {html.escape(', '.join(params) or 'none')}; "
        f"metrics: {html.escape(', '.join(mets) or 'none')}</p>",
    ]
    if fig is not None:
        parts.append(_plotly_html(fig, "vsform-sweep"))
    else:
        parts.append("<p class='note'>no numeric metric to plot</p>")
    parts += ["<h2>Metric table</h2>",
              f"<div class='tablewrap'><table id='metrics'><tr>{head}</tr>{''.join(body_rows)}</table></div>",
              "<p class='sub'>vsform — Sadowska et al., Int. J. Control 84(11), 2011.</p>"]
    return _page(f"vsform sweep: {title}", "\n".join(parts))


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
    and metrics not given are the sweep's own (:func:`vsform.sweep.read_table_roles`: ``case``, the grid's
    and samples' keys; the metrics of :data:`vsform.sweep.METRICS` not NaN throughout the table); for other
    tables they are guessed (:func:`sweep_columns`).
    """
    path = Path(path)
    if isinstance(rows, str | Path):
        source = Path(rows)
        table = read_rows(source)
        title = title or source.stem
        if parameters is None or metrics is None:
            from vsform.sweep import read_table_roles

            roles = read_table_roles(source.parent)
            if roles is not None:
                order = list(dict.fromkeys(k for r in table for k in r))  # the table's columns, in its order
                if parameters is None:
                    parameters = [c for c in order if c in roles[0]]
                if metrics is None:
                    metrics = [c for c in order if c in roles[1] and _has_value(table, c)]
    else:
        table = [dict(r) for r in rows]
    text = build_sweep_report(table, parameters=parameters, metrics=metrics, title=title or "sweep")
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return path
