"""Functions of a Result: the formation index (43), tracking-error norms, decay rates, settling times."""

from __future__ import annotations

import numpy as np

from vsform.result import Result


def formation_index(result: Result) -> np.ndarray:
    """Formation geometry maintenance index, Eq. (43), for any N.

    I(t) = sum_i sum_{j != i} (||r_i(t) - r_j(t)|| - ||p_i(t) - p_j(t)||)^2, each unordered pair counted
    twice, r_i = (x_i, y_i) the robots' positions and p_i(t) their places. Returns (n_t,) [m^2].
    """
    return formation_index_of(result.pose[..., :2], result.place)


def formation_index_of(positions: np.ndarray, places: np.ndarray) -> np.ndarray:
    """Eq. (43) from positions (n_t, N, 2) and places (n_t, N, 2) (or (N, 2), constant)."""
    places = np.broadcast_to(places, positions.shape)
    n = positions.shape[1]
    if n < 2:
        return np.zeros(positions.shape[0])
    i, j = np.triu_indices(n, k=1)
    dr = np.linalg.norm(positions[:, i] - positions[:, j], axis=-1)
    dp = np.linalg.norm(places[:, i] - places[:, j], axis=-1)
    return 2.0 * np.sum((dr - dp) ** 2, axis=1)


def tracking_error_norm(result: Result) -> np.ndarray:
    """Per-robot position error ||(xe, ye)|| (n_t, N) [m] (equal to ||r_d - r||)."""
    return np.linalg.norm(result.error[..., :2], axis=-1)


def decay_rate(t: np.ndarray, signal: np.ndarray, window: tuple[float, float]) -> float:
    """Exponential decay rate lambda of ``signal ~ a exp(-lambda t)`` over ``window`` [1/s].

    A least-squares line through log(signal) on the samples in the window (positive samples only).
    Returns nan when fewer than two positive samples lie in the window.
    """
    t = np.asarray(t)
    s = np.asarray(signal)
    m = (t >= window[0]) & (t <= window[1]) & (s > 0) & np.isfinite(s)
    if m.sum() < 2:
        return float("nan")
    slope = np.polyfit(t[m], np.log(s[m]), 1)[0]
    return float(-slope)


def time_below(
    t: np.ndarray, signal: np.ndarray, fraction: float, after: float = 0.0, until: float | None = None
) -> float:
    """Time from the peak of ``signal`` (on ``after <= t <= until``) until it falls below
    ``fraction * peak`` for good (within that span). Returns inf if it never does. [s]"""
    t = np.asarray(t)
    s = np.asarray(signal)
    m = (t >= after) & ((t <= until) if until is not None else True)
    ts, ss = t[m], s[m]
    if ts.size == 0:
        return float("nan")
    k = int(np.argmax(ss))
    peak = ss[k]
    if peak <= 0:
        return 0.0
    above = np.nonzero(ss[k:] >= fraction * peak)[0]
    last = k + int(above[-1])
    if last + 1 >= ts.size:
        return float("inf")
    return float(ts[last + 1] - ts[k])


def peak(t: np.ndarray, signal: np.ndarray, after: float = 0.0, until: float | None = None) -> tuple[float, float]:
    """(time, value) of the maximum of ``signal`` on after <= t <= until."""
    t = np.asarray(t)
    s = np.asarray(signal)
    m = (t >= after) & ((t <= until) if until is not None else True)
    k = int(np.argmax(s[m]))
    return float(t[m][k]), float(s[m][k])


def integral(t: np.ndarray, signal: np.ndarray, after: float = 0.0, until: float | None = None) -> float:
    """Trapezoidal integral of ``signal`` over after <= t <= until."""
    t = np.asarray(t)
    s = np.asarray(signal)
    m = (t >= after) & ((t <= until) if until is not None else True)
    return float(np.trapezoid(s[m], t[m]))


def first_perturbation(result: Result) -> tuple[float, int]:
    """(time [s], 0-based robot) of the first perturbation of the run's scenario (robot by number or name)."""
    p = result.scenario["perturbations"][0]
    robot = p["robot"]
    return float(p["time"]), (robot - 1 if isinstance(robot, int) else list(result.names).index(robot))
