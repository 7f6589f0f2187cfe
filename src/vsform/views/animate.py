"""Animations of a saved run: the robots, their desired places, the virtual structure and I(t).

Drawn from a :class:`~vsform.result.Result` only (never simulates), with matplotlib's headless Agg
backend; MP4 is encoded by the ffmpeg binary that ships inside the ``imageio-ffmpeg`` wheel and GIF by
Pillow, so nothing needs a display or the network. The file is written under a temporary name beside the
target and renamed when complete.

How a frame is made (several times faster than redrawing the figure: ``benchmarks/bench_animate.py``):
everything that does not move (the figure's titles, the I(t) panel with its axes, the axis labels) is
drawn once and kept as a background; each frame restores it, moves the artists that change in place
(robots, trails, desired places, the structure's outline, the view's grid and ticks, the time, the point
on I(t)) and draws only those. Tick labels and robot names are rasterised once per distinct text and
pasted, the legend once. The Agg buffer goes straight to the encoder: RGBA bytes into ffmpeg's pipe, or
mapped onto one palette for the GIF (the median cut of the first, middle and last frames). A robot's
trail is broken at a perturbation's jump, as in the figures. Colours and names are those of
:mod:`vsform.views.style`.

Install the extra: ``pip install "vsform[anim]"``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, Literal, cast

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection, PolyCollection
from matplotlib.colors import to_hex, to_rgb, to_rgba
from matplotlib.figure import Figure
from matplotlib.font_manager import FontProperties, findfont, get_font
from matplotlib.lines import Line2D
from matplotlib.markers import TICKDOWN, TICKLEFT
from matplotlib.patches import Polygon
from matplotlib.ticker import ScalarFormatter
from numpy.lib.stride_tricks import sliding_window_view

from vsform.errors import ScenarioError
from vsform.io import atomic_path
from vsform.result import Result, formation_index
from vsform.views.frames import even_frames, outline_ring
from vsform.views.style import CURSOR_COLOR, GRID_LW, INDEX_COLOR, STRUCTURE_COLOR, robot_colors, robot_names

FORMATS = ("mp4", "gif")

Format = Literal["mp4", "gif"]

Progress = Callable[[int, int], None]
"""``progress(done, total)``: frames drawn and handed to the encoder out of all; (0, total) first,
(total, total) once the file is complete."""

# The old names of this module, kept for one release: the frame selection and the structure's outline
# are those of vsform.views.frames (the report's too).
frame_indices = even_frames
structure_outline = outline_ring

_NAMED = 12  # robots are labelled with their names up to this many
_TICK_DOWN: Any = TICKDOWN  # matplotlib's tick marks (typed as plain ints)
_TICK_LEFT: Any = TICKLEFT
_GIF_COLORS = 255


def _view_half_width(result: Result, idx: np.ndarray) -> np.ndarray:
    """Half-width [m] of a view that follows the formation: it holds every robot and desired place,
    widening at once and narrowing slowly (a running maximum over about a tenth of the frames)."""
    centre = result.desired[idx, :, :2].mean(axis=1)
    spread_d = np.linalg.norm(result.desired[idx, :, :2] - centre[:, None], axis=-1).max(axis=1)
    spread_r = np.linalg.norm(result.pose[idx, :, :2] - centre[:, None], axis=-1).max(axis=1)
    need = 1.25 * np.maximum(spread_d, spread_r)
    floor = max(1e-3, 0.6 * float(spread_d.max()) if spread_d.size else 1.0)
    need = np.maximum(need, floor)
    w = max(1, len(idx) // 10)
    padded = np.concatenate([need, np.full(w, need[-1])])
    return sliding_window_view(padded, w + 1).max(axis=1)[: len(idx)]


def _robot_markers(pose: np.ndarray, size: float) -> np.ndarray:
    """Triangles at the robots' positions pointing along their headings, ``size`` [m] long: (N, 3, 2)."""
    body = np.array([[1.0, 0.0], [-0.6, 0.5], [-0.6, -0.5]]) * size
    c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    x = body[None, :, 0] * c[:, None] - body[None, :, 1] * s[:, None]
    y = body[None, :, 0] * s[:, None] + body[None, :, 1] * c[:, None]
    return np.stack([x + pose[:, None, 0], y + pose[:, None, 1]], axis=-1)


