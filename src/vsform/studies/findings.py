"""The paper's findings (equations.md), measured on results and reported as holding or not; nothing is tuned
to make them hold."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from vsform.core.metrics import decay_rate, peak, time_below
from vsform.result import Result, first_perturbation, formation_index, tracking_error_norm


@dataclass(frozen=True)
class Finding:
    """One of the paper's findings, what was measured for it, and whether it holds."""

    id: str
    claim: str
    source: str
    measured: dict[str, Any] = field(default_factory=dict)
    holds: bool = False
    criterion: str = ""
    """How the verdict is reached from the measured numbers, in words."""
    threshold: dict[str, Any] = field(default_factory=dict)
    """The numbers the measured ones are compared with (named as in ``criterion``)."""

    @property
    def verdict(self) -> str:
        """``"holds"`` or ``"does not hold"``."""
        return "holds" if self.holds else "does not hold"

    def to_dict(self) -> dict[str, Any]:
        """The finding as stored in findings.json: id, claim, source, criterion, threshold, measured numbers,
        verdict (and ``holds`` as a boolean)."""
        return {"id": self.id, "claim": self.claim, "source": self.source, "criterion": self.criterion,
                "threshold": dict(self.threshold), "measured": dict(self.measured), "verdict": self.verdict,
                "holds": self.holds}

    def summary(self) -> str:
        parts = []
        for k, v in self.measured.items():
            parts.append(f"{k} = {v:.4g}" if isinstance(v, float) else f"{k} = {v}")
        return ", ".join(parts)


def _before(r: Result, t_p: float) -> int:
    return int(np.searchsorted(r.t, t_p) - 1)


CONVERGED_RATIO = 1e-2
"""A convergence finding holds when I just before the perturbation is below this share of its early peak."""

REACT_FACTOR = 10.0
REACT_SIZE_FRACTION = 0.01
"""A robot reacts when its largest error after the perturbation exceeds REACT_FACTOR times its error just
before and REACT_SIZE_FRACTION of the formation's size."""

STILL_SIZE_FRACTION = 1e-4
"""A robot does not react when its path after the perturbation stays within this share of the formation's
size of its path in the same run without the perturbation (integration error)."""


def converge_finding(fid: str, label: str, r: Result, source: str) -> Finding:
    """Robots converge to the shape before the perturbation: I falls to < 1 % of its early peak."""
    t_p, _ = first_perturbation(r)
    idx = formation_index(r)
    k = _before(r, t_p)
    _, i_peak = peak(r.t, idx, 0.0, t_p - 1e-9)
    ratio = float(idx[k] / i_peak) if i_peak > 0 else 0.0
    err = float(tracking_error_norm(r)[k].max())
    return Finding(fid, f"{label}: the robots converge to the triangle before the perturbation", source,
                   {"I_peak_before": i_peak, "I_just_before": float(idx[k]), "ratio": ratio,
                    "max_tracking_error_just_before_m": err}, bool(ratio < CONVERGED_RATIO),
                   f"ratio = I just before the perturbation / peak of I before it < {CONVERGED_RATIO:g}",
                   {"ratio_below": CONVERGED_RATIO})


