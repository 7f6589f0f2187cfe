"""Animations of a saved run: the robots, their desired places, the virtual structure and I(t).

Drawn from a :class:`~vsform.result.Result` only (never simulates), with matplotlib's headless Agg
backend, frame by frame into an RGB buffer; MP4 is encoded by the ffmpeg binary that ships inside the
``imageio-ffmpeg`` wheel and GIF by Pillow, so nothing needs a display or the network. The file is
written under a temporary name beside the target and renamed when complete.

Install the extra: ``pip install "vsform[anim]"``.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any, Literal

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Polygon
from numpy.lib.stride_tricks import sliding_window_view

from vsform.errors import ScenarioError
from vsform.io import atomic_path
from vsform.result import Result, formation_index
from vsform.views.frames import even_frames, outline_ring
from vsform.views.plot import _color

FORMATS = ("mp4", "gif")

Format = Literal["mp4", "gif"]


# The old names of this module, kept for one release: the frame selection and the structure's outline
# are those of vsform.views.frames (the report's too).
frame_indices = even_frames
structure_outline = outline_ring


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


def _robot_marker(x: float, y: float, theta: float, size: float) -> np.ndarray:
    """A triangle at (x, y) pointing along theta, of length ``size`` [m]: (3, 2)."""
    c, s = np.cos(theta), np.sin(theta)
    body = np.array([[1.0, 0.0], [-0.6, 0.5], [-0.6, -0.5]]) * size
    return np.array([x, y]) + body @ np.array([[c, s], [-s, c]])


class _Frames:
    """The figure of an animation and a generator of its frames as (H, W, 3) uint8 arrays."""

    def __init__(self, result: Result, idx: np.ndarray, dpi: int, trail: float) -> None:
        self.result = result
        self.idx = idx
        self.trail = trail
        r = result
        n = r.n_robots
        self.index = formation_index(r)
        self.half = _view_half_width(r, idx)
        # 9.6 x 4.8 in: multiples of 16 pixels at the usual dpi (what H.264 encoders want)
        self.fig = plt.figure(figsize=(9.6, 4.8), dpi=dpi)
        gs = self.fig.add_gridspec(1, 2, width_ratios=[1.15, 1.0])
        self.ax = self.fig.add_subplot(gs[0, 0])
        self.ax_i = self.fig.add_subplot(gs[0, 1])
        self.ax.plot(r.desired[:, :, 0], r.desired[:, :, 1], color="0.85", lw=0.6, zorder=1)
        self.structure = Polygon(np.zeros((3, 2)), closed=True, facecolor="tab:blue", alpha=0.08,
                                 edgecolor="tab:blue", lw=1.0, ls="--", zorder=2, label="virtual structure")
        self.ax.add_patch(self.structure)
        colors = [_color(i) for i in range(n)]
        self.places = self.ax.scatter(np.zeros(n), np.zeros(n), s=40, facecolors="none", edgecolors=colors,
                                      linewidths=1.2, zorder=3, label="desired places")
        self.trails = [self.ax.plot([], [], color=colors[i], lw=1.0, zorder=3)[0] for i in range(n)]
        self.bodies = [Polygon(np.zeros((3, 2)), closed=True, color=colors[i], zorder=4) for i in range(n)]
        for b in self.bodies:
            self.ax.add_patch(b)
        self.ax.set_aspect("equal", adjustable="box")
        self.ax.set_xlabel("x [m]")
        self.ax.set_ylabel("y [m]")
        self.ax.grid(True, lw=0.3)
        self.ax.legend(loc="upper right", fontsize=7)
        self.title = self.ax.set_title("")
        positive = self.index[self.index > 0]
        log = positive.size > 0 and positive.max() / max(positive.min(), 1e-300) > 100
        floor = positive.min() if log and positive.size else 0.0
        self.ax_i.plot(r.t, np.maximum(self.index, floor), color="0.6", lw=1.0)
        (self.i_line,) = self.ax_i.plot([], [], color="tab:red", lw=1.5)
        (self.i_dot,) = self.ax_i.plot([], [], "o", color="tab:red", ms=5)
        if log:
            self.ax_i.set_yscale("log")
        self.ax_i.set_xlabel("t [s]")
        self.ax_i.set_ylabel("I [m²], Eq. (43)")
        self.ax_i.set_title("formation index I(t)")
        self.ax_i.grid(True, lw=0.3)
        name = r.scenario.get("name", "") if r.scenario else ""
        self.fig.suptitle(f"{name} ({r.law} law, {n} robots)" if name else f"{r.law} law, {n} robots")
        self.fig.tight_layout()
        self.floor = positive.min() if log and positive.size else 0.0
        self.marker = 0.06

    @property
    def size(self) -> tuple[int, int]:
        w, h = self.fig.canvas.get_width_height()
        return int(w), int(h)

    def __iter__(self) -> Iterator[np.ndarray]:
        r = self.result
        t = r.t
        for f, k in enumerate(self.idx):
            c = r.desired[k, :, :2].mean(axis=0)
            hw = float(self.half[f])
            self.ax.set_xlim(c[0] - 1.15 * hw, c[0] + 1.15 * hw)
            self.ax.set_ylim(c[1] - hw, c[1] + hw)
            size = self.marker * hw
            self.structure.set_xy(outline_ring(r.desired[k, :, :2]))
            self.places.set_offsets(r.desired[k, :, :2])
            k0 = int(np.searchsorted(t, t[k] - self.trail))
            for i in range(r.n_robots):
                self.trails[i].set_data(r.pose[k0 : k + 1, i, 0], r.pose[k0 : k + 1, i, 1])
                x, y, theta = r.pose[k, i, :3]
                self.bodies[i].set_xy(_robot_marker(float(x), float(y), float(theta), size))
            shown = np.maximum(self.index[: k + 1], self.floor)
            self.i_line.set_data(t[: k + 1], shown)
            self.i_dot.set_data([t[k]], [shown[-1]])
            self.title.set_text(f"t = {t[k]:7.2f} s")
            self.fig.canvas.draw()
            canvas: Any = self.fig.canvas  # Agg: an RGBA buffer
            yield np.asarray(canvas.buffer_rgba())[..., :3].copy()

    def close(self) -> None:
        plt.close(self.fig)


def animate(
    result: Result,
    path: str | Path,
    *,
    fmt: Format | None = None,
    fps: int = 20,
    max_frames: int = 300,
    dpi: int = 100,
    trail: float | None = None,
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
    try:
        if fmt == "mp4":
            _write_mp4(frames, path, fps)
        else:
            _write_gif(frames, path, fps)
    finally:
        frames.close()
    return path


def _write_mp4(frames: _Frames, path: Path, fps: int) -> None:
    try:
        import imageio_ffmpeg  # optional extra [anim]: only MP4 needs it
    except ImportError:  # pragma: no cover - the extra is part of [test]
        raise ScenarioError('animate: MP4 needs imageio-ffmpeg: pip install "vsform[anim]"') from None
    with atomic_path(path, suffix=".part.mp4") as tmp:  # the suffix tells the encoder the format
        writer: Any = imageio_ffmpeg.write_frames(str(tmp), frames.size, fps=fps, codec="libx264",
                                                  pix_fmt_out="yuv420p", macro_block_size=16,
                                                  ffmpeg_log_level="error")
        writer.send(None)
        try:
            for frame in frames:
                writer.send(np.ascontiguousarray(frame))
        finally:
            writer.close()


def _write_gif(frames: _Frames, path: Path, fps: int) -> None:
    try:
        from PIL import Image  # optional extra [anim]: only GIF needs it
    except ImportError:  # pragma: no cover
        raise ScenarioError('animate: GIF needs Pillow: pip install "vsform[anim]"') from None
    # one byte per pixel as soon as drawn: a GIF is palette-based anyway, and memory stays small
    images = [Image.fromarray(f).quantize(colors=128, method=Image.Quantize.MEDIANCUT) for f in frames]
    with atomic_path(path, suffix=".part.gif") as tmp:
        images[0].save(tmp, format="GIF", save_all=True, append_images=images[1:],
                       duration=max(1, round(1000 / fps)), loop=0, disposal=1)
