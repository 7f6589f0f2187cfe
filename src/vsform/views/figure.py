"""The report's plotly figures, as plain dicts: a run's (:func:`report_figure`: the animated formation,
an overview of the paths, I(t) of Eq. (43) and the errors of Eq. (14) with time cursors) and a sweep's
(:func:`sweep_figure`: small multiples, metrics by rows, parameters as axis, colours, columns and line
styles, :func:`sweep_layout`), and the numbers they are drawn from: decimated time series
(:func:`decimate`), the virtual centre (:func:`virtual_centre`), the communication graph
(:func:`graph_edges`). Frames and the structure's outline come from :mod:`vsform.views.frames`.

Long runs are decimated so that the page stays small: at most ``ReportLimits.max_frames`` animation
frames (the samples at perturbations are always kept) and about ``ReportLimits.max_points`` time-series
points in all (min/max per bucket, so peaks survive). Numbers are rounded to about six significant
digits of the scene's extent. Figures are built from results only; nothing here simulates.

plotly is an optional dependency (``pip install 'vsform[viewer]'``).
"""

from __future__ import annotations

import html
import json
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, TypeGuard

import numpy as np

from vsform.build import build_graph
from vsform.config.load import scenario_from_dict
from vsform.errors import VsformError
from vsform.result import Result, formation_index, tracking_error_norm
from vsform.views.frames import frame_indices, structure_outline
from vsform.views.style import (
    CURSOR_COLOR,
    INDEX_COLOR,
    LINK_COLOR,
    PLOTLY_DASH,
    STRUCTURE_COLOR,
    robot_colors,
    robot_names,
    series_style,
)
from vsform.views.table import is_number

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