def react_finding(fid: str, label: str, r: Result, source: str, robots: list[int], should_react: bool,
                  baseline: Result | None = None) -> Finding:
    """Unperturbed robots leave (or do not leave) their trajectories after the perturbation.

    Reacting is measured by the jump of their tracking error (max after / value just before, > 10 and
    more than 1 % of the formation's size); not reacting by the largest distance, after the
    perturbation, between their path and their path in the same run without the perturbation
    (``baseline``), which must stay below 1e-4 of the formation's size (integration error).
    """
    t_p, _ = first_perturbation(r)
    e = tracking_error_norm(r)
    k = _before(r, t_p)
    after = r.t >= t_p
    measured: dict[str, Any] = {}
    verdicts = []
    for i in robots:
        if should_react:
            pre = float(e[k, i])
            post = float(e[after, i].max())
            measured[f"robot{i + 1}_error_before_m"] = pre
            measured[f"robot{i + 1}_max_error_after_m"] = post
            verdicts.append(post > REACT_FACTOR * pre and post > REACT_SIZE_FRACTION * _side(r))
        else:
            if baseline is None:
                raise ValueError("a non-reaction finding needs the unperturbed baseline run")
            dev = float(np.linalg.norm(r.pose[after, i, :2] - baseline.pose[after, i, :2], axis=-1).max())
            measured[f"robot{i + 1}_max_deviation_from_unperturbed_run_m"] = dev
            verdicts.append(dev < STILL_SIZE_FRACTION * _side(r))
    who = " and ".join(f"robot {i + 1}" for i in robots)
    claim = (f"{label}: after the perturbation {who} leave their trajectories to keep the shape" if should_react
             else f"{label}: {who} {'does' if len(robots) == 1 else 'do'} not react to the perturbation")
    size = _side(r)
    if should_react:
        criterion = (f"for each robot: max error after the perturbation > {REACT_FACTOR:g} x its error just before, "
                     f"and > {REACT_SIZE_FRACTION:g} x the formation's size")
        threshold = {"factor_over_error_before": REACT_FACTOR, "formation_size_m": size,
                     "min_error_after_m": REACT_SIZE_FRACTION * size}
    else:
        criterion = (f"for each robot: max distance after the perturbation from its path in the same run without "
                     f"the perturbation < {STILL_SIZE_FRACTION:g} x the formation's size")
        threshold = {"formation_size_m": size, "max_deviation_m": STILL_SIZE_FRACTION * size}
    return Finding(fid, claim, source, measured, all(verdicts), criterion, threshold)


def _side(r: Result) -> float:
    p = r.place[0]
    i, j = np.triu_indices(len(p), 1)
    return float(np.linalg.norm(p[i] - p[j], axis=1).max())


SHARE_MIN = 0.8
"""A pointwise finding ("I is larger / smaller with one graph than with the other") holds when at least
this share of the samples compared agree with it."""

PEAK_END_FRACTION = 0.05
"""Recovery level: "time to 5 %" is the time from a peak of I until I is below this fraction of that
peak for good; the perturbation-peak window ends when both indices are back below it."""


def share_larger(larger: np.ndarray, smaller: np.ndarray, mask: np.ndarray) -> tuple[float, int]:
    """(share, count): the share of the samples selected by ``mask`` where ``larger > smaller`` (strictly),
    and the number of samples compared; the share is nan when ``mask`` selects none."""
    n = int(np.count_nonzero(mask))
    if n == 0:
        return float("nan"), 0
    return float(np.count_nonzero(larger[mask] > smaller[mask]) / n), n


def peak_window(t: np.ndarray, index_a: np.ndarray, index_b: np.ndarray, t_p: float) -> tuple[float, float]:
    """The perturbation-peak window [t_p, t_back) of two runs perturbed at ``t_p``: t_back is the first
    time by which both indices are back, for good, below :data:`PEAK_END_FRACTION` of their own peaks
    after ``t_p`` (inf when one of them never is)."""
    backs = []
    for idx in (index_a, index_b):
        t_peak, _ = peak(t, idx, t_p)
        backs.append(t_peak + time_below(t, idx, PEAK_END_FRACTION, t_p))
    return t_p, float(max(backs))


def larger_finding(fid: str, claim: str, source: str, t: np.ndarray, i_small: np.ndarray, i_large: np.ndarray,
                    window: tuple[float, float], names: tuple[str, str]) -> Finding:
    """Pointwise: holds when I of ``names[1]`` (``i_large``) exceeds I of ``names[0]`` (``i_small``) on at
    least :data:`SHARE_MIN` of the samples of ``window`` = [start, end) (end = inf: to the last sample)."""
    a, b = names
    lo, hi = window
    mask = (t >= lo) & (t < hi)
    share, n = share_larger(i_large, i_small, mask)
    measured: dict[str, Any] = {
        f"share_of_samples_I_{b}_above_{a}": share, "samples_compared": n,
        "window_start_s": float(lo), "window_end_s": float(min(hi, t[-1])),
        f"integral_I_{a}": float(np.trapezoid(i_small[mask], t[mask])) if n > 1 else 0.0,
        f"integral_I_{b}": float(np.trapezoid(i_large[mask], t[mask])) if n > 1 else 0.0,
    }
    return Finding(fid, claim, source, measured, bool(n > 0 and share >= SHARE_MIN),
                   f"share of the samples of the window where I_{b} > I_{a} >= {SHARE_MIN:g}",
                   {"min_share": SHARE_MIN})