_COMPOSED = frozenset("0123456789.,\u2212-+ =ts")  # numbers and "t = 12.30 s": laid out glyph by glyph

Stamp = tuple[np.ndarray, tuple[float, float, float, float, float]]
"""A text's coverage (H, W) in [0, 1] and its box relative to the mask's top-left corner, y downwards:
left, right, top, bottom, baseline."""


class _Stamps:
    """Text rasterised once (by matplotlib, on a scratch canvas) and then pasted into an RGBA buffer: tick
    labels, names and the time repeat from frame to frame, or are made of digits that do. A string of
    digits (and ``. − + = t s``) is laid out from its glyphs, each rasterised once, at the font's advances;
    any other string is rasterised whole, once."""

    def __init__(self, dpi: float, fontsize: float, color: str = "black") -> None:
        self._fig = Figure(figsize=(4.0, 1.0), dpi=dpi)
        self._canvas = FigureCanvasAgg(self._fig)
        self._text = self._fig.text(0.05, 0.5, "", fontsize=fontsize, color=color, ha="left", va="baseline")
        self._color = np.array(to_rgb(color), dtype=np.float32) * 255.0
        self._cache: dict[str, Stamp] = {}
        prop = self._text.get_fontproperties()
        self._font = get_font(findfont(prop))
        self._size = (prop.get_size_in_points(), dpi)

    def _get(self, s: str) -> Stamp:
        hit = self._cache.get(s)
        if hit is None:
            hit = self._compose(s) if len(s) > 1 and set(s) <= _COMPOSED else self._render(s)
            self._cache[s] = hit
        return hit

    def _render(self, s: str) -> Stamp:
        renderer = self._canvas.get_renderer()
        renderer.clear()
        self._text.set_text(s)
        self._text.draw(renderer)
        rgba = np.asarray(renderer.buffer_rgba())
        h = rgba.shape[0]
        ext = self._text.get_window_extent(renderer)
        alpha = rgba[..., 3]
        rows = np.flatnonzero(alpha.any(axis=1))
        cols = np.flatnonzero(alpha.any(axis=0))
        origin = self._text.get_transform().transform(self._text.get_position())
        if rows.size == 0:  # a space: nothing to paste, an empty box
            return np.zeros((0, 0), dtype=np.float32), (0.0, 0.0, 0.0, 0.0, 0.0)
        r0, r1, c0, c1 = int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1
        mask = alpha[r0:r1, c0:c1].astype(np.float32) / 255.0
        baseline = h - float(origin[1])
        return mask, (ext.x0 - c0, ext.x1 - c0, h - ext.y1 - r0, h - ext.y0 - r0, baseline - r0)

    def _advance(self, ch: str) -> float:
        """The pen's advance after ``ch`` [px]."""
        self._font.set_size(*self._size)
        return float(round(self._font.load_char(ord(ch)).linearHoriAdvance / 65536.0))  # whole pixels

    def _compose(self, s: str) -> Stamp:
        pieces = []  # (mask, column, row, box) of each glyph, relative to the pen's start on the baseline
        pen = 0.0
        for ch in s:
            mask, box = self._get(ch)
            if mask.size:
                pieces.append((mask, int(round(pen - box[0])), int(round(-box[4])), box))  # box[0]: the origin
            pen += self._advance(ch)
        if not pieces:
            return np.zeros((0, 0), dtype=np.float32), (0.0, 0.0, 0.0, 0.0, 0.0)
        c0 = min(c for _, c, _, _ in pieces)
        r0 = min(r for _, _, r, _ in pieces)
        c1 = max(c + m.shape[1] for m, c, _, _ in pieces)
        r1 = max(r + m.shape[0] for m, _, r, _ in pieces)
        out = np.zeros((r1 - r0, c1 - c0), dtype=np.float32)
        for m, c, r, _ in pieces:
            sub = out[r - r0 : r - r0 + m.shape[0], c - c0 : c - c0 + m.shape[1]]
            sub[...] = 1.0 - (1.0 - sub) * (1.0 - m)
        # the layout box as matplotlib makes it: the union of the glyphs' boxes
        left = min(c - c0 + b[0] for _, c, _, b in pieces)
        right = max(c - c0 + b[1] for _, c, _, b in pieces)
        top = min(r - r0 + b[2] for _, _, r, b in pieces)
        bottom = max(r - r0 + b[3] for _, _, r, b in pieces)
        return out, (left, right, top, bottom, float(-r0))

    def paste(self, img: np.ndarray, s: str, x: float, y: float, ha: str, va: str,
              clip: tuple[int, int, int, int] | None = None) -> None:
        """Paste ``s`` into ``img`` (H, W, 4), its ``ha``/``va`` point at display (x, y) (y upwards);
        ``clip``: (col0, row0, col1, row1) of the region it may cover."""
        mask, (left, right, top, bottom, baseline) = self._get(s)
        if not mask.size:
            return
        h, w = img.shape[:2]
        ax_ = {"left": left, "center": (left + right) / 2.0, "right": right}[ha]
        ay_ = {"top": top, "center": (top + bottom) / 2.0, "bottom": bottom, "baseline": baseline,
               "center_baseline": (top + baseline) / 2.0}[va]
        c0 = int(round(x - ax_))
        r0 = int(round(h - y - ay_))
        cc0, rr0, cc1, rr1 = clip if clip is not None else (0, 0, w, h)
        a0, b0 = max(c0, cc0), max(r0, rr0)
        a1, b1 = min(c0 + mask.shape[1], cc1), min(r0 + mask.shape[0], rr1)
        if a1 <= a0 or b1 <= b0:
            return
        m = mask[b0 - r0 : b1 - r0, a0 - c0 : a1 - c0, None]
        sub = img[b0:b1, a0:a1, :3]
        sub[...] = (sub * (1.0 - m) + self._color * m + 0.5).astype(np.uint8)


