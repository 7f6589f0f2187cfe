"""Figures from results only (matplotlib, headless Agg): paths, the index I(t), errors, inputs.

Plotting never simulates: every function takes :class:`~vsform.result.Result` objects.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from vsform.io import atomic_path
from vsform.result import Result, formation_index, tracking_error_norm

COLORS = plt.rcParams["axes.prop_cycle"].by_key()["color"]


def _color(i: int) -> str:
    return COLORS[i % len(COLORS)]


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


def _label(result: Result, i: int) -> str:
    """Legend label of robot i: its number, and its name when it has one of its own."""
    name = result.names[i] if i < len(result.names) else ""
    return f"robot {i + 1}" if name in ("", f"r{i + 1}") else f"robot {i + 1} ({name})"


def draw_paths(
    result: Result,
    ax: Any,
    *,
    window: tuple[float, float] | None = None,
    desired: bool = True,
    shapes_at: Sequence[float] = (),
    legend: bool = True,
) -> None:
    """Robot paths (solid) and desired paths (dashed) on the plane, over the time ``window``.

    ``shapes_at``: times at which the formation (robots joined in order) is drawn.
    """
    t = result.t
    m = np.ones_like(t, dtype=bool) if window is None else (t >= window[0]) & (t <= window[1])
    n = result.n_robots
    many = n > 12
    # Break the drawn path at perturbation jumps instead of joining the two sides with a line.
    jumps = [float(p["time"]) for p in (result.scenario or {}).get("perturbations", [])]
    breaks = sorted({int(np.searchsorted(t[m], tj)) for tj in jumps} - {0})
    pose = np.insert(result.pose[m], breaks, np.nan, axis=0) if breaks else result.pose[m]
    for i in range(n):
        c = _color(i)
        lbl = None if many else _label(result, i)
        ax.plot(pose[:, i, 0], pose[:, i, 1], color=c, lw=1.2, label=lbl)
        if desired:
            ax.plot(result.desired[m, i, 0], result.desired[m, i, 1], color=c, lw=0.8, ls="--",
                    label=None if many or i else "desired")
        k0 = int(np.argmax(m))
        ax.plot(result.pose[k0, i, 0], result.pose[k0, i, 1], "o", color=c, ms=4)
    for ts in shapes_at:
        k = int(np.argmin(np.abs(t - ts)))
        pts = result.pose[k, :, :2]
        closed = np.vstack([pts, pts[:1]])
        ax.plot(closed[:, 0], closed[:, 1], color="0.4", lw=0.8)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, lw=0.3)
    if legend and not many:
        ax.legend(fontsize=7, loc="best")


def paths_figure(
    result: Result, *, zoom: tuple[float, float] | None = None, title: str = "", shapes_at: Sequence[float] = ()
) -> Figure:
    """Figure like the paper's Figures 5, 6, 8, 9, 12: (a) whole paths, (b) a zoom on a time window."""
    ncols = 2 if zoom is not None else 1
    fig, axes = plt.subplots(1, ncols, figsize=(6.0 * ncols, 4.8), squeeze=False)
    draw_paths(result, axes[0, 0], shapes_at=shapes_at)
    axes[0, 0].set_title("(a) whole paths" if zoom else title)
    if zoom is not None:
        draw_paths(result, axes[0, 1], window=zoom, legend=False)
        axes[0, 1].set_title(f"(b) t in [{zoom[0]:g}, {zoom[1]:g}] s")
    if title and zoom is not None:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def index_figure(results: Mapping[str, Result], *, title: str = "", log: bool = False,
                 window: tuple[float, float] | None = None) -> Figure:
    """Formation index I(t), Eq. (43), of several results (Figures 7, 10, 13)."""
    fig, ax = plt.subplots(figsize=(7.0, 3.8))
    for k, (label, r) in enumerate(results.items()):
        t = r.t
        m = np.ones_like(t, dtype=bool) if window is None else (t >= window[0]) & (t <= window[1])
        ax.plot(t[m], formation_index(r)[m], color=_color(k), lw=1.2, label=label)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("I [m²]")
    if log:
        ax.set_yscale("log")
    ax.grid(True, lw=0.3)
    ax.legend()
    if title:
        ax.set_title(title)
    fig.tight_layout()
    return fig


def errors_figure(result: Result, *, title: str = "") -> Figure:
    """Tracking errors over time: ||(xe, ye)|| and thetae per robot (Eq. (14))."""
    fig, axes = plt.subplots(2, 1, figsize=(7.0, 5.0), sharex=True)
    pos = tracking_error_norm(result)
    many = result.n_robots > 12
    for i in range(result.n_robots):
        lbl = None if many else _label(result, i)
        axes[0].plot(result.t, pos[:, i], color=_color(i), lw=1.0, label=lbl)
        axes[1].plot(result.t, result.error[:, i, 2], color=_color(i), lw=1.0)
    axes[0].set_ylabel("‖(xe, ye)‖ [m]")
    axes[0].set_yscale("symlog", linthresh=1e-3)
    axes[1].set_ylabel("θe [rad]")
    axes[1].set_xlabel("t [s]")
    for ax in axes:
        ax.grid(True, lw=0.3)
    if not many:
        axes[0].legend(fontsize=7)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def inputs_figure(result: Result, *, title: str = "") -> Figure:
    """Inputs over time: (v, omega), and (F, tau) for the dynamic law."""
    rows = 4 if result.force is not None else 2
    fig, axes = plt.subplots(rows, 1, figsize=(7.0, 1.9 * rows + 0.6), sharex=True)
    labels = ["v [m/s]", "ω [rad/s]", "F [N]", "τ [N m]"]
    columns = [result.velocity[..., 0], result.velocity[..., 1]]
    if result.force is not None:
        columns += [result.force[..., 0], result.force[..., 1]]
    for i in range(result.n_robots):
        for ax, col in zip(axes, columns, strict=True):
            ax.plot(result.t, col[:, i], color=_color(i), lw=0.9)
    for ax, lbl, col in zip(axes, labels, columns, strict=False):
        ax.set_ylabel(lbl)
        _input_scale(ax, col)
        ax.grid(True, lw=0.3)
    axes[-1].set_xlabel("t [s]")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def save_figure(fig: Figure, path: str | Path, dpi: int = 120) -> Path:
    """Save a figure as PNG atomically and close it."""
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format="png")
    plt.close(fig)
    return path


def standard_figures(result: Result, directory: str | Path, *, zoom: tuple[float, float] | None = None) -> list[Path]:
    """The figures of one run (paths, index, errors, inputs) written into ``directory``."""
    directory = Path(directory)
    name = result.scenario.get("name", "run") if result.scenario else "run"
    return [
        save_figure(paths_figure(result, zoom=zoom, title=name), directory / "paths.png"),
        save_figure(index_figure({name: result}, title="formation index (43)", log=True), directory / "index.png"),
        save_figure(errors_figure(result, title="tracking errors (14)"), directory / "errors.png"),
        save_figure(inputs_figure(result, title="inputs"), directory / "inputs.png"),
    ]