def decay_finding(fid: str, claim: str, source: str, t: np.ndarray, i_fast: np.ndarray, i_slow: np.ndarray,
                   span: tuple[float, float], names: tuple[str, str]) -> Finding:
    """I decays faster with ``names[0]`` (``i_fast``) than with ``names[1]`` on ``span`` = [lo, hi].

    Judged on two measures, and holds only if both agree: the time from each index's peak on the span
    until it stays below :data:`PEAK_END_FRACTION` of that peak (shorter is faster), and the exponential
    rate fitted by :func:`vsform.core.metrics.decay_rate` over a window of the same length W after each
    index's own peak, W running from the later of the two peaks to ``hi`` (larger is faster). The
    half-lives (time to 50 % of the peak) are reported as information only.
    """
    a, b = names
    lo, hi = span
    (pa, _), (pb, _) = peak(t, i_fast, lo, hi), peak(t, i_slow, lo, hi)
    w = hi - max(pa, pb)
    rec_a = time_below(t, i_fast, PEAK_END_FRACTION, lo, hi)
    rec_b = time_below(t, i_slow, PEAK_END_FRACTION, lo, hi)
    rate_a = decay_rate(t, i_fast, (pa, pa + w))
    rate_b = decay_rate(t, i_slow, (pb, pb + w))
    measured: dict[str, Any] = {
        f"time_to_5pct_of_peak_{a}_s": rec_a, f"time_to_5pct_of_peak_{b}_s": rec_b,
        f"decay_rate_{a}_per_s": rate_a, f"decay_rate_{b}_per_s": rate_b,
        f"peak_time_{a}_s": pa, f"peak_time_{b}_s": pb, "decay_rate_window_s": w,
        f"half_life_{a}_s": time_below(t, i_fast, 0.5, lo, hi),
        f"half_life_{b}_s": time_below(t, i_slow, 0.5, lo, hi),
    }
    return Finding(fid, claim, source, measured, bool(rec_a < rec_b and rate_a > rate_b),
                   f"time_to_5pct_of_peak_{a} < time_to_5pct_of_peak_{b} and decay_rate_{a} > decay_rate_{b} "
                   f"(both must agree)", {"peak_fraction": PEAK_END_FRACTION})


