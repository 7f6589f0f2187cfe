"""Figures from results only (matplotlib, headless Agg): paths, the index I(t), errors, inputs.

Plotting never simulates: every function takes :class:`~vsform.result.Result` objects. Colours, names and
axis symbols are those of :mod:`vsform.views.style` (the same as the animation's and the report's).

Paths are drawn to scale (equal aspect) in a panel shaped like the paths themselves, so that they fill it;
a legend outside the panels names every kind of line. Figures are written as PNG and, on request, as PDF
or SVG beside it (:func:`save_figure`, ``formats``).

Large runs: with more than :data:`vsform.views.style.FIGURE_ROBOTS` robots, :func:`standard_figures` draws a
seeded sample of them (:func:`vsform.views.style.robot_sample`; the perturbed robots always in it) over grey
bands of every robot (min-max, 5-95 %, median at each time), the structure's outline and the limits of
every robot, and says so in the figure's title and in its file's metadata (PNG ``Description``, PDF
``Subject``, SVG ``Description``). The index figure shows the indices computed once for the run
(:class:`vsform.result.RunIndex`).
"""

from __future__ import annotations

import math
import textwrap
import warnings
import weakref
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Literal

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.colors import to_rgba
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.ticker import FuncFormatter

from vsform.config.load import scenario_from_dict
from vsform.config.resolve import graph_edge_arrays
from vsform.config.scenario import Scenario
from vsform.core.metrics import EDGE_INDEX_FROM
from vsform.errors import ScenarioError
from vsform.io import atomic_path
from vsform.result import Result, RunIndex, formation_index, run_index, tracking_error_norm
from vsform.views.frames import structure_outline
from vsform.views.safety import draw_geometry, safety_figure
from vsform.views.style import (
    FIGURE_FORMATS,
    FIGURE_ROBOTS,
    GRID_LW,
    LABELS,
    RC,
    STRUCTURE_COLOR,
    robot_color,
    robot_names,
    robot_sample,
    sample_note,
    series_style,
)

COLORS = [robot_color(i) for i in range(10)]
"""The first ten robot colours (:data:`vsform.views.style.ROBOT_COLORS`), kept under this module's old name."""

DPI = 200
"""Resolution of the PNG figures [dots per inch]: 1400 pixels across a 7-inch figure."""

MANY = 12
"""With more robots than this, robots are not named one by one in legends."""

OUTLINE_POINTS = 2000
"""Most vertices of the structure's outline drawn (the convex hull of a ring is every robot: thinned evenly)."""

_AXES_WIDTH = 6.2  # inches of a full-width panel (figures are about 7 inches wide)
_LEGEND_HEIGHT = 0.5  # inches kept below the panels for the legend
_TIME_EPS = 1e-9


@contextmanager
def _style() -> Iterator[None]:
    rc: Any = RC
    with plt.rc_context(rc):
        yield


def _styled(build: Callable[..., Figure]) -> Callable[..., Figure]:
    """Build a figure under :data:`vsform.views.style.RC` (sizes and fonts are fixed at creation)."""

    def wrapper(*args: Any, **kwargs: Any) -> Figure:
        with _style():
            return build(*args, **kwargs)

    wrapper.__name__ = build.__name__
    wrapper.__doc__ = build.__doc__
    wrapper.__wrapped__ = build  # type: ignore[attr-defined]
    return wrapper


# ---------------------------------------------------------------------------------------------- helpers


def _jumps(result: Result) -> list[tuple[float, int | None]]:
    """(time, 0-based robot or None) of each perturbation of the run's scenario."""
    out: list[tuple[float, int | None]] = []
    names = list(result.names)
    for p in (result.scenario or {}).get("perturbations", []) or []:
        if "time" not in p:
            continue
        robot = p.get("robot")
        if isinstance(robot, bool):
            robot = None
        elif isinstance(robot, int):
            robot = robot - 1
        elif isinstance(robot, str) and robot in names:
            robot = names.index(robot)
        else:
            robot = None
        out.append((float(p["time"]), robot))
    return sorted(out, key=lambda j: j[0])


def _mask(t: np.ndarray, window: tuple[float, float] | None) -> np.ndarray:
    if window is None:
        return np.ones_like(t, dtype=bool)
    return (t >= window[0] - _TIME_EPS) & (t <= window[1] + _TIME_EPS)


def _fmt_times(times: Sequence[float]) -> str:
    return ", ".join(f"{x:g}" for x in times)