class _Overlay:
    """A part of an RGBA buffer drawn on a clear (transparent) one, pasted over others later."""

    def __init__(self, rgba: np.ndarray, bbox: Any) -> None:
        h, w = rgba.shape[:2]
        self.c0, self.c1 = max(0, int(np.floor(bbox.x0)) - 2), min(w, int(np.ceil(bbox.x1)) + 2)
        self.r0, self.r1 = max(0, int(np.floor(h - bbox.y1)) - 2), min(h, int(np.ceil(h - bbox.y0)) + 2)
        part = rgba[self.r0 : self.r1, self.c0 : self.c1].astype(np.float32)
        self.alpha = part[..., 3:] / 255.0
        self.premultiplied = part[..., :3] * self.alpha  # Agg's buffer holds straight (not premultiplied) colours

    def paste(self, img: np.ndarray) -> None:
        sub = img[self.r0 : self.r1, self.c0 : self.c1, :3]
        sub[...] = (sub * (1.0 - self.alpha) + self.premultiplied + 0.5).astype(np.uint8)


class _Frames:
    """The figure of an animation and its frames, drawn into the figure's Agg buffer."""

    def __init__(self, result: Result, idx: np.ndarray, dpi: int, trail: float) -> None:
        self.result = result
        self.idx = idx
        self.trail = trail
        r = result
        n = r.n_robots
        self.index = formation_index(r)
        self.half = _view_half_width(r, idx)
        self.centre = r.desired[idx, :, :2].mean(axis=1)
        self.marker = 0.06
        times = [float(p["time"]) for p in (r.scenario or {}).get("perturbations", []) or [] if "time" in p]
        self.jumps = sorted({int(np.searchsorted(r.t, tp)) for tp in times} - {0})  # first samples after jumps
        colors = robot_colors(n)
        self.names = robot_names(r) if n <= _NAMED else []
        # 9.6 x 4.8 in: multiples of 16 pixels at the usual dpi (what H.264 encoders want)
        self.fig = plt.figure(figsize=(9.6, 4.8), dpi=dpi)
        self.canvas = cast(FigureCanvasAgg, self.fig.canvas)  # headless: Agg
        gs = self.fig.add_gridspec(1, 2, width_ratios=[1.15, 1.0])
        ax = self.ax = self.fig.add_subplot(gs[0, 0])
        ax_i = self.ax_i = self.fig.add_subplot(gs[0, 1])
        ax.xaxis.set_major_formatter(_plain())
        ax.yaxis.set_major_formatter(_plain())
        self.desired = ax.plot(r.desired[:, :, 0], r.desired[:, :, 1], color="0.85", lw=0.6, zorder=1)
        self.structure = Polygon(np.zeros((3, 2)), closed=True, facecolor=to_rgba(STRUCTURE_COLOR, 0.08),
                                 edgecolor=to_rgba(STRUCTURE_COLOR, 0.6), lw=1.0, ls="--", zorder=2,
                                 label="virtual structure")
        ax.add_patch(self.structure)
        self.places = ax.scatter(np.zeros(n), np.zeros(n), s=40, facecolors="none", edgecolors=colors,
                                 linewidths=1.2, zorder=3, label="desired places")
        self.trails = LineCollection([np.zeros((0, 2))] * n, colors=colors, linewidths=1.0, zorder=3,
                                     capstyle="projecting", joinstyle="round")
        ax.add_collection(self.trails, autolim=False)
        self.bodies = PolyCollection(list(np.zeros((n, 3, 2))), facecolors=colors, edgecolors=colors, linewidths=1.0,
                                     zorder=4)
        ax.add_collection(self.bodies, autolim=False)
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.grid(True, lw=GRID_LW)
        self.legend = ax.legend(loc="upper right", fontsize=7)
        self.title = ax.set_title("")
        positive = self.index[self.index > 0]
        log = positive.size > 0 and positive.max() / max(positive.min(), 1e-300) > 100
        self.floor = positive.min() if log and positive.size else 0.0
        ax_i.plot(r.t, np.maximum(self.index, self.floor), color="0.6", lw=1.0)
        (self.i_line,) = ax_i.plot([], [], color=INDEX_COLOR, lw=1.5)
        (self.i_dot,) = ax_i.plot([], [], "o", color=CURSOR_COLOR, ms=5)
        if log:
            ax_i.set_yscale("log")
        ax_i.set_xlabel("t [s]")
        ax_i.set_ylabel("I [m²], Eq. (43)")
        ax_i.set_title("formation index I(t)")
        ax_i.grid(True, lw=GRID_LW)
        name = r.scenario.get("name", "") if r.scenario else ""
        self.fig.suptitle(f"{name} ({r.law} law, {n} robots)" if name else f"{r.law} law, {n} robots")
        # Lay the figure out once (as it always was: before any frame is shown) ...
        self.fig.tight_layout()
        self._view(0)
        self.title.set_text(self._time_text(0))
        self.canvas.draw()
        # ... then fix the left axis labels where they are and let this module draw that panel's ticks.
        to_axes = ax.transAxes.inverted()
        ax.xaxis.set_label_coords(0.5, to_axes.transform((0.0, ax.xaxis.label.get_position()[1]))[1])
        ax.yaxis.set_label_coords(to_axes.transform((ax.yaxis.label.get_position()[0], 0.0))[0], 0.5)
        ax.tick_params(which="both", bottom=False, top=False, left=False, right=False, labelbottom=False,
                       labelleft=False)
        ax.grid(False)
        major = matplotlib.rcParams
        tick_kw: dict[str, Any] = {"ls": "none", "color": major["xtick.color"], "ms": major["xtick.major.size"],
                   "mew": major["xtick.major.width"], "clip_on": False}
        self.xticks = Line2D([], [], transform=ax.get_xaxis_transform(), **tick_kw, marker=_TICK_DOWN)
        self.yticks = Line2D([], [], transform=ax.get_yaxis_transform(), **tick_kw, marker=_TICK_LEFT)
        grid_kw = {"colors": major["grid.color"], "linewidths": GRID_LW, "zorder": 1.5}
        self.xgrid = LineCollection([], transform=ax.get_xaxis_transform(), **grid_kw)
        self.ygrid = LineCollection([], transform=ax.get_yaxis_transform(), **grid_kw)
        for a in (self.xticks, self.yticks, self.xgrid, self.ygrid):
            a.set_figure(self.fig)
        self.xgrid.set_clip_path(ax.patch)
        self.ygrid.set_clip_path(ax.patch)
        pad = (major["xtick.major.size"] + major["xtick.major.pad"]) * dpi / 72.0
        self.tick_pad = pad
        self.labels = _Stamps(dpi, FontProperties(size=major["xtick.labelsize"]).get_size_in_points())
        self.name_stamps = _Stamps(dpi, 7.0, "#222222")
        self.time_stamps = _Stamps(dpi, float(self.title.get_fontsize()), to_hex(self.title.get_color()))
        self.time_at = self.title.get_transform().transform(self.title.get_position())  # its centre, on the baseline
        # Drawn every frame, in this order (the order of their z-levels); the rest is the background.
        self.moving: list[Any] = [*self.desired, self.xgrid, self.ygrid, self.structure, *ax.spines.values(),
                                  self.places, self.trails, self.bodies, self.i_line, self.i_dot]
        for a in [*self.moving, self.legend, self.title]:
            a.set_animated(True)
        self.renderer: Any = self.canvas.get_renderer()
        # The legend does not move in the panel: drawn once on a clear buffer, then pasted over each frame.
        self.renderer.clear()
        self.legend.draw(self.renderer)
        self.overlay = _Overlay(np.asarray(self.canvas.buffer_rgba()), self.legend.get_window_extent(self.renderer))
        self.canvas.draw()
        self.background = self.canvas.copy_from_bbox(self.fig.bbox)

    @staticmethod
    def _time_text_of(t: float) -> str:
        return f"t = {t:7.2f} s"

    def _time_text(self, f: int) -> str:
        return self._time_text_of(float(self.result.t[self.idx[f]]))

    def _view(self, f: int) -> None:
        """Frame f's view, the places, the structure, the trails, the robots and the point on I(t)."""
        r = self.result
        t = r.t
        k = int(self.idx[f])
        c = self.centre[f]
        hw = float(self.half[f])
        self.ax.set_xlim(c[0] - 1.15 * hw, c[0] + 1.15 * hw)
        self.ax.set_ylim(c[1] - hw, c[1] + hw)
        self.structure.set_xy(outline_ring(r.desired[k, :, :2]))
        self.places.set_offsets(r.desired[k, :, :2])
        k0 = int(np.searchsorted(t, t[k] - self.trail))
        trail = r.pose[k0 : k + 1, :, :2]
        cuts = [j - k0 for j in self.jumps if k0 < j <= k]
        if cuts:  # no line across a perturbation's jump
            trail = np.insert(trail, cuts, np.nan, axis=0)
        self.trails.set_segments([trail[:, i] for i in range(r.n_robots)])
        self.bodies.set_verts(list(_robot_markers(r.pose[k, :, :3], self.marker * hw)))
        shown = np.maximum(self.index[: k + 1], self.floor)
        self.i_line.set_data(t[: k + 1], shown)
        self.i_dot.set_data([t[k]], [shown[-1]])

    @property
    def size(self) -> tuple[int, int]:
        w, h = self.canvas.get_width_height()
        return int(w), int(h)

    def draw(self, f: int) -> np.ndarray:
        """Draw frame f and return the figure's RGBA buffer (H, W, 4), valid until the next frame."""
        self._view(f)
        ax = self.ax
        (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
        xs = _ticks(ax.xaxis, x0, x1)
        ys = _ticks(ax.yaxis, y0, y1)
        self.xticks.set_data(xs, np.zeros_like(xs))
        self.yticks.set_data(np.zeros_like(ys), ys)
        self.xgrid.set_segments([((x, 0.0), (x, 1.0)) for x in xs])
        self.ygrid.set_segments([((0.0, y), (1.0, y)) for y in ys])
        self.canvas.restore_region(self.background)
        for a in self.moving:
            a.draw(self.renderer)
        self.xticks.draw(self.renderer)
        self.yticks.draw(self.renderer)
        img = np.asarray(self.canvas.buffer_rgba())
        self.overlay.paste(img)
        box = ax.bbox
        to_px = ax.transData
        for x, s in zip(xs, ax.xaxis.get_major_formatter().format_ticks(list(xs)), strict=True):
            self.labels.paste(img, s, to_px.transform((x, 0.0))[0], box.y0 - self.tick_pad, "center", "top")
        for y, s in zip(ys, ax.yaxis.get_major_formatter().format_ticks(list(ys)), strict=True):
            self.labels.paste(img, s, box.x0 - self.tick_pad, to_px.transform((0.0, y))[1], "right",
                              "center_baseline")
        self.time_stamps.paste(img, self._time_text(f), float(self.time_at[0]), float(self.time_at[1]), "center",
                               "baseline")
        if self.names:
            h = img.shape[0]
            clip = (int(np.ceil(box.x0)), int(np.ceil(h - box.y1)), int(box.x1), int(h - box.y0))
            k = int(self.idx[f])
            off = 4.0 * self.fig.dpi / 72.0
            for (px, py), s in zip(to_px.transform(self.result.pose[k, :, :2]), self.names, strict=True):
                self.name_stamps.paste(img, s, px + off, py + off, "left", "bottom", clip)
        return img

    def __iter__(self) -> Iterator[np.ndarray]:
        """The frames as (H, W, 3) uint8 arrays (copies)."""
        for f in range(len(self.idx)):
            yield self.draw(f)[..., :3].copy()

    def close(self) -> None:
        plt.close(self.fig)


def _plain() -> ScalarFormatter:
    """Tick labels as plain numbers: no offset, no ×10^k (a moving view must not switch notation)."""
    fmt = ScalarFormatter(useOffset=False)
    fmt.set_scientific(False)
    return fmt


def _ticks(axis: Any, lo: float, hi: float) -> np.ndarray:
    """Major tick positions of an axis over [lo, hi], as matplotlib places them."""
    locs = np.asarray(axis.get_major_locator().tick_values(lo, hi), dtype=float)
    tol = 1e-9 * (hi - lo)
    return locs[(locs >= lo - tol) & (locs <= hi + tol)]


def animate(
    result: Result,
    path: str | Path,
    *,
    fmt: Format | None = None,
    fps: int = 20,
    max_frames: int = 300,
    dpi: int = 100,
    trail: float | None = None,
    progress: Progress | None = None,
) -> Path:
    """Write an animation of a run: robots, desired places, the virtual structure and I(t).

    Parameters
    ----------
    result : Result
        A run (e.g. :func:`vsform.load_result` of ``result.nc``).
    path : path
        The file to write; its suffix gives the format unless ``fmt`` is given.
    fmt : 'mp4' or 'gif', optional
        MP4 through imageio-ffmpeg's bundled ffmpeg (H.264), GIF through Pillow.
    fps : int
        Frames per second of the file.
    max_frames : int
        At most this many frames, spread evenly over the run (first and last sample included).
    dpi : int
        Resolution; the figure is 9.6 x 4.8 inches (960 x 480 pixels at 100 dpi).
    trail : float, optional
        Length of the drawn path behind each robot [s] (default a tenth of the run).
    progress : callable, optional
        ``progress(done, total)``, called with (0, total) first, after each frame drawn and encoded, and
        with (total, total) once the file is complete.

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    ScenarioError
        For an unknown format, bad numbers, or when the encoder's package is not installed.
    """
    path = Path(path)
    fmt = fmt or path.suffix.lower().lstrip(".")  # type: ignore[assignment]
    if fmt not in FORMATS:
        raise ScenarioError(f"--format: expected one of {', '.join(FORMATS)}; got {fmt!r}")
    if fps <= 0 or max_frames <= 0 or dpi <= 0:
        raise ScenarioError(f"animate: fps, frames and dpi must be > 0; got {fps}, {max_frames}, {dpi}")
    if result.n_t == 0:
        raise ScenarioError("animate: the result has no samples")
    idx = even_frames(result.n_t, max_frames)
    span = float(result.t[-1] - result.t[0])
    frames = _Frames(result, idx, dpi, trail if trail is not None else max(span / 10.0, 1e-9))
    report = progress or (lambda done, total: None)
    try:
        report(0, len(idx))
        if fmt == "mp4":
            _write_mp4(frames, path, fps, report)
        else:
            _write_gif(frames, path, fps, report)
    finally:
        frames.close()
    report(len(idx), len(idx))
    return path


def _write_mp4(frames: _Frames, path: Path, fps: int, report: Progress) -> None:
    try:
        import imageio_ffmpeg  # optional extra [anim]: only MP4 needs it
    except ImportError:  # pragma: no cover - the extra is part of [test]
        raise ScenarioError('animate: MP4 needs imageio-ffmpeg: pip install "vsform[anim]"') from None
    n = len(frames.idx)
    with atomic_path(path, suffix=".part.mp4") as tmp:  # the suffix tells the encoder the format
        # x264's "veryfast" preset: three times the speed of its default for a file a few per cent larger
        writer: Any = imageio_ffmpeg.write_frames(str(tmp), frames.size, fps=fps, codec="libx264",
                                                  pix_fmt_in="rgba", pix_fmt_out="yuv420p", macro_block_size=16,
                                                  ffmpeg_log_level="error", output_params=["-preset", "veryfast"])
        writer.send(None)
        try:
            for f in range(n):
                frames.draw(f)
                writer.send(frames.canvas.buffer_rgba())  # Agg's buffer straight into ffmpeg's pipe
                if f + 1 < n:
                    report(f + 1, n)
        finally:
            writer.close()


def _palette(frames: _Frames) -> Any:
    """One GIF palette for every frame: the median cut of the first, middle and last frames together."""
    from PIL import Image  # optional extra [anim]: only GIF needs it

    n = len(frames.idx)
    picks = sorted({0, n // 2, n - 1})
    sample = np.concatenate([frames.draw(f)[..., :3].copy() for f in picks], axis=0)
    return Image.fromarray(sample).quantize(colors=_GIF_COLORS, method=Image.Quantize.MEDIANCUT)


def _write_gif(frames: _Frames, path: Path, fps: int, report: Progress) -> None:
    try:
        from PIL import Image  # optional extra [anim]: only GIF needs it
    except ImportError:  # pragma: no cover
        raise ScenarioError('animate: GIF needs Pillow: pip install "vsform[anim]"') from None
    palette = _palette(frames)
    n = len(frames.idx)

    def quantised() -> Iterator[Any]:
        # one byte per pixel as soon as drawn: memory stays small
        for f in range(n):
            frames.draw(f)
            rgba = Image.frombuffer("RGBA", frames.size, frames.canvas.buffer_rgba(), "raw", "RGBA", 0, 1)
            yield rgba.convert("RGB").quantize(palette=palette, dither=Image.Dither.NONE)
            if f + 1 < n:
                report(f + 1, n)

    images = quantised()
    first = next(images)
    with atomic_path(path, suffix=".part.gif") as tmp:
        first.save(tmp, format="GIF", save_all=True, append_images=images, duration=max(1, round(1000 / fps)),
                   loop=0, disposal=1)