def graph_edges(scenario: Mapping[str, Any]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The communication graph of a resolved scenario: 0-based edges (E, 2), whether each carries a
    coupling (E,) (False for every edge of a tracking-only scenario), and the gains (E, 3)
    (ct_x, ct_y, ct_theta)."""
    sc = scenario_from_dict(dict(scenario), "result.scenario")
    g = build_graph(sc)
    coupled = g.active() & (not sc.tracking_only)
    gains = np.column_stack([g.ct_x, g.ct_y, g.ct_theta]) if g.n_edges else np.zeros((0, 3))
    return g.edges.copy(), np.asarray(coupled, dtype=bool), gains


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


def _rgba(color: str, alpha: float) -> str:
    """A hex colour with an opacity, as CSS rgba()."""
    r, g, b = (int(color[k : k + 2], 16) for k in (1, 3, 5))
    return f"rgba({r},{g},{b},{alpha:g})"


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
        from plotly.subplots import make_subplots  # optional extra [viewer]: only the HTML report needs plotly
    except ImportError:
        raise VsformError("the HTML report needs plotly: pip install 'vsform[viewer]'") from None

    limits = limits or ReportLimits()
    sc = _scene(result, limits, index)
    n = result.n_robots
    t = result.t
    names = robot_names(result)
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
    colors = robot_colors(n)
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
                        "formation index <i>I</i>(<i>t</i>), Eq. (43)  [m²]",
                        "position error ‖(<i>x</i><sub>e</sub>, <i>y</i><sub>e</sub>)‖ per robot  [m]",
                        "heading error <i>θ</i><sub>e</sub> per robot  [rad]"),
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
         "line": {"color": LINK_COLOR, "width": 1.5}, "hoverinfo": "text",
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
         "line": {"color": _rgba(STRUCTURE_COLOR, 0.6), "width": 1.5, "dash": "dash"}, "fill": "toself",
         "fillcolor": _rgba(STRUCTURE_COLOR, 0.08), "hoverinfo": "skip"}, 1, 1, True)
    add({"type": "scatter", "uid": UID_DESIRED, "name": "desired places", "x": _list(des[k0, :, 0], dx),
         "y": _list(des[k0, :, 1], dx), "mode": "markers",
         "marker": {"symbol": "circle-open", "size": 12, "color": colors, "line": {"width": 2}},
         "text": [f"desired place of {s}" for s in names], "hoverinfo": "text"}, 1, 1, True)
    if sc.centre is not None:
        add({"type": "scatter", "uid": UID_CENTRE, "name": "virtual centre", "x": _list(sc.centre[k0:k0 + 1, 0], dx),
             "y": _list(sc.centre[k0:k0 + 1, 1], dx), "mode": "markers",
             "marker": {"symbol": "x-thin", "size": 11, "line": {"width": 2, "color": STRUCTURE_COLOR}},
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
                       "mode": "lines", "line": {"color": STRUCTURE_COLOR, "width": 1, "dash": "dash"},
                       "hoverinfo": "skip"}, row=1, col=2)
    add({"type": "scatter", "uid": UID_OVERVIEW_ROBOTS, "name": "robots (overview)", "showlegend": False,
         "x": _list(pos[k0, :, 0], dx), "y": _list(pos[k0, :, 1], dx), "mode": "markers",
         "marker": robot_marker(k0, 10), "text": names, "hoverinfo": "text"}, 1, 2, True)

    # Time series: I(t), ||(xe, ye)||, thetae; decimated, min/max preserving.
    per_trace = max(200, limits.max_points // (2 * n + 1))
    i_idx = decimate(sc.index, per_trace)
    fig.add_trace({"type": "scatter", "name": "I(t)", "showlegend": False, "x": _list(t[i_idx], dt),
                   "y": _list(sc.index[i_idx], _decimals(float(np.nanmax(np.abs(sc.index), initial=1.0)), 7)),
                   "mode": "lines", "line": {"color": INDEX_COLOR, "width": 1.5},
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
             "line": {"color": CURSOR_COLOR, "width": 2}, "hoverinfo": "skip"}, row, 2, True)

    fig.update_layout(template="plotly_white")
    fig_dict = fig.to_plotly_json()
    data = fig_dict["data"]
    layout: dict[str, Any] = fig_dict["layout"]
    anim_ids = [next(k for k, tr in enumerate(data) if tr.get("uid") == a["uid"]) for a in animated]

    # Axes: equal scale on both planes; fixed ranges so that nothing rescales while playing.
    c0 = centroid[0] if fk.size else np.zeros(2)
    layout["xaxis"].update({"title": {"text": "<i>x</i> [m]"}, "range": _list(c0[0] + np.array([-half, half]), dx)})
    layout["yaxis"].update({"title": {"text": "<i>y</i> [m]"}, "range": _list(c0[1] + np.array([-half, half]), dx),
                            "scaleanchor": "x", "scaleratio": 1})
    layout["xaxis2"].update({"range": _range(lo[0], hi[0])})
    layout["yaxis2"].update({"range": _range(lo[1], hi[1]), "scaleanchor": "x2", "scaleratio": 1})
    t_range = _range(float(t[0]), float(t[-1]), 0.01) if t.size else [0.0, 1.0]
    for row, ax in ((2, "3"), (3, "4"), (4, "5")):
        layout[f"xaxis{ax}"].update({"range": t_range, **({"matches": "x5"} if ax != "5" else {})})
        layout[f"yaxis{ax}"].update({"range": ranges[row]})
    layout["xaxis5"]["title"] = {"text": "<i>t</i> [s]"}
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
# The sweep's figure
# ----------------------------------------------------------------------------------------------------


def format_value(value: Any) -> str:
    """A cell as text: yes/no, floats to 6 significant digits (infinities as ∞), lists joined by commas."""
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        if math.isinf(value):
            return "∞" if value > 0 else "−∞"
        return f"{value:.6g}"
    if isinstance(value, list | tuple):
        return ", ".join(format_value(v) for v in value)
    return str(value)


METRIC_MEANINGS = {
    "I_pre": ("m²", "the formation index I (43) in formation: its mean over the baseline window before the "
                    "perturbation"),
    "I_peak": ("m²", "the peak of I after the perturbation"),
    "t_peak": ("s", "when that peak comes, after the perturbation"),
    "I_integral": ("m² s", "the integral of I from the perturbation to the end"),
    "recovery_time": ("s", "from the perturbation until I − I_pre stays below the recovery fraction of its "
                           "peak (∞: not by the end)"),
    "I_final": ("m²", "I at the end of the run"),
    "e_peak": ("m", "the largest position error ‖(xe, ye)‖ (14) of any robot after the perturbation"),
    "e_final": ("m", "the largest position error at the end"),
    "net_loss_rate": ("", "the share of messages lost"),
    "net_coupling_in_use": ("", "the share of coupling terms in use (fresh enough messages)"),
    "net_mean_age": ("s", "the mean age of the messages in use"),
    "net_fallback": ("", "leader–follower: the share of follower steps on the fallback"),
}
"""Unit and meaning of each metric of a vsform sweep (:data:`vsform.views.table.METRICS`)."""


def metric_title(metric: str) -> str:
    """A metric's axis title: its column name and unit."""
    unit = METRIC_MEANINGS.get(metric, ("", ""))[0]
    return f"{metric} [{unit}]" if unit else metric


CATEGORICAL_NAMES = frozenset({"robot", "robots", "leader", "case", "law", "type", "topology", "policy",
                               "integrator", "engine", "kind", "mode", "name", "method", "plant"})
"""A numeric parameter whose last key is one of these (``perturbations[1].robot``) names things, not
amounts: it is drawn as categories."""

_MAX_COLOURS = 8
_MAX_FACETS = 4
_MAX_DASHES = 4


@dataclass(frozen=True)
class SweepLayout:
    """How a sweep's parameters are drawn (:func:`sweep_layout`).

    Attributes
    ----------
    x : the parameter along the x axis (None: the runs in order)
    colour : one colour (and legend entry) per value
    facet : one column of panels per value
    dash : one line style (a key in the legend) per value
    averaged : parameters with too many values for a role: the points are means over them
    categorical : the parameters drawn as categories (text, a few values, or named as things)
    values : each parameter's distinct values, in order (numbers ascending)
    """

    x: str | None
    colour: str | None
    facet: str | None
    dash: str | None
    averaged: tuple[str, ...]
    categorical: frozenset[str]
    values: dict[str, list[Any]]


def _key(v: Any) -> str:
    return json.dumps(v, sort_keys=True, default=str)


def _last_key(name: str) -> str:
    return re.split(r"[.\]\[]+", name.strip(".[]"))[-1].lower() if name else ""


def sweep_layout(rows: Sequence[Mapping[str, Any]], parameters: Sequence[str]) -> SweepLayout:
    """Roles of a sweep's parameters in its figure.

    A parameter is categorical when it holds text or booleans, has at most two values, or is named as a
    thing (:data:`CATEGORICAL_NAMES`); else it is an amount. The x axis is the amount with the most values
    (at least three), else the categorical parameter with the most; of the others, the categorical one
    with the most values (up to eight) gets the colours, then one with up to four values the columns of
    panels, then one with up to four values the line styles; the rest are averaged over.
    """
    values: dict[str, list[Any]] = {}
    categorical: set[str] = set()
    for p in parameters:
        seen: dict[str, Any] = {}
        for r in rows:
            v = r.get(p)
            if v is not None:
                seen.setdefault(_key(v), v)
        vals = list(seen.values())
        numeric = bool(vals) and all(is_number(v) for v in vals)
        if numeric:
            vals = sorted(vals)
        values[p] = vals
        if not numeric or len(vals) <= 2 or _last_key(p) in CATEGORICAL_NAMES:
            categorical.add(p)
    used = [p for p in parameters if len(values[p]) > 1]  # a parameter with one value plays no role
    amounts = [p for p in used if p not in categorical and len(values[p]) >= 3]
    x = max(amounts, key=lambda p: len(values[p]), default=None)
    if x is None:
        x = max((p for p in used if p in categorical), key=lambda p: len(values[p]), default=None)
    rest = [p for p in used if p != x]

    def take(pool: list[str], limit: int, prefer_categorical: bool) -> str | None:
        fits = [p for p in pool if len(values[p]) <= limit]
        if prefer_categorical and any(p in categorical for p in fits):
            fits = [p for p in fits if p in categorical]
            return max(fits, key=lambda p: len(values[p]))
        return min(fits, key=lambda p: len(values[p]), default=None)

    colour = take(rest, _MAX_COLOURS, True)
    rest = [p for p in rest if p != colour]
    facet = take([p for p in rest if p in categorical], _MAX_FACETS, True)
    rest = [p for p in rest if p != facet]
    dash = take(rest, _MAX_DASHES, False)
    rest = [p for p in rest if p != dash]
    return SweepLayout(x=x, colour=colour, facet=facet, dash=dash, averaged=tuple(rest),
                       categorical=frozenset(categorical), values=values)


def _finite(v: Any) -> TypeGuard[float]:
    return is_number(v) and math.isfinite(float(v))


def sweep_figure(
    rows: Sequence[Mapping[str, Any]], parameters: Sequence[str], metrics: Sequence[str]
) -> dict[str, Any] | None:
    """A sweep's small multiples: one row of panels per metric and one column per value of the facet
    parameter; in each, the metric against the x parameter (categories for a categorical one), one
    colour per value of the colour parameter and one line style per value of the dash parameter
    (:func:`sweep_layout`). A point is the mean of its runs (repeats, averaged parameters), its bar their
    range; a mean that is infinite (a run that never recovered) is drawn as an open triangle at the top of
    the panel. The legend names the colours and the line styles, a dozen entries at most."""
    try:
        from plotly.subplots import make_subplots  # optional extra [viewer]: only the HTML report needs plotly
    except ImportError:
        raise VsformError("the HTML report needs plotly: pip install 'vsform[viewer]'") from None

    if not metrics or not rows:
        return None
    lay = sweep_layout(rows, parameters)
    facets: list[Any] = lay.values[lay.facet] if lay.facet else [None]
    nrows, ncols = len(metrics), len(facets)
    per_row = 1
    if ncols == 1 and nrows > 1:  # no facets: two metrics a row
        per_row = 2
        ncols, nrows = 2, math.ceil(len(metrics) / 2)
    titles = []
    for mi in range(nrows * ncols):
        if per_row == 2:
            titles.append(metrics[mi] if mi < len(metrics) else "")
        else:
            titles.append(f"{lay.facet} = {format_value(facets[mi % ncols])}" if lay.facet and mi < ncols else "")
    panel_h = 230 if per_row == 1 else 300
    gap = 46 if per_row == 1 else 90  # [px] between rows of panels (room for titles)
    height = max(360, panel_h * nrows + gap * (nrows - 1) + 130)
    fig = make_subplots(rows=nrows, cols=ncols, subplot_titles=titles, shared_xaxes=per_row == 1,
                        horizontal_spacing=0.07 if ncols > 1 else 0.0,
                        vertical_spacing=min(gap / height, 0.9 / max(nrows - 1, 1)) if nrows > 1 else 0.0)
    colours = lay.values[lay.colour] if lay.colour else [None]
    dashes = lay.values[lay.dash] if lay.dash else [None]
    dash_names = list(PLOTLY_DASH.values())
    x_cat = lay.x in lay.categorical if lay.x else False
    xs_all = lay.values[lay.x] if lay.x else []

    def x_of(r: Mapping[str, Any]) -> Any:
        v = r.get(lay.x) if lay.x else None
        return format_value(v) if x_cat and v is not None else v

    groups: dict[tuple[str, str, str], dict[Any, list[int]]] = {}  # rows of each point of each line
    for k, r in enumerate(rows):
        gk = (_key(r.get(lay.colour)) if lay.colour else "", _key(r.get(lay.dash)) if lay.dash else "",
              _key(r.get(lay.facet)) if lay.facet else "")
        groups.setdefault(gk, {})
        groups[gk].setdefault(x_of(r) if lay.x else k + 1, []).append(k)  # type: ignore[arg-type]
    order = [format_value(v) for v in xs_all] if x_cat else xs_all
    for mi, metric in enumerate(metrics):
        finite = [float(v) for v in (r.get(metric) for r in rows) if _finite(v)]
        top = max(finite, default=1.0)
        positive = [v for v in finite if v > 0]
        log = bool(positive) and len(positive) == len(finite) and max(positive) / min(positive) > 100
        cap = top * (1.6 if log else 1.08) if top > 0 else 1.0
        has_inf = False
        for ci, cv in enumerate(colours):
            color = series_style(ci)[0]
            for di, dv in enumerate(dashes):
                for fi, fv in enumerate(facets):
                    gk = (_key(cv) if lay.colour else "", _key(dv) if lay.dash else "", _key(fv) if lay.facet else "")
                    pts = groups.get(gk)
                    if not pts:
                        continue
                    if per_row == 2:
                        row, col = mi // 2 + 1, mi % 2 + 1
                    else:
                        row, col = mi + 1, fi + 1
                    xs, ys, lo, hi, inf_x, inf_text = [], [], [], [], [], []
                    keys = [x for x in order if x in pts] if lay.x else sorted(pts)
                    for x in keys:
                        vals = [rows[k].get(metric) for k in pts[x]]
                        nums = [float(v) for v in vals if is_number(v) and not math.isnan(float(v))]
                        if not nums:
                            continue
                        if any(math.isinf(v) for v in nums):
                            inf_x.append(x)
                            n_inf = sum(math.isinf(v) for v in nums)
                            inf_text.append(f"{metric} = ∞ in {n_inf} of {len(nums)} runs")
                            continue
                        xs.append(x)
                        ys.append(float(np.mean(nums)))
                        lo.append(ys[-1] - min(nums))
                        hi.append(max(nums) - ys[-1])
                    label = ", ".join(f"{p} = {format_value(v)}" for p, v in
                                      ((lay.colour, cv), (lay.dash, dv), (lay.facet, fv)) if p)
                    trace: dict[str, Any] = {
                        "type": "scatter", "mode": "lines+markers", "x": xs, "y": ys,
                        "name": format_value(cv) if lay.colour else "runs",
                        "legendgroup": f"colour={_key(cv)}", "showlegend": False,
                        "line": {"color": color, "width": 1.6, "dash": dash_names[di % len(dash_names)]},
                        "marker": {"color": color, "size": 6},
                        "hovertemplate": f"{html.escape(label) or 'all runs'}<br>{html.escape(lay.x or 'run')} = %{{x}}"
                                         f"<br>{html.escape(metric)} = %{{y:.4g}}<extra></extra>",
                    }
                    if any(v > 0 for v in lo + hi):
                        trace["error_y"] = {"type": "data", "symmetric": False, "array": hi, "arrayminus": lo,
                                            "color": color, "thickness": 1, "width": 3}
                    fig.add_trace(trace, row=row, col=col)
                    if inf_x:
                        has_inf = True
                        fig.add_trace({"type": "scatter", "mode": "markers", "x": inf_x, "y": [cap] * len(inf_x),
                                       "legendgroup": f"colour={_key(cv)}", "showlegend": False,
                                       "name": format_value(cv) if lay.colour else "runs", "text": inf_text,
                                       "marker": {"symbol": "triangle-up-open", "size": 9, "color": color},
                                       "hovertemplate": f"{html.escape(label) or 'all runs'}<br>%{{x}}<br>%{{text}}"
                                                        "<extra></extra>"}, row=row, col=col)
        for fi in range(len(facets) if per_row == 1 else 1):
            row, col = (mi + 1, fi + 1) if per_row == 1 else (mi // 2 + 1, mi % 2 + 1)
            ytitle = metric_title(metric) + ("<br>▲: ∞" if has_inf else "")
            fig.update_yaxes(type="log" if log else "linear", row=row, col=col,
                             title_text=ytitle if (per_row == 2 or fi == 0) else None, title_font={"size": 11},
                             **({"dtick": 1, "exponentformat": "power"} if log else {}))
    xtitle = lay.x or "run"
    for col in range(1, ncols + 1):
        fig.update_xaxes(title_text=xtitle, row=nrows, col=col)
        if per_row == 2 and len(metrics) % 2 == 1 and col == 2 and nrows > 1:
            fig.update_xaxes(title_text=xtitle, showticklabels=True, row=nrows - 1, col=2)
    fig.update_xaxes(showticklabels=True)  # on every row: the panels are read one by one
    if x_cat:
        fig.update_xaxes(type="category", categoryorder="array", categoryarray=order)
    # the legend: the colours (each entry shows and hides its runs), then the key of the line styles
    for ci, cv in enumerate(colours if lay.colour else []):
        fig.add_trace({"type": "scatter", "mode": "lines+markers", "x": [None], "y": [None], "name": format_value(cv),
                       "legendgroup": f"colour={_key(cv)}",
                       "legendgrouptitle": {"text": lay.colour} if ci == 0 else None,
                       "line": {"color": series_style(ci)[0], "width": 2}, "marker": {"size": 6}, "hoverinfo": "skip",
                       "showlegend": True}, row=1, col=1)
    for di, dv in enumerate(dashes if lay.dash else []):
        fig.add_trace({"type": "scatter", "mode": "lines", "x": [None], "y": [None], "name": format_value(dv),
                       "legendgroup": "dash", "legendgrouptitle": {"text": f"{lay.dash} (line style)"} if di == 0
                       else None, "line": {"color": "#555", "width": 1.6, "dash": dash_names[di % len(dash_names)]},
                       "hoverinfo": "skip", "showlegend": True}, row=1, col=1)
    fig.update_layout(height=height, template="plotly_white",
                      margin={"l": 70, "r": 20, "t": 60, "b": 50}, hovermode="closest",
                      legend={"tracegroupgap": 4, "groupclick": "togglegroup", "font": {"size": 11}})
    return fig.to_plotly_json()