def path_extent(result: Result, window: tuple[float, float] | None = None, pad: float = 0.04) -> tuple[float, ...]:
    """(x0, x1, y0, y1) [m] of the robots' and desired paths over the time ``window``, padded (``pad`` of
    each side on each end): the limits :func:`draw_paths` sets."""
    m = _mask(result.t, window)
    pts = np.concatenate([result.pose[m, :, :2].reshape(-1, 2), result.desired[m, :, :2].reshape(-1, 2)])
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if pts.size == 0:
        return (-1.0, 1.0, -1.0, 1.0)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    span = float(max(hi - lo))
    span = span if span > 0 else max(1.0, float(np.abs(lo).max()))
    # each side padded by ``pad`` of itself and 1 % of the longer one; a side much shorter than the other
    # keeps at least 3 % of the longer one
    half = np.maximum((hi - lo) / 2.0, 0.015 * span) * (1.0 + 2.0 * pad) + 0.01 * span
    mid = (lo + hi) / 2.0
    return (float(mid[0] - half[0]), float(mid[0] + half[0]), float(mid[1] - half[1]), float(mid[1] + half[1]))


def _ratio(ext: Sequence[float]) -> float:
    """Width over height of an extent."""
    return max((ext[1] - ext[0]) / max(ext[3] - ext[2], 1e-300), 1e-6)


def _perturbation_lines(ax: Any, times: Sequence[float], *, text: bool = False,
                        span: tuple[float, float] | None = None) -> None:
    """Dotted vertical lines at the perturbations; ``text``: the first one labelled, on the side of the
    line with more room (``span``: the time axis' range)."""
    for k, tp in enumerate(times):
        ax.axvline(tp, color="0.45", lw=0.8, ls=":", zorder=1)
        if text and k == 0:
            right = span is None or tp - span[0] < 0.5 * (span[1] - span[0])
            ax.annotate("perturbation", (tp, 1.0), xycoords=("data", "axes fraction"), xytext=(3 if right else -3, -3),
                        textcoords="offset points", ha="left" if right else "right", va="top", fontsize=7.5,
                        color="0.3")


def _signed_formatter(value: float, _pos: Any = None) -> str:
    """Tick labels of a symmetric-log axis as plain numbers (10^k beyond 10^4), with a true minus sign."""
    if value == 0 or not math.isfinite(value):
        return "0"
    sign = "\u2212" if value < 0 else ""
    mag = abs(value)
    exp = math.log10(mag)
    if abs(exp - round(exp)) < 1e-9 and abs(round(exp)) >= 4:
        return f"${'-' if value < 0 else ''}10^{{{round(exp)}}}$"
    return sign + f"{mag:g}"


