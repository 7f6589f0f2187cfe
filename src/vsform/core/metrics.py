"""The run metrics, on arrays: the formation index (43), position errors, peaks, window means, integrals,
decay rates and recovery times.

Every number that the cli (``summary.json``), the report, the sweep's table and the Section-5 experiment
write is computed by these functions; they take sample times ``t`` (n_t,) [s] and signals on them, never a
:class:`~vsform.result.Result` (:mod:`vsform.result` applies them to one: ``formation_index(result)``...).

Windows: :func:`peak`, :func:`integral` and :func:`time_below` measure on ``after <= t <= until``
(``until`` None: to the end); :func:`window_mean` on ``start <= t < stop``.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


def formation_index_of(positions: np.ndarray, places: np.ndarray) -> np.ndarray:
    """Formation geometry maintenance index, Eq. (43), for any N.

    I(t) = sum_i sum_{j != i} (||r_i(t) - r_j(t)|| - ||p_i(t) - p_j(t)||)^2, each unordered pair counted
    twice, r_i = (x_i, y_i) the robots' positions and p_i(t) their places.

    Parameters
    ----------
    positions : (n_t, N, 2) robot positions [m]
    places : (n_t, N, 2) places in the virtual centre's frame, or (N, 2) when constant [m]

    Returns
    -------
    (n_t,) I(t) [m^2]; zeros for fewer than two robots.
    """
    places = np.broadcast_to(places, positions.shape)
    n = positions.shape[1]
    if n < 2:
        return np.zeros(positions.shape[0])
    i, j = np.triu_indices(n, k=1)
    dr = np.linalg.norm(positions[:, i] - positions[:, j], axis=-1)
    dp = np.linalg.norm(places[:, i] - places[:, j], axis=-1)
    return 2.0 * np.sum((dr - dp) ** 2, axis=1)


def position_error_norm(error: np.ndarray) -> np.ndarray:
    """Per-robot position error ||(xe, ye)|| of Eq. (14) (equal to ||r_d - r||).

    Parameters
    ----------
    error : (n_t, N, 3) tracking errors (xe, ye, thetae)

    Returns
    -------
    (n_t, N) [m]
    """
    return np.linalg.norm(error[..., :2], axis=-1)


def _within(t: np.ndarray, after: float, until: float | None, include_until: bool = True) -> np.ndarray:
    """The samples ``after <= t <= until`` (``< until`` unless ``include_until``; no end when None)."""
    if until is None:
        return t >= after
    return (t >= after) & ((t <= until) if include_until else (t < until))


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
    ``fraction * peak`` for good (within that span). Returns inf if it never does, nan for an empty
    span, 0 for a peak <= 0. [s]"""
    t = np.asarray(t)
    s = np.asarray(signal)
    m = _within(t, after, until)
    ts, ss = t[m], s[m]
    if ts.size == 0:
        return float("nan")
    k = int(np.argmax(ss))
    top = ss[k]
    if top <= 0:
        return 0.0
    above = np.nonzero(ss[k:] >= fraction * top)[0]
    last = k + int(above[-1])
    if last + 1 >= ts.size:
        return float("inf")
    return float(ts[last + 1] - ts[k])


def peak(t: np.ndarray, signal: np.ndarray, after: float = 0.0, until: float | None = None) -> tuple[float, float]:
    """(time [s], value) of the maximum of ``signal`` on ``after <= t <= until`` (its first sample, if
    the maximum repeats).

    Raises
    ------
    ValueError
        If no sample lies in the span.
    """
    t = np.asarray(t)
    s = np.asarray(signal)
    m = _within(t, after, until)
    k = int(np.argmax(s[m]))
    return float(t[m][k]), float(s[m][k])


def integral(
    t: np.ndarray, signal: np.ndarray, after: float = 0.0, until: float | None = None, *, include_until: bool = True
) -> float:
    """Trapezoidal integral of ``signal`` over the samples ``after <= t <= until`` (``t < until`` when not
    ``include_until``: the span before an event, without the event's own sample)."""
    t = np.asarray(t)
    s = np.asarray(signal)
    m = _within(t, after, until, include_until)
    return float(np.trapezoid(s[m], t[m]))


def window_mean(
    t: np.ndarray, signal: np.ndarray, start: float, stop: float, columns: Sequence[int] | None = None
) -> float:
    """Mean of ``signal`` over the samples ``start <= t < stop``; nan when none lies there (a baseline
    before a perturbation, the noise floor at the end of a run).

    A 2-D ``signal`` (n_t, N) is averaged over all its columns, or over ``columns`` (robots) only.
    """
    t = np.asarray(t)
    s = np.asarray(signal)
    m = (t >= start) & (t < stop)
    if not m.any():
        return float("nan")
    inside = s[m] if columns is None else s[m][:, list(columns)]
    return float(np.mean(inside))


