"""Drawing the safety filter's world: obstacles, the arena, the robots' safety discs, and when the filter acted.

Small self-contained functions for the figures and the report (:mod:`vsform.views.plot`,
:mod:`vsform.views.report` may call them): :func:`draw_geometry` on a trajectory's axes,
:func:`draw_safety_discs` at one sample, :func:`mark_active` (where the filter acted) on the plane,
:func:`shade_active` (when) on a time axis, and
:func:`safety_figure`, a figure of its own (the plane with the closest approach marked, and the least
distance between robots over time against the safety distance, with the filter's active intervals).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from vsform.config.scenario import Scenario
from vsform.core.safety import Circle, all_pairs, safety_distances
from vsform.result import Result
from vsform.sim.safety import geometry
from vsform.views.style import ACTIVE_COLOR, OBSTACLE_COLOR, SAFETY_COLOR

if TYPE_CHECKING:
    from matplotlib.axes import Axes

# the colours of what is not a robot come from views/style.py (no robot's colour means anything else)
OBSTACLE_COLOUR, DISC_COLOUR, ACTIVE_COLOUR = OBSTACLE_COLOR, SAFETY_COLOR, ACTIVE_COLOR


def draw_geometry(ax: Axes, scenario: dict[str, Any]) -> None:
    """The scenario's obstacles (grey) and arena (dashed) on plane axes (x, y) [m]."""
    from matplotlib.patches import Circle as CirclePatch  # heavy: only when a figure is drawn
    from matplotlib.patches import Polygon as PolygonPatch
    from matplotlib.patches import Rectangle

    obstacles, arena = geometry(Scenario.model_validate(scenario))
    for ob in obstacles:
        if isinstance(ob, Circle):
            ax.add_patch(CirclePatch(tuple(ob.centre), ob.radius, color=OBSTACLE_COLOUR, alpha=0.5, lw=0))
        else:
            ax.add_patch(PolygonPatch(ob.vertices, closed=True, color=OBSTACLE_COLOUR, alpha=0.5, lw=0))
    if arena is not None:
        ax.add_patch(Rectangle((arena.x_min, arena.y_min), arena.x_max - arena.x_min, arena.y_max - arena.y_min,
                               fill=False, ls="--", color="k", lw=1))


def draw_safety_discs(ax: Axes, pose: np.ndarray, distance: float, label: str | None = None) -> None:
    """Each robot's safety disc (radius distance / 2: two discs touch at the safety distance) at poses (N, 3)."""
    from matplotlib.patches import Circle as CirclePatch

    for k, p in enumerate(pose):
        ax.add_patch(CirclePatch((p[0], p[1]), distance / 2, fill=False, color=DISC_COLOUR, lw=0.8,
                                 label=label if k == 0 else None))


def shade_active(ax: Axes, intervals: list[list[float]], label: str = "filter active") -> None:
    """Shade the filter's active intervals [[t0, t1], ...] on a time axis."""
    for k, (a, b) in enumerate(intervals):
        ax.axvspan(a, b, color=ACTIVE_COLOUR, alpha=0.25, lw=0, label=label if k == 0 else None)


def mark_active(ax: Axes, t: np.ndarray, pose: np.ndarray, intervals: list[list[float]]) -> None:
    """Mark on plane axes where the robots were (poses (n_t, N, 3) at times t) while the filter acted."""
    on = np.zeros(t.size, dtype=bool)
    for a, b in intervals:
        on |= (t >= a) & (t < b)
    if on.any():
        xy = pose[on, :, :2].reshape(-1, 2)
        ax.plot(xy[:, 0], xy[:, 1], ".", ms=2, color=ACTIVE_COLOUR, label="filter active")


def safety_figure(result: Result, path: str | Path) -> Path:
    """A figure of a run with ``safety``/``obstacles``/``arena``: paths, geometry and the safety discs at the
    closest approach; the least robot-robot distance over time with the safety distance and the filter's
    active intervals. Written to ``path`` (PNG); returns it."""
    import matplotlib.pyplot as plt  # heavy: only when a figure is drawn

    sc = result.scenario
    safety = sc.get("safety") or {}
    distance = safety.get("distance")
    d, _ = safety_distances(result.pose, geometry(Scenario.model_validate(sc))[0])
    fig, (ax, ax_t) = plt.subplots(1, 2, figsize=(11, 4.6), width_ratios=(1, 1.3))
    draw_geometry(ax, sc)
    intervals = (result.info.get("safety") or {}).get("active_intervals", [])
    for i, name in enumerate(result.names):
        ax.plot(result.pose[:, i, 0], result.pose[:, i, 1], lw=1, label=name)
    mark_active(ax, result.t, result.pose, intervals)
    if d.shape[1]:
        k = int(np.unravel_index(int(np.argmin(d)), d.shape)[0])
        if distance is not None:
            draw_safety_discs(ax, result.pose[k], float(distance), f"safety discs at t = {result.t[k]:.2f} s")
        least = d.min(axis=1)
        ax_t.plot(result.t, least, color="k", lw=1, label="least distance between robots")
        pr = all_pairs(result.n_robots)[int(np.argmin(d[k]))]
        ax.plot(result.pose[k, pr, 0], result.pose[k, pr, 1], "x", color=DISC_COLOUR)
    if distance is not None:
        ax_t.axhline(float(distance), color=DISC_COLOUR, ls="--", lw=1, label="safety distance")
    shade_active(ax_t, intervals)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(fontsize=7, loc="best")
    ax_t.set_xlabel("t [s]")
    ax_t.set_ylabel("distance [m]")
    ax_t.legend(fontsize=7, loc="best")
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