def compare_finding(fid: str, label: str, conn: Result, disc: Result, source: str,
                    names: tuple[str, str] = ("connected", "disconnected"), *,
                    exclude_peak: bool = False, start_decay: bool = True) -> list[Finding]:
    """I larger with the disconnected graph (``disc``) at the start and after the perturbation, and
    decaying more slowly, after the perturbation and (``start_decay``) at the start.

    ``{fid}a``, ``{fid}b`` ("larger") are judged pointwise, as the paper words them: the share of the
    samples where I of ``disc`` exceeds I of ``conn`` must be at least :data:`SHARE_MIN` (80 %), on
    [0, t_p) for a and on [t_p, t_end] for b, t_p the perturbation time. With ``exclude_peak`` (Section 5:
    "the index is smaller except for the perturbation peak") b leaves out the perturbation-peak window
    of :func:`peak_window`, [t_p, t_back), and compares [t_back, t_end]. The integrals of I over the
    same samples are reported beside the share. ``{fid}c`` (after the perturbation, on [t_p, t_end]) and
    ``{fid}d`` (at the start, on [0, t_p)) "decays faster with ``conn``" are judged by
    :func:`decay_finding`: time to 5 % of the peak and fitted decay rate must agree.
    """
    t_p, _ = first_perturbation(conn)
    t = conn.t
    if disc.t.shape != t.shape or not np.allclose(disc.t, t):
        raise ValueError(f"{fid}: the two runs must share one output grid to be compared sample by sample")
    t_end = float(t[-1])
    ic, idd = formation_index(conn), formation_index(disc)
    a, b = names
    pct = f"{100 * SHARE_MIN:g} %"
    before = t_p - 1e-9
    if exclude_peak:
        _, t_back = peak_window(t, ic, idd, t_p)
        out = [
            larger_finding(f"{fid}a", f"{label}: apart from the perturbation peak, I is smaller with the {a} graph "
                            f"before the perturbation (in >= {pct} of the samples of [0, {t_p:g}) s)", source,
                            t, ic, idd, (0.0, t_p), names),
            larger_finding(f"{fid}b", f"{label}: apart from the perturbation peak, I is smaller with the {a} graph "
                            f"after it (in >= {pct} of the samples after the peak window [{t_p:g}, t_back), "
                            f"t_back: both indices below {100 * PEAK_END_FRACTION:g} % of their peaks)", source,
                            t, ic, idd, (t_back, np.inf), names),
        ]
    else:
        out = [
            larger_finding(f"{fid}a", f"{label}: I is larger with the {b} graph at the start "
                            f"(in >= {pct} of the samples of [0, {t_p:g}) s)", source, t, ic, idd, (0.0, t_p),
                            names),
            larger_finding(f"{fid}b", f"{label}: I is larger with the {b} graph after the perturbation "
                            f"(in >= {pct} of the samples of [{t_p:g}, {t_end:g}] s)", source, t, ic, idd,
                            (t_p, np.inf), names),
        ]
    both = "time to 5 % of the peak and fitted decay rate agree"
    out.append(decay_finding(f"{fid}c", f"{label}: after the perturbation I decays faster with the {a} graph "
                              f"({both})", source, t, ic, idd, (t_p, t_end), names))
    if start_decay:
        out.append(decay_finding(f"{fid}d", f"{label}: at the start (before the perturbation) I decays faster "
                                  f"with the {a} graph ({both})", source, t, ic, idd, (0.0, before), names))
    return out


BASELINES = ("kinematic-disconnected", "dynamic-disconnected", "experiment-uncoupled")
"""Cases also run without their perturbation, to measure that uncoupled robots do not react."""


def findings(results: dict[str, Result], baselines: dict[str, Result]) -> list[Finding]:
    """Evaluate every finding of equations.md on the six results (and the unperturbed baselines)."""
    kc, kd = results["kinematic-connected"], results["kinematic-disconnected"]
    dc, dd = results["dynamic-connected"], results["dynamic-disconnected"]
    ec, eu = results["experiment-coupled"], results["experiment-uncoupled"]
    out = [
        converge_finding("F1", "kinematic, connected", kc, "Figure 5(a)"),
        converge_finding("F2", "kinematic, disconnected", kd, "Figure 6(a)"),
        converge_finding("F3", "dynamic, connected", dc, "Figure 8(a)"),
        converge_finding("F4", "dynamic, disconnected", dd, "Figure 9(a)"),
        react_finding("F5", "kinematic, connected", kc, "Figure 5(b)", [1, 2], True),
        react_finding("F6", "kinematic, disconnected", kd, "Figure 6(b)", [2], False,
                      baselines["kinematic-disconnected"]),
        react_finding("F7", "dynamic, connected", dc, "Figure 8(b)", [1, 2], True),
        react_finding("F8", "dynamic, disconnected", dd, "Figure 9(b)", [2], False,
                      baselines["dynamic-disconnected"]),
    ]
    out += compare_finding("F9", "kinematic law", kc, kd, "Figure 7")
    out += compare_finding("F10", "dynamic law", dc, dd, "Figure 10")
    out += [
        converge_finding("F11", "experiment trajectory, coupled", ec, "Figure 12(b)"),
        converge_finding("F12", "experiment trajectory, uncoupled", eu, "Figure 12(a)"),
        react_finding("F13", "experiment trajectory, coupled", ec, "Figure 12(b)", [0, 2], True),
        react_finding("F14", "experiment trajectory, uncoupled", eu, "Figure 12(a)", [0, 2], False,
                      baselines["experiment-uncoupled"]),
    ]
    out += compare_finding("F15", "experiment trajectory", ec, eu, "Figure 13", ("coupled", "uncoupled"),
                           exclude_peak=True, start_decay=False)
    return out
