"""The outcome of a run, and its exit status: honest about conditions, divergence and solver failures.

A run's outcome is one of

* ``ok`` (exit 0): it reached its duration, every condition of Theorem 3.1 / 3.2 holds, and no robot's
  position error ever exceeded the divergence bound;
* ``conditions_violated`` (exit 1): it ran to the end within the bound, but a condition of the theorem
  is violated, so nothing guarantees what was seen (it may converge on this run and not on the next);
* ``diverged`` (exit 1): a robot's position error exceeded the divergence bound, or a state is not finite;
* ``solver_failed`` (exit 1): the simulation stopped with an error (the solver gave up, a state became
  non-finite, the desired motion is singular); there is no result, only summary.json and scenario.yaml;
* ``incomplete`` (exit 1, ``vsform launch``): the deployment stopped before the duration.

The outputs are written in every case, and summary.json says which (``outcome``, ``complete``,
``exit_code``, ``problems``, ``divergence``).

**The divergence bound.** Let the *standing-still error* be the largest position error a robot would have
if it never moved from its start: S = max over robots i and times t of ||r_di(t) - r_i(0)||, plus the
lengths of every perturbation's displacement (each jump can add that much). Let D be the formation's size,
the largest over the run of the diagonal of the box that holds the places p_i(t). The scale of the run is
L = max(S, D) (1 m if both are 0), and the run *diverged* when some robot's position error
||(x_e, y_e)|| (14) exceeds :data:`DIVERGENCE_FACTOR` x L = 10 L at any output time. A law that does worse
than ten times not moving at all is not tracking; on every shipped scenario and example the largest error
is below a quarter of L, forty times below the bound, while an unstable run crosses it and keeps going
(``c_x = -1`` on a three-robot example: past the bound at t = 12 s, 2e16 m at t = 60 s). The bound is
meant to catch runs that blow up; a run that converges slowly, or to an offset, stays within it (its
errors are in summary.json).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from vsform.core.conditions import CheckReport
from vsform.errors import SimulationError
from vsform.result import Result, tracking_error_norm

DIVERGENCE_FACTOR = 10.0
"""A run diverged when a position error exceeds this many times the run's scale L (see the module)."""

OUTCOMES = ("ok", "conditions_violated", "diverged", "solver_failed", "incomplete")


@dataclass(frozen=True)
class Divergence:
    """The divergence bound of a run and how close its errors came to it."""

    standing_still_error_m: float
    formation_size_m: float
    scale_m: float
    bound_m: float
    max_position_error_m: float
    max_robot: int | None
    max_time_s: float | None
    exceeded: bool
    first_exceeded_s: float | None
    first_exceeded_robot: int | None
    finite: bool

    def to_dict(self) -> dict[str, Any]:
        return {"bound_m": self.bound_m, "factor": DIVERGENCE_FACTOR, "scale_m": self.scale_m,
                "standing_still_error_m": self.standing_still_error_m, "formation_size_m": self.formation_size_m,
                "max_position_error_m": self.max_position_error_m, "max_robot": self.max_robot,
                "max_time_s": self.max_time_s, "exceeded": self.exceeded,
                "first_exceeded_s": self.first_exceeded_s, "first_exceeded_robot": self.first_exceeded_robot,
                "finite": self.finite,
                "rule": "diverged when a position error ||(x_e, y_e)|| exceeds factor x scale_m; scale_m = "
                        "max(standing_still_error_m, formation_size_m)"}


def _finite_max(a: np.ndarray) -> float:
    a = a[np.isfinite(a)]
    return float(a.max()) if a.size else 0.0