def recovery_time(t: np.ndarray, signal: np.ndarray, after: float, level: float, fraction: float) -> float:
    """Time from ``after`` until ``signal - level`` stays below ``fraction`` of its peak (after ``after``).

    Returns 0 when the signal never rises above ``level``, inf when it has not settled by the end, nan
    when no sample lies at or after ``after``. [s]
    """
    t = np.asarray(t)
    s = np.asarray(signal)
    m = t >= after
    ts, excess = t[m], s[m] - level
    if ts.size == 0:
        return float("nan")
    top = float(np.max(excess))
    if not top > 0:
        return 0.0
    above = np.flatnonzero(excess > fraction * top)
    last = int(above[-1])
    if last + 1 >= ts.size:
        return float("inf")
    return float(ts[last + 1] - after)


@dataclass(frozen=True)
class Response:
    """The response of a run to a perturbation at ``after`` (:func:`response`).

    Attributes
    ----------
    pre : mean I over the baseline window before ``after`` (nan if no sample lies there) [m^2]
    peak, peak_time : the maximum of I at or after ``after`` and when, relative to ``after`` [m^2], [s]
    integral : integral of I from ``after`` to the end [m^2 s]
    recovery_time : :func:`recovery_time` of I against ``pre`` (against 0 without a baseline) [s]
    final : I at the last sample [m^2]
    error_peak, error_final : the largest robot position error ||(xe, ye)|| at or after ``after``, and at
        the last sample [m]
    """

    pre: float
    peak: float
    peak_time: float
    integral: float
    recovery_time: float
    final: float
    error_peak: float
    error_final: float


def response(
    t: np.ndarray, index: np.ndarray, error_norm: np.ndarray, after: float, baseline_window: float, fraction: float
) -> Response:
    """How the formation index (43) and the position errors (14) answer a perturbation at ``after``.

    Parameters
    ----------
    t : (n_t,) sample times [s], at least one at or after ``after``
    index : (n_t,) I(t) [m^2]
    error_norm : (n_t, N) ||(xe, ye)|| per robot [m]
    after : start of the response [s]
    baseline_window : the baseline is the mean of I over ``after - baseline_window <= t < after`` [s]
    fraction : recovered once I - baseline stays below this fraction of its peak
    """
    t = np.asarray(t)
    pre = window_mean(t, index, after - baseline_window, after)
    has_pre = bool(np.any((t >= after - baseline_window) & (t < after)))
    t_pk, i_pk = peak(t, index, after)
    err = np.asarray(error_norm).max(axis=1)
    return Response(
        pre=pre,
        peak=i_pk,
        peak_time=t_pk - after,
        integral=integral(t, index, after),
        recovery_time=recovery_time(t, index, after, pre if has_pre else 0.0, fraction),
        final=float(index[-1]),
        error_peak=peak(t, err, after)[1],
        error_final=float(err[-1]),
    )


@dataclass(frozen=True)
class Decay:
    """How a signal decays over a window (:func:`decay`).

    Attributes
    ----------
    start, end : times of the window's first and last samples [s]
    peak, peak_time : the signal's maximum in the window and when [s]
    final : its value at the last sample
    rate : exponential decay rate [1/s] fitted to the upper envelope after the peak (nan with fewer than
        five envelope samples between 1e-10 and 0.5 of the peak)
    time_to_fraction : :func:`time_below` the ``fraction`` of the peak [s]
    """

    start: float
    end: float
    peak: float
    peak_time: float
    final: float
    rate: float
    time_to_fraction: float


def decay(t: np.ndarray, signal: np.ndarray, t0: float, t1: float, fraction: float = 0.01) -> Decay | None:
    """Peak of a decaying signal on ``t0 <= t <= t1``, its value at the end, an exponential-rate estimate
    from the peak on and the time to fall below ``fraction`` of the peak; None when no sample lies there.

    The rate is fitted to the upper envelope (the running maximum from the end of the window), where it
    lies between 1e-10 and 0.5 of the peak: a signal that rises again later in the window lowers the
    rate instead of flipping its sign.
    """
    t = np.asarray(t)
    s = np.asarray(signal)
    m = (t >= t0) & (t <= t1)
    ts, ss = t[m], s[m]
    if ts.size == 0:
        return None
    k = int(np.argmax(ss))
    top = float(ss[k])
    tail_t = ts[k:]
    tail_s = np.maximum.accumulate(ss[k:][::-1])[::-1]  # the envelope: non-increasing
    ok = (tail_s <= 0.5 * top) & (tail_s >= 1e-10 * top) & (tail_s > 0)
    rate = decay_rate(tail_t[ok], tail_s[ok], (float(tail_t[ok][0]), float(tail_t[ok][-1]))) if ok.sum() >= 5 \
        else float("nan")
    return Decay(start=float(ts[0]), end=float(ts[-1]), peak=top, peak_time=float(ts[k]), final=float(ss[-1]),
                 rate=rate, time_to_fraction=time_below(ts, ss, fraction, float(ts[0]), float(ts[-1])))


def segment_bounds(t: np.ndarray, cuts: Sequence[float]) -> list[tuple[float, float]]:
    """The windows between the first sample, each cut (a perturbation's time) and the last sample; each
    window but the last ends 1e-9 s before its cut, so that the sample at a jump starts the next one."""
    bounds = [float(t[0]), *(float(c) for c in cuts), float(t[-1])]
    return [(a, b - (1e-9 if b != bounds[-1] else 0.0)) for a, b in itertools.pairwise(bounds)]