def _input_scale(ax: Any, values: np.ndarray) -> None:
    """Linear when the signal stays within a decade of its usual size; symmetric-log (linear up to that
    size) when an initial transient dwarfs it, as in the paper's cases with 20 m initial errors."""
    mag = np.abs(values[np.isfinite(values)])
    if mag.size == 0:
        return
    usual = float(np.quantile(mag[mag.size // 2 :], 0.9)) if mag.size > 1 else float(mag[0])
    peak = float(mag.max())
    if usual > 0 and peak > 10.0 * usual:
        # a power of ten, so that the ticks 0, +-linthresh, +-10 linthresh, ... do not crowd the linear part
        ax.set_yscale("symlog", linthresh=10.0 ** np.ceil(np.log10(usual)), linscale=1.5)
        ax.yaxis.set_major_formatter(FuncFormatter(_signed_formatter))


def robot_handles(result: Result) -> list[Line2D]:
    """Legend entries naming the robots by colour (none beyond :data:`MANY` robots)."""
    if result.n_robots > MANY:
        return []
    return [Line2D([], [], color=robot_color(i), lw=1.6, label=name) for i, name in enumerate(robot_names(result))]


def path_key_handles(*, desired: bool = True, start: str = "start", shapes_at: Sequence[float] = (),
                     perturbation: Sequence[float] = ()) -> list[Any]:
    """Legend entries for what :func:`draw_paths` draws besides the robots' colours."""
    out: list[Any] = [Line2D([], [], color="k", lw=1.2, label="robot path")]
    if desired:
        out.append(Line2D([], [], color="k", lw=0.8, ls="--", label="desired path"))
    out.append(Line2D([], [], color="k", ls="none", marker="o", ms=3.5, label=start))
    if shapes_at:
        times = _fmt_times(shapes_at)
        out.append(Patch(facecolor=to_rgba(STRUCTURE_COLOR, 0.07), edgecolor=STRUCTURE_COLOR, lw=0.8, ls="-.",
                         label=f"virtual structure,\nt = {times} s"))
        out.append(Line2D([], [], color="0.6", lw=0.8, label="robots at those times"))
    if perturbation:
        out.append(Line2D([], [], color="k", lw=0.8, ls=":", marker=">", ms=4, markevery=[1],
                          label=f"perturbation, t = {_fmt_times(perturbation)} s"))
    return out


# ------------------------------------------------------------------------------------------------ paths


def draw_paths(
    result: Result,
    ax: Any,
    *,
    window: tuple[float, float] | None = None,
    desired: bool = True,
    shapes_at: Sequence[float] = (),
    legend: bool = True,
    extent: Sequence[float] | None = None,
    whole: Result | None = None,
) -> list[Any]:
    """Robot paths (solid) and desired paths (dashed, the robot's colour) on the plane, over the time
    ``window``, to scale and with limits that hold exactly what is drawn (:func:`path_extent`).

    ``shapes_at``: times at which the virtual structure (outline of the desired places, dash-dotted and
    shaded) and the robots (joined in the same order, grey) are drawn; those outside ``window`` are left out. A
    perturbation inside the window breaks the path and is drawn as a dotted arrow from the robot's
    position before it to its position after. ``legend``: a legend inside the axes. ``extent``: the limits
    (x0, x1, y0, y1) [m] instead of :func:`path_extent`'s. ``whole``: the run of which ``result`` holds a
    sample of the robots: the structure's outline and the limits are those of every robot.

    Returns the legend entries of what was drawn (robots, then the key), for a legend of the figure.
    """
    t = result.t
    m = _mask(t, window)
    n = result.n_robots
    names = robot_names(result)
    # Break the drawn path at perturbation jumps instead of joining the two sides with a line.
    jumps = [j for j in _jumps(result) if m.any() and t[m][0] < j[0] <= t[m][-1]]
    breaks = sorted({int(np.searchsorted(t[m], tj)) for tj, _ in jumps} - {0})
    pose = np.insert(result.pose[m], breaks, np.nan, axis=0) if breaks else result.pose[m]
    k0 = int(np.argmax(m))
    for i in range(n):
        c = robot_color(i)
        ax.plot(pose[:, i, 0], pose[:, i, 1], color=c, lw=1.1, zorder=3, label=names[i] if n <= MANY else None)
        if desired:
            ax.plot(result.desired[m, i, 0], result.desired[m, i, 1], color=c, lw=0.75, ls="--", zorder=2,
                    dashes=(4, 2))
        ax.plot(result.pose[k0, i, 0], result.pose[k0, i, 1], "o", color=c, ms=3.5, zorder=4)
    shown = [ts for ts in shapes_at if window is None or window[0] - _TIME_EPS <= ts <= window[1] + _TIME_EPS]
    for ts in shown:
        k = int(np.argmin(np.abs(t - ts)))
        every = result if whole is None else whole
        ring = structure_outline(every.desired[k, :, :2]) if every.n_robots >= 3 else list(range(every.n_robots))
        if len(ring) > OUTLINE_POINTS:  # a hull of 10^5 robots (a ring): every few of its vertices, in order
            ring = [ring[j] for j in np.linspace(0, len(ring) - 1, OUTLINE_POINTS).astype(int)]
        ring = [*ring, ring[0]] if len(ring) > 2 else ring
        d = every.desired[k, ring, :2]
        p = every.pose[k, ring, :2]
        ax.fill(d[:, 0], d[:, 1], facecolor=STRUCTURE_COLOR, alpha=0.07, lw=0, zorder=1)
        ax.plot(d[:, 0], d[:, 1], color=STRUCTURE_COLOR, lw=0.8, ls="-.", zorder=5)
        ax.plot(p[:, 0], p[:, 1], color="0.6", lw=0.7, zorder=5)
    for tj, robot in jumps:
        k = int(np.searchsorted(t, tj))
        who = range(n) if robot is None or not 0 <= robot < n else [robot]
        for i in who:
            a, b = result.pose[k - 1, i, :2], result.pose[k, i, :2]
            if np.all(np.isfinite([*a, *b])) and np.hypot(*(b - a)) > 0:
                ax.annotate("", xy=(float(b[0]), float(b[1])), xytext=(float(a[0]), float(a[1])), zorder=6,
                            arrowprops={"arrowstyle": "-|>", "color": "k", "lw": 0.8, "ls": ":",
                                        "shrinkA": 0, "shrinkB": 1, "mutation_scale": 7})
    x0, x1, y0, y1 = path_extent(result if whole is None else whole, window) if extent is None else extent
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel(LABELS["x"])
    ax.set_ylabel(LABELS["y"])
    ax.grid(True, lw=GRID_LW)
    start = "start of the drawn path"
    handles = robot_handles(result) + path_key_handles(desired=desired, start=start, shapes_at=shown,
                                                       perturbation=[tj for tj, _ in jumps])
    if legend:
        ax.legend(handles=handles, loc="best", fontsize=7)
    return handles


def _merge_handles(*groups: list[Any]) -> list[Any]:
    """Legend entries of several panels, each kind once (the first panel's: the whole paths hold every
    time the structure is drawn at)."""
    out: dict[str, Any] = {}
    for g in groups:
        for h in g:
            label = h.get_label()
            out.setdefault(label.split(",")[0], h)
    return list(out.values())


def _panel_grid(ratios: Sequence[float], *, legend: bool) -> tuple[Figure, list[Any]]:
    """A constrained-layout figure whose panels have the width/height ``ratios`` of what they show:
    side by side, unless that makes them flatter than 1.6 inches (wide paths: then stacked); room below
    for the legend."""
    lh = _LEGEND_HEIGHT if legend else 0.0
    margin_w, title_h, label_h = 0.75, 0.32, 0.42
    r = [min(max(x, 0.25), 8.0) for x in ratios]
    if len(r) > 1 and (_AXES_WIDTH + 0.9) / sum(r) < 1.6:
        heights = [min(max(_AXES_WIDTH / x, 1.05), 4.2) for x in r]
        width = _AXES_WIDTH + margin_w
        height = sum(heights) + len(r) * (title_h + label_h) + 0.35 + lh
        fig = plt.figure(figsize=(width, height), layout="constrained")
        gs = fig.add_gridspec(len(r), 1, height_ratios=heights)
        axes = [fig.add_subplot(gs[k, 0]) for k in range(len(r))]
    else:
        total = _AXES_WIDTH + (0.9 if len(r) > 1 else 0.0)
        h = min(max(total / sum(r), 1.6), 4.6)
        widths = [h * x for x in r]
        scale = min(1.0, total / sum(widths))
        widths = [w * scale for w in widths]
        h *= scale
        width = sum(widths) + len(r) * margin_w
        height = h + title_h + label_h + 0.3 + lh
        fig = plt.figure(figsize=(width, height), layout="constrained")
        gs = fig.add_gridspec(1, len(r), width_ratios=widths)
        axes = [fig.add_subplot(gs[0, k]) for k in range(len(r))]
    engine: Any = fig.get_layout_engine()  # constrained
    engine.set(w_pad=0.04, h_pad=0.04, hspace=0.02, wspace=0.02)
    return fig, axes


def _figure_legend(fig: Figure, rows: Sequence[list[Any]], ncol: int = 4) -> None:
    """The figure's legend below its panels (outside them: nothing drawn is hidden), each of ``rows``
    (the robots, then the key) starting a row of its own."""
    rows = [r for r in rows if r]
    if not rows:
        return
    ncol = min(ncol, max(len(r) for r in rows))
    cells: list[Any] = []
    for r in rows:
        cells += r + [Line2D([], [], ls="none", label=" ")] * (-len(r) % ncol)
    nrows = len(cells) // ncol
    # matplotlib fills a legend column by column: reorder so that it reads row by row
    ordered = [cells[r * ncol + c] for c in range(ncol) for r in range(nrows)]
    fig.legend(handles=ordered, loc="outside lower center", ncol=ncol, fontsize=7.5, frameon=False,
               handlelength=2.4, columnspacing=1.6)


@_styled
def paths_figure(
    result: Result, *, zoom: tuple[float, float] | None = None, title: str = "", shapes_at: Sequence[float] = (),
    whole: Result | None = None,
) -> Figure:
    """Figure like the paper's Figures 5, 6, 8, 9: (a) whole paths, (b) the paths over the time window
    ``zoom`` (the paper's "zoomed-in part of the paths during the perturbation"). ``whole``: as for
    :func:`draw_paths` (``result`` a sample of its robots)."""
    windows: list[tuple[float, float] | None] = [None] if zoom is None else [None, zoom]
    fig, axes = _panel_grid([_ratio(path_extent(result if whole is None else whole, w)) for w in windows],
                            legend=True)
    groups = [draw_paths(result, ax, window=w, shapes_at=shapes_at, legend=False, whole=whole)
              for ax, w in zip(axes, windows, strict=True)]
    if zoom is not None:
        axes[0].set_title("(a) whole paths", loc="left")
        axes[1].set_title(f"(b) during the perturbation, $t \\in [{zoom[0]:g}, {zoom[1]:g}]$ s", loc="left")
    _figure_legend(fig, _split(result, _merge_handles(*groups)))
    if title:
        fig.suptitle(title)
    return fig


def _split(result: Result, handles: list[Any]) -> list[list[Any]]:
    """The robots' entries and the rest, as two rows of a legend."""
    n = len(robot_handles(result))
    return [handles[:n], handles[n:]]


@_styled
def paths_comparison_figure(
    results: Mapping[str, Result], *, title: str = "", shapes_at: Sequence[float] = ()
) -> Figure:
    """Whole paths of several runs, one panel each, (a), (b), ... titled by the keys, all to the same
    scale and limits (Figure 12)."""
    items = list(results.items())
    exts = np.array([path_extent(r) for _, r in items])
    common = (exts[:, 0].min(), exts[:, 1].max(), exts[:, 2].min(), exts[:, 3].max())  # one scale for all
    fig, axes = _panel_grid([_ratio(common)] * len(items), legend=True)
    groups = []
    for k, (ax, (label, r)) in enumerate(zip(axes, items, strict=True)):
        groups.append(draw_paths(r, ax, shapes_at=shapes_at, legend=False, extent=common))
        ax.set_title(f"({chr(ord('a') + k)}) {label}", loc="left")
    _figure_legend(fig, _split(items[0][1], _merge_handles(*groups)))
    if title:
        fig.suptitle(title)
    return fig


@_styled
def paths_grid_figure(
    rows: Mapping[str, Mapping[str, Result]], *, title: str = "", shapes_at: Sequence[float] = ()
) -> Figure:
    """Whole paths of runs on a grid -- a row per key of ``rows`` (e.g. a plant), a panel per run of that
    row (e.g. the graph) -- all to one scale and limits, titled "row, column", the legend below the panels
    (the experiment's Figure 12 for each plant)."""
    grid = [[(f"{rk}, {ck}", r) for ck, r in row.items()] for rk, row in rows.items()]
    flat = [r for row in grid for _, r in row]
    exts = np.array([path_extent(r) for r in flat])
    common = (exts[:, 0].min(), exts[:, 1].max(), exts[:, 2].min(), exts[:, 3].max())
    n_rows, n_cols = len(grid), max(len(row) for row in grid)
    panel_w = 5.6
    panel_h = panel_w / max(_ratio(common), 0.3)
    fig, axes = plt.subplots(n_rows, n_cols, figsize=(panel_w * n_cols, panel_h * n_rows + 1.2), squeeze=False,
                             layout="constrained")
    groups = []
    for i, row in enumerate(grid):
        for j, (label, r) in enumerate(row):
            groups.append(draw_paths(r, axes[i, j], shapes_at=shapes_at, legend=False, extent=common))
            axes[i, j].set_title(label, loc="left")
    _figure_legend(fig, _split(flat[0], _merge_handles(*groups)))
    if title:
        fig.suptitle(title)
    return fig


# ----------------------------------------------------------------------------------------- time series


@_styled
def index_figure(results: Mapping[str, Result], *, title: str = "", log: bool = False,
                 window: tuple[float, float] | None = None, index: Mapping[str, np.ndarray] | None = None,
                 ylabel: str | None = None) -> Figure:
    """Formation index I(t), Eq. (43), of several results (Figures 7, 10, 13), one line style each, the
    perturbations marked. ``index``: the values to draw for a key, already computed (I(t), or the edge
    index I_E(t) of a large run: :class:`vsform.result.RunIndex`), instead of computing (43);
    ``ylabel``: the axis' label (default I)."""
    fig, ax = plt.subplots(figsize=(6.4, 3.0), layout="constrained")
    times: set[float] = set()
    for k, (label, r) in enumerate(results.items()):
        m = _mask(r.t, window)
        color, ls = series_style(k)
        values = index[label] if index is not None and label in index else formation_index(r)
        ax.plot(r.t[m], np.asarray(values)[m], color=color, ls=ls, lw=1.1, label=label)
        times |= {tj for tj, _ in _jumps(r) if window is None or window[0] <= tj <= window[1]}
    first = next(iter(results.values()), None)
    span = None
    if first is not None and first.n_t:
        span = (float(first.t[0]), float(first.t[-1])) if window is None else window
        ax.set_xlim(*span)
    _perturbation_lines(ax, sorted(times), text=True, span=span)
    ax.set_xlabel(LABELS["t"])
    ax.set_ylabel(LABELS["I"] if ylabel is None else ylabel)
    if log:
        ax.set_yscale("log")
    else:
        ax.set_ylim(bottom=0.0)
    ax.grid(True, lw=GRID_LW)
    ax.legend(loc="best", frameon=False)
    if title:
        ax.set_title(title)
    return fig


@_styled
def errors_figure(result: Result, *, title: str = "", bands: Result | None = None) -> Figure:
    """Tracking errors over time: ||(xe, ye)|| and thetae per robot, Eq. (14); perturbations marked.
    ``bands``: the run of which ``result`` holds a sample of the robots: grey bands of all its robots
    (:func:`draw_bands`) behind the sample's lines, and the axis' range of all of them."""
    fig, axes = plt.subplots(2, 1, figsize=(7.0, 4.4), sharex=True, layout="constrained")
    pos = tracking_error_norm(result)
    names = robot_names(result)
    key: list[Any] = []
    if bands is not None:
        every = tracking_error_norm(bands)
        key = draw_bands(axes[0], bands.t, every)
        draw_bands(axes[1], bands.t, bands.error[..., 2])
    for i in range(result.n_robots):
        axes[0].plot(result.t, pos[:, i], color=robot_color(i), lw=0.9, label=names[i])
        axes[1].plot(result.t, result.error[:, i, 2], color=robot_color(i), lw=0.9)
    axes[0].set_ylabel(LABELS["e_pos"])
    if bands is not None:
        pos = every
    finite = pos[np.isfinite(pos)]
    positive = finite[finite > 0]
    if positive.size and positive.size == finite.size:  # a logarithmic axis down to the smallest error
        axes[0].set_yscale("log")
        axes[0].set_ylim(10.0 ** np.floor(np.log10(float(positive.min()))), float(positive.max()) * 1.5)
    else:  # some errors vanish: linear near zero
        floor = float(np.quantile(positive, 0.01)) if positive.size else 1e-3
        axes[0].set_yscale("symlog", linthresh=10.0 ** np.floor(np.log10(max(floor, 1e-12))))
        axes[0].set_ylim(bottom=0.0)
    axes[1].set_ylabel(LABELS["theta_e"])
    axes[1].set_xlabel(LABELS["t"])
    times = [tj for tj, _ in _jumps(result)]
    for ax in axes:
        ax.grid(True, lw=GRID_LW)
        _perturbation_lines(ax, times)
        if result.n_t:
            ax.set_xlim(float(result.t[0]), float(result.t[-1]))
    _figure_legend(fig, [robot_handles(result) + key + ([Line2D([], [], color="0.45", lw=0.8, ls=":",
                                                                label="perturbation")] if times else [])], ncol=8)
    if title:
        fig.suptitle(title)
    return fig


BAND_PERCENTILES = (0.0, 5.0, 50.0, 95.0, 100.0)
"""The percentiles over the robots, at each time, that :func:`draw_bands` draws: min-max, 5-95 %, median."""


def draw_bands(ax: Any, t: np.ndarray, values: np.ndarray) -> list[Any]:
    """Grey bands of a signal of every robot, (n_t, N): at each time its min-max (light), 5-95 % (darker)
    and median (dashed) over the robots (:data:`BAND_PERCENTILES`, NaN ignored). Returns the legend entries."""
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a time at which every value is NaN
        lo, p5, mid, p95, hi = np.nanpercentile(values, BAND_PERCENTILES, axis=1)
    n = values.shape[1]
    ax.fill_between(t, lo, hi, color="0.88", lw=0, zorder=0)
    ax.fill_between(t, p5, p95, color="0.72", lw=0, zorder=0.5)
    ax.plot(t, mid, color="0.25", lw=0.8, ls="--", zorder=6)
    return [Patch(facecolor="0.88", label=f"all {n} robots: min-max"), Patch(facecolor="0.72", label="5-95 %"),
            Line2D([], [], color="0.25", lw=0.8, ls="--", label="median")]


def _input_columns(result: Result) -> list[np.ndarray]:
    """(n_t, N) v, omega and, for the dynamic law, F, tau: the rows of :func:`inputs_figure`."""
    columns = [result.velocity[..., 0], result.velocity[..., 1]]
    if result.force is not None:
        columns += [result.force[..., 0], result.force[..., 1]]
    return columns


@_styled
def inputs_figure(result: Result, *, title: str = "", bands: Result | None = None) -> Figure:
    """Inputs over time: (v, omega) of the kinematic law (16); for the dynamic law, the velocities
    (v, omega) and its inputs (F, tau) of Eq. (36). Perturbations marked. ``bands``: as for
    :func:`errors_figure`."""
    rows = 4 if result.force is not None else 2
    fig, axes = plt.subplots(rows, 1, figsize=(7.0, 1.55 * rows + 0.7), sharex=True, layout="constrained")
    labels = [LABELS["v"], LABELS["omega"], LABELS["F"], LABELS["tau"]]
    columns = own = _input_columns(result)
    key: list[Any] = []
    if bands is not None:
        columns = _input_columns(bands)  # the axis' scale: of every robot
        for ax, col in zip(axes, columns, strict=True):
            key = draw_bands(ax, bands.t, col)
    for i in range(result.n_robots):
        for ax, col in zip(axes, own, strict=True):
            ax.plot(result.t, col[:, i], color=robot_color(i), lw=0.8)
    times = [tj for tj, _ in _jumps(result)]
    for ax, lbl, col in zip(axes, labels, columns, strict=False):
        ax.set_ylabel(lbl)
        _input_scale(ax, col)
        ax.grid(True, lw=GRID_LW)
        _perturbation_lines(ax, times)
        if result.n_t:
            ax.set_xlim(float(result.t[0]), float(result.t[-1]))
    axes[-1].set_xlabel(LABELS["t"])
    fig.align_ylabels(axes)
    _figure_legend(fig, [robot_handles(result) + key + ([Line2D([], [], color="0.45", lw=0.8, ls=":",
                                                                label="perturbation")] if times else [])], ncol=8)
    if title:
        fig.suptitle(title)
    return fig


# ----------------------------------------------------------------------------------------------- files


def _check_formats(formats: Sequence[str]) -> list[str]:
    out = []
    for f in formats:
        name = str(f).lower().lstrip(".")
        if name not in FIGURE_FORMATS:
            raise ScenarioError(f"figure format: expected one of {', '.join(FIGURE_FORMATS)}; got {f!r}")
        if name not in out:
            out.append(name)
    return out


_METADATA: dict[str, dict[str, Any]] = {"png": {}, "pdf": {"CreationDate": None}, "svg": {"Date": None}}
NOTE_WIDTH = 84
"""Characters per line of a note under a figure's title (wider ones are broken at spaces)."""
_NOTE_KEY = {"png": "Description", "pdf": "Subject", "svg": "Description"}
_NOTES: weakref.WeakKeyDictionary[Figure, str] = weakref.WeakKeyDictionary()
"""The note of a figure (:func:`add_note`), written into its files' metadata by :func:`save_figure`."""


def add_note(fig: Figure, note: str) -> None:
    """Say ``note`` in a figure: a line under its title (its title's second line) and its files' metadata
    (PNG ``Description``, PDF ``Subject``, SVG ``Description``)."""
    _NOTES[fig] = note
    title = fig.get_suptitle()
    text = textwrap.fill(note, NOTE_WIDTH)
    fig.suptitle(f"{title}\n{text}" if title else text)


def figure_note(fig: Figure) -> str | None:
    """The note :func:`add_note` gave a figure, if any."""
    return _NOTES.get(fig)


def save_figure(fig: Figure, path: str | Path, dpi: int = DPI, *, formats: Sequence[str] = ()) -> Path:
    """Save a figure atomically and close it: as ``path`` (in the format of its suffix, PNG when it has
    none of :data:`vsform.views.style.FIGURE_FORMATS`) and in each of ``formats`` beside it (the same name,
    that format's suffix). PDF and SVG are vector files with their text as text and no date inside (the
    same figure gives the same bytes). Returns ``path``."""
    path = Path(path)
    own = path.suffix.lower().lstrip(".")
    fmt0 = own if own in FIGURE_FORMATS else "png"
    try:
        with _style():
            for fmt in [fmt0, *(f for f in _check_formats(formats) if f != fmt0)]:
                target = path if fmt == fmt0 else path.with_suffix(f".{fmt}")
                note = _NOTES.get(fig)
                metadata = _METADATA[fmt] if note is None else {**_METADATA[fmt], _NOTE_KEY[fmt]: note}
                with atomic_path(target) as tmp:
                    fig.savefig(tmp, dpi=dpi, format=fmt, metadata=metadata)
    finally:
        plt.close(fig)
    return path


def write_figure(fig: Figure, path: str | Path, formats: Sequence[str] = ("png",), dpi: int = DPI) -> list[Path]:
    """Save a figure in every one of ``formats`` as ``path`` with that format's suffix (atomically) and
    close it; returns the files written, in the order of ``formats``."""
    names = _check_formats(formats) or ["png"]
    path = Path(path)
    first = path.with_suffix(f".{names[0]}")
    save_figure(fig, first, dpi, formats=names[1:])
    return [path.with_suffix(f".{f}") for f in names]


def auto_zoom(result: Result) -> tuple[float, float] | None:
    """The time window of a run's panel (b): from 5 s before its first perturbation to 25 s after (the
    paper's Figures 5-9), within the run; None without a perturbation."""
    jumps = _jumps(result)
    if not jumps or result.n_t < 2:
        return None
    tp = jumps[0][0]
    lo, hi = max(float(result.t[0]), tp - 5.0), min(float(result.t[-1]), tp + 25.0)
    return (lo, hi) if hi > lo else None


def standard_figures(
    result: Result,
    directory: str | Path,
    *,
    zoom: tuple[float, float] | Literal["auto"] | None = "auto",
    formats: Sequence[str] = ("png",),
    index: RunIndex | None = None,
) -> list[Path]:
    """The figures of one run written into ``directory``: ``paths``, ``index``, ``errors`` and ``inputs``,
    each in every one of ``formats`` (PNG, PDF, SVG; see :func:`vsform.views.style.figure_formats`).

    ``zoom``: the time window of the paths' panel (b); ``"auto"`` (default) takes :func:`auto_zoom` (around
    the first perturbation; no panel (b) without one), None draws the whole paths only. The virtual
    structure is drawn at the start, at the end and around the first perturbation. ``index``: the run's
    indices, computed once (:func:`vsform.result.run_index`); None computes them (:func:`run_index_of`).
    With more than :data:`vsform.views.style.FIGURE_ROBOTS` robots the paths, errors and inputs show a
    seeded sample of them over bands of all (:func:`sample_of`), with a note (:func:`add_note`).

    Returns the files written (figure by figure, format by format).
    """
    directory = Path(directory)
    name = str(result.scenario.get("name", "run")) if result.scenario else "run"
    window = auto_zoom(result) if zoom == "auto" else zoom
    shapes: list[float] = []
    if result.n_t:
        shapes = [float(result.t[0])]
        jumps = _jumps(result)
        if jumps:
            tp = jumps[0][0]
            shapes += [x for x in (tp - 0.1, tp, tp + 10.0) if result.t[0] < x < result.t[-1]]
        shapes.append(float(result.t[-1]))
    law = "kinematic law (16)" if result.force is None else "dynamic law (36)"
    what = r"inputs $v$, $\omega$" if result.force is None else r"velocities $v$, $\omega$ and inputs $F$, $\tau$"
    index = run_index_of(result) if index is None else index
    series: dict[str, np.ndarray] = {}
    if index.full is not None:
        series[name if index.edges is None else f"{name}: $I$, Eq. (43)"] = index.full
    if index.edges is not None:
        series[f"{name}: $I_E$ over the graph's {index.n_edges} edges"] = index.edges
    if index.edges is None:
        index_title, ylabel = f"{name}: formation index $I(t)$, Eq. (43)", LABELS["I"]
    else:
        index_title = f"{name}: formation index over the graph's edges $I_E(t)$ (all {result.n_robots} robots)"
        ylabel = LABELS["I_both"] if index.full is not None else LABELS["I_E"]
    sample = sample_of(result)
    shown, whole = (result, None) if sample is None else (sample, result)
    figures = [
        ("paths", paths_figure(shown, zoom=window, title=f"{name}: robot paths, {law}", shapes_at=shapes,
                               whole=whole)),
        ("index", index_figure({k: result for k in series}, title=index_title, log=True, index=series,
                               ylabel=ylabel)),
        ("errors", errors_figure(shown, title=f"{name}: tracking errors, Eq. (14)", bands=whole)),
        ("inputs", inputs_figure(shown, title=f"{name}: {what}, {law}", bands=whole)),
    ]
    if sample is not None:
        note = sample_note(sample.n_robots, result.n_robots)
        for stem, fig in figures:
            if stem != "index":
                add_note(fig, note if stem != "paths" else sample_note(sample.n_robots, result.n_robots, bands=False)
                         + f"; the structure's outline and the limits: all {result.n_robots}")
    guarded = bool(result.scenario) and any(result.scenario.get(k) for k in ("safety", "obstacles", "arena"))
    if guarded:  # the obstacles, the arena and the safety discs on the paths (vsform.sim.safety)
        for ax in figures[0][1].axes[:1]:
            draw_geometry(ax, result.scenario)
    out: list[Path] = []
    for stem, fig in figures:
        out += write_figure(fig, directory / f"{stem}.png", formats)
    if guarded:  # distances over the run against the safety distance, and where the filter acted
        out.append(safety_figure(result, directory / "safety.png"))
    return out


def subsample_text(result: Result) -> str | None:
    """The console's one-line note of a run whose figures show a sample of its robots; None otherwise."""
    idx = robot_sample(result.n_robots)
    if idx is None:
        return None
    return (f"figures: {sample_note(idx.size, result.n_robots)} (more than {FIGURE_ROBOTS} robots: "
            "docs/large-formations.md)")


def sample_of(result: Result) -> Result | None:
    """The robots the figures of a large run draw (:func:`vsform.views.style.robot_sample`, the perturbed
    robots among them) as a :class:`~vsform.result.Result` of its own -- its perturbations renumbered to
    the sample's robots (those of robots left out dropped) -- or None when every robot is drawn."""
    names = list(result.names)
    perturbed = [r for _, r in _jumps(result) if r is not None]
    idx = robot_sample(result.n_robots, keep=perturbed)
    if idx is None:
        return None
    where = {int(i): k for k, i in enumerate(idx)}
    kept = []
    for p in (result.scenario or {}).get("perturbations", []) or []:
        robot = p.get("robot")
        i = robot - 1 if isinstance(robot, int) and not isinstance(robot, bool) else (
            names.index(robot) if isinstance(robot, str) and robot in names else None)
        if i is not None and i in where:
            kept.append({**p, "robot": where[i] + 1})
    scenario = {**(result.scenario or {}), "perturbations": kept}

    def pick(a: np.ndarray | None) -> np.ndarray | None:
        return None if a is None else a[:, idx]

    return Result(t=result.t, pose=pick(result.pose), velocity=pick(result.velocity),  # type: ignore[arg-type]
                  desired=pick(result.desired), desired_velocity=pick(result.desired_velocity),  # type: ignore[arg-type]
                  error=pick(result.error), place=pick(result.place), force=pick(result.force),  # type: ignore[arg-type]
                  velocity_error=pick(result.velocity_error), names=tuple(names[i] for i in idx), law=result.law,
                  scenario=scenario, info=result.info)


def run_index_of(result: Result, scenario: Scenario | None = None) -> RunIndex:
    """The formation indices of a run (:func:`vsform.result.run_index`), the graph's edges read off
    ``scenario`` (default: the run's own resolved scenario) from :data:`vsform.core.metrics.EDGE_INDEX_FROM`
    robots on; (43) alone if the scenario cannot be read."""
    edges = None
    if result.n_robots >= EDGE_INDEX_FROM:
        try:
            sc = scenario if scenario is not None else scenario_from_dict(result.scenario, "the run's scenario")
            edges = graph_edge_arrays(sc)[0]
        except ScenarioError:
            edges = None
    return run_index(result, edges)