def divergence_of(result: Result) -> Divergence:
    """The divergence bound of ``result`` (see the module) and its largest position error."""
    t = np.asarray(result.t, dtype=float)
    err = tracking_error_norm(result)  # (n_t, N)
    desired = np.asarray(result.desired, dtype=float)[..., :2]
    start = np.asarray(result.pose, dtype=float)[0, :, :2]
    still = _finite_max(np.linalg.norm(desired - start[None], axis=-1)) if t.size else 0.0
    jumps = 0.0
    for p in result.scenario.get("perturbations", []) or []:
        dx, dy = (p.get("displacement") or (0.0, 0.0))[:2]
        jumps += math.hypot(float(dx), float(dy))
    place = np.asarray(result.place, dtype=float)
    size = _finite_max(np.hypot(np.ptp(place[..., 0], axis=1), np.ptp(place[..., 1], axis=1))) if t.size else 0.0
    scale = max(still + jumps, size) or 1.0
    bound = DIVERGENCE_FACTOR * scale
    finite = bool(np.isfinite(result.pose).all() and np.isfinite(err).all())
    over = ~(err <= bound)  # a nan counts as over
    exceeded = bool(over.any())
    first_s = first_robot = None
    if exceeded:
        k, i = np.argwhere(over)[0]
        first_s, first_robot = float(t[k]), int(i) + 1
    max_err = max_robot = max_time = None
    if err.size:
        safe = np.where(np.isfinite(err), err, np.inf)
        k, i = np.unravel_index(int(np.argmax(safe)), err.shape)
        max_err, max_robot, max_time = float(err[k, i]), int(i) + 1, float(t[k])
    return Divergence(still + jumps, size, scale, bound, max_err if max_err is not None else 0.0, max_robot,
                      max_time, exceeded, first_s, first_robot, finite)


@dataclass(frozen=True)
class Outcome:
    """What became of a run: one of :data:`OUTCOMES`, whether it reached its duration, the exit status and
    the problems in words."""

    outcome: str
    complete: bool
    exit_code: int
    problems: tuple[str, ...] = ()
    divergence: Divergence | None = None
    failure: dict[str, Any] | None = None

    def summary_fields(self) -> dict[str, Any]:
        """The keys summary.json gains (first in the file)."""
        out: dict[str, Any] = {"outcome": self.outcome, "complete": self.complete, "exit_code": self.exit_code,
                               "problems": list(self.problems)}
        if self.divergence is not None:
            out["divergence"] = self.divergence.to_dict()
        if self.failure is not None:
            out["failure"] = self.failure
        return out


def violated_text(report: CheckReport) -> str:
    """The violated conditions of a check report, with their numbers, on one line."""
    return "; ".join(f"{c.name} ({c.detail})" for c in report.violated)


def diverged_text(d: Divergence) -> str:
    """Why a run counts as diverged, with the bound and how it is made."""
    how = (f"{DIVERGENCE_FACTOR:g} x {d.scale_m:.3g} m, the larger of the error a robot standing still at its "
           f"start would reach ({d.standing_still_error_m:.3g} m) and the formation's size "
           f"({d.formation_size_m:.3g} m)")
    if not d.finite:
        where = ("" if d.first_exceeded_s is None
                 else f" (robot {d.first_exceeded_robot}, t = {d.first_exceeded_s:g} s)")
        return f"a state is not finite{where}; divergence bound {d.bound_m:.3g} m = {how}"
    return (f"robot {d.first_exceeded_robot}'s position error exceeded {d.bound_m:.3g} m at "
            f"t = {d.first_exceeded_s:g} s and reached {d.max_position_error_m:.3g} m (robot {d.max_robot}, "
            f"t = {d.max_time_s:g} s); the bound is {how}")


def assess(result: Result, report: CheckReport, complete: bool = True) -> Outcome:
    """The outcome of a run that produced ``result``, given its check report."""
    d = divergence_of(result)
    problems = []
    if d.exceeded or not d.finite:
        problems.append(f"diverged: {diverged_text(d)}")
    if not report.ok:
        problems.append(f"Theorem {report.theorem} conditions violated: {violated_text(report)}")
    if not complete:
        problems.append(f"incomplete: the run stopped at t = {float(result.t[-1]):g} s")
    if d.exceeded or not d.finite:
        name = "diverged"
    elif not report.ok:
        name = "conditions_violated"
    elif not complete:
        name = "incomplete"
    else:
        name = "ok"
    return Outcome(name, complete, 0 if name == "ok" else 1, tuple(problems), d)


def failed(exc: SimulationError, report: CheckReport) -> Outcome:
    """The outcome of a run whose simulation raised ``exc``."""
    problems = [f"solver failed: {exc}"]
    if not report.ok:
        problems.append(f"Theorem {report.theorem} conditions violated: {violated_text(report)}")
    return Outcome("solver_failed", False, 1, tuple(problems),
                   failure={"message": str(exc), "time_s": exc.time, "robot": exc.robot})
