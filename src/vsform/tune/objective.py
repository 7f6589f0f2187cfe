"""A candidate's objective and constraints, evaluated in batches through the fixed-step engine.

:class:`Evaluator` holds a :class:`~vsform.tune.spec.Problem`'s cases as core systems. For a batch of
candidates (gain vectors) it

1. checks every candidate against the conditions of Theorem 3.1/3.2 (:func:`vsform.core.conditions.check_system`)
   and rejects, without simulating it, one that violates them;
2. simulates all admissible candidates x all cases as one :class:`vsform.engine.Ensemble` (a member that
   diverges is found by bisection and marked, the others are kept);
3. measures each member on the engine's output grid: the objective's terms (:mod:`vsform.core.metrics`
   on I(t) of Eq. (43), the errors (14), the inputs) and the constraints (wheel speeds through the robot
   profile, :mod:`vsform.sim.drive`; the distance between robots), then aggregates over the cases.

The members of an ensemble do not interact, so a candidate's numbers do not depend on the batch it was
evaluated in (tests/test_tune.py checks it against single runs).

The Theorem check is made on a probe grid of 64 times (a full check per candidate would cost more than
its simulation): a condition whose verdict for the base gains differs between the probe and the run's
output grid depends on time only -- the desired motion, which no gain changes -- and keeps its verdict on
the full grid; every other condition is taken from the candidate's probe check. So a candidate is
admitted exactly when :func:`vsform.sim.check.check` of its scenario would pass.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from vsform.config.tune import (
    DYNAMIC_GAINS,
    DecayRate,
    Effort,
    ErrorIntegral,
    IndexIntegral,
    IndexPeak,
    RecoveryTime,
    Wheels,
)
from vsform.core.closed_loop import System
from vsform.core.conditions import CheckReport, check_system
from vsform.core.formation import DesiredMotion
from vsform.core.graph import Graph
from vsform.core.law import DynamicGains, GainMatrices, TrackingGains
from vsform.core.metrics import (
    closest_pair_of,
    decay_rate,
    formation_index_of,
    integral,
    peak,
    recovery_time,
    window_mean,
)
from vsform.engine import Ensemble, run_ensemble
from vsform.errors import ScenarioError, SimulationError
from vsform.result import Result
from vsform.sim.drive import saturate, wheel_speeds, wheel_torques
from vsform.timebase import output_grid
from vsform.tune.spec import Parameter, Problem, gain_array

PROBE_SAMPLES = 64
"""Times of the per-candidate Theorem check (see the module's notes)."""
GAINS = ("c_x", "c_y", "c_theta", "ct_x", "ct_y", "ct_theta", *DYNAMIC_GAINS)


# ---------------------------------------------------------------------------------------------- signals
@dataclass(frozen=True)
class Signals:
    """What the terms and constraints read of one run, on its output grid (time-first arrays).

    Attributes
    ----------
    t : (n_t,) [s]
    position : (n_t, N, 2) robot positions [m]; place : (n_t, N, 2) the places p_i(t) [m]
    error : (n_t, N, 3) (xe, ye, thetae), Eq. (14)
    velocity : (n_t, N, 2) (v, omega); desired_velocity : (n_t, N, 2) (v_d, omega_d), Eq. (13)
    force : (n_t, N, 2) (F, tau) of Eq. (36), or None (kinematic law)
    index : (n_t,) I(t), Eq. (43)
    """

    t: np.ndarray
    position: np.ndarray
    place: np.ndarray
    error: np.ndarray
    velocity: np.ndarray
    desired_velocity: np.ndarray
    force: np.ndarray | None
    index: np.ndarray

    @classmethod
    def of_arrays(cls, t: np.ndarray, position: np.ndarray, place: np.ndarray, error: np.ndarray,
                  velocity: np.ndarray, desired_velocity: np.ndarray, force: np.ndarray | None) -> Signals:
        return cls(t, position, place, error, velocity, desired_velocity, force, formation_index_of(position, place))

    @classmethod
    def of_result(cls, result: Result) -> Signals:
        """The signals of a recorded run (any driver)."""
        return cls.of_arrays(result.t, result.pose[..., :2], result.place, result.error, result.velocity,
                             result.desired_velocity, result.force)

    @classmethod
    def of_states(cls, system: System, t: np.ndarray, states: np.ndarray, desired: DesiredMotion) -> Signals:
        """The signals of engine states (n_t, N, K), with the desired motion on ``t`` computed once per case."""
        ev = system.evaluate(t, states, desired=desired)
        force = np.stack([ev.force, ev.torque], axis=-1) if ev.force is not None else None  # type: ignore[list-item]
        return cls.of_arrays(t, states[..., :2], np.asarray(desired.place), ev.error, np.stack([ev.v, ev.omega], -1),
                             np.stack([desired.v, desired.omega], -1), force)


# ------------------------------------------------------------------------------------------------ terms
def _span(t: np.ndarray, window: tuple[float, float] | None) -> tuple[float, float | None]:
    return (float(t[0]), None) if window is None else (float(window[0]), float(window[1]))


def term_value(term: Any, s: Signals, after: float | None) -> float:
    """The value of one objective term (:mod:`vsform.config.tune`) on a run's signals.

    ``after`` is the term's start for ``index_peak`` and ``recovery_time`` (resolved: the case's first
    perturbation when the file gives none).
    """
    t = s.t
    if isinstance(term, IndexIntegral):
        return integral(t, s.index, *_span(t, term.window))
    if isinstance(term, IndexPeak):
        return peak(t, s.index, float(after))[1]  # type: ignore[arg-type]
    if isinstance(term, RecoveryTime):
        a = float(after)  # type: ignore[arg-type]
        level = window_mean(t, s.index, a - term.baseline_window, a) if term.baseline_window > 0 else 0.0
        level = 0.0 if not math.isfinite(level) else level
        index = s.index
        if term.relative_to == "jump":  # capped at its value at `after`, its peak is that value
            index = np.minimum(index, index[int(np.argmax(t >= a))])
        rt = recovery_time(t, index, a, level, term.fraction)
        if math.isinf(rt):  # not recovered by the end: graded by what is left (see RecoveryTime)
            excess = index[t >= a] - level
            return float((t[-1] - a) * (1.0 + excess[-1] / excess.max()))
        return rt
    if isinstance(term, DecayRate):
        if term.signal == "index":
            rates = [decay_rate(t, s.index, term.window)]
        else:
            per = np.linalg.norm(s.error[..., :2], axis=-1) if term.signal == "position_error" \
                else np.abs(s.error[..., 2])
            rates = [decay_rate(t, per[:, i], term.window) for i in range(per.shape[1])]
        finite = [r for r in rates if math.isfinite(r)]
        return -min(finite) if finite else 0.0  # no error left to decay: nothing slows the formation
    if isinstance(term, Effort):
        if term.signal in ("v", "omega"):
            k = 0 if term.signal == "v" else 1
            u = s.velocity[..., k] - (s.desired_velocity[..., k] if term.subtract_desired else 0.0)
        else:
            if s.force is None:
                raise ScenarioError(f"effort: {term.signal} is an input of the dynamic law (36); this run is kinematic")
            u = s.force[..., 0 if term.signal == "force" else 1]
        return integral(t, np.sum(u**2, axis=1), *_span(t, term.window))
    if isinstance(term, ErrorIntegral):
        e = s.error
        sq = {"position": e[..., 0] ** 2 + e[..., 1] ** 2, "x": e[..., 0] ** 2, "y": e[..., 1] ** 2,
              "heading": e[..., 2] ** 2}[term.component]
        return integral(t, np.sum(sq, axis=1), *_span(t, term.window))
    raise TypeError(f"unknown term {term!r}")


# ------------------------------------------------------------------------------------------- constraints
@dataclass(frozen=True)
class WheelMeasure:
    """How the wheels fare on a run: the share of samples (in the window) at which some wheel of some robot
    would exceed its limit, and the largest wheel speed (torque) relative to its limit."""

    saturated_share: float
    peak_ratio: float


def wheel_measure(s: Signals, wheels: Wheels) -> WheelMeasure:
    """Wheel speeds (and, for the dynamic law, torques) of the robot profile for a run's (v, omega) and
    (F, tau) (:mod:`vsform.sim.drive`); saturated where :func:`vsform.sim.drive.saturate` says a limit binds."""
    prof = wheels.profile
    n = s.position.shape[1]
    r, L = np.full(n, prof.wheel_radius), np.full(n, prof.axle_length)
    m = np.ones(s.t.size, dtype=bool) if wheels.window is None else \
        (s.t >= wheels.window[0]) & (s.t <= wheels.window[1])
    sat = np.zeros((int(m.sum()), n), dtype=bool)
    ratio = 0.0
    pairs = [(wheel_speeds(s.velocity[m, :, 0], s.velocity[m, :, 1], r, L), prof.max_wheel_speed)]
    if s.force is not None:
        pairs.append((wheel_torques(s.force[m, :, 0], s.force[m, :, 1], r, L), prof.max_wheel_torque))
    for (right, left), limit in pairs:
        if limit is None:
            continue
        sat |= saturate(right, left, np.full(n, limit), "clip")[2]
        ratio = max(ratio, float(np.maximum(np.abs(right), np.abs(left)).max()) / limit)
    share = float(sat.any(axis=1).mean()) if sat.shape[0] else 0.0
    return WheelMeasure(share, ratio)


def min_distance(s: Signals) -> float:
    """The smallest distance between two robots over the run [m] (inf for one robot)."""
    if s.position.shape[1] < 2:
        return math.inf
    distance, _ = closest_pair_of(s.position[..., :2])  # the same numbers, in bounded memory (core.metrics)
    return float(distance.min())


# ------------------------------------------------------------------------------------------------ outcome
@dataclass(frozen=True)
class Outcome:
    """What the evaluation of one candidate gave.

    Attributes
    ----------
    state : 'complete'; 'rejected' (violates Theorem 3.1/3.2, not simulated); 'diverged' (the engine's state
        became non-finite)
    objective : the aggregated objective (nan unless complete)
    cases : the objective of each case; terms : each term's value, aggregated as the objective (the mean
        over the cases, or the worst case's)
    saturated_share, peak_wheel_ratio : the worst case's (nan without a wheels constraint)
    min_distance : the smallest over the cases [m]
    feasible : every constraint holds in every case; violation : how far it is from that (0 when feasible)
    message : why a candidate was rejected or diverged
    """

    state: str
    objective: float = math.nan
    cases: tuple[float, ...] = ()
    terms: tuple[float, ...] = ()
    saturated_share: float = math.nan
    peak_wheel_ratio: float = math.nan
    min_distance: float = math.nan
    feasible: bool = False
    violation: float = math.nan
    message: str = ""

    def to_dict(self) -> dict[str, Any]:
        def num(x: float) -> float | str:
            return x if math.isfinite(x) else str(x)  # JSON has no nan/inf

        return {"state": self.state, "objective": num(self.objective), "cases": [num(x) for x in self.cases],
                "terms": [num(x) for x in self.terms], "saturated_share": num(self.saturated_share),
                "peak_wheel_ratio": num(self.peak_wheel_ratio), "min_distance": num(self.min_distance),
                "feasible": self.feasible, "violation": num(self.violation), "message": self.message}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Outcome:
        f = float
        return cls(d["state"], f(d["objective"]), tuple(f(x) for x in d["cases"]), tuple(f(x) for x in d["terms"]),
                   f(d["saturated_share"]), f(d["peak_wheel_ratio"]), f(d["min_distance"]), bool(d["feasible"]),
                   f(d["violation"]), str(d.get("message", "")))


# ---------------------------------------------------------------------------------------------- evaluator
def with_gains(system: System, parameters: Sequence[Parameter], values: np.ndarray) -> System:
    """``system`` with the gains of a candidate: each parameter's value on its robots (edges); the matrices
    (18)-(20) rebuilt. One value per undirected edge keeps C^x, C^y, C^theta symmetric."""
    arrays = {g: gain_array(system, g).copy() for g in GAINS}
    for p, v in zip(parameters, values, strict=True):
        arrays[p.gain][list(p.targets)] = float(v)
    gains = TrackingGains(arrays["c_x"], arrays["c_y"], arrays["c_theta"])
    graph = Graph(system.graph.n_robots, system.graph.edges, arrays["ct_x"], arrays["ct_y"], arrays["ct_theta"])
    dyn = DynamicGains(arrays["c_vx"], arrays["c_vv"], arrays["c_omega"])
    return dataclasses.replace(system, gains=gains, dynamic_gains=dyn, graph=graph,
                               matrices=GainMatrices.build(gains, graph))


@dataclass
class _CaseModel:
    system: System
    t: np.ndarray
    desired: DesiredMotion
    full: CheckReport  # the base gains on the run's output grid (what `vsform check` evaluates)
    use_full: tuple[bool, ...]  # conditions that depend on time only (see the module's notes)
    probe: np.ndarray


class Evaluator:
    """Evaluates candidates of a :class:`~vsform.tune.spec.Problem` in batches (see the module's notes)."""

    def __init__(self, problem: Problem) -> None:
        self.problem = problem
        self.options = problem.options
        self.models: list[_CaseModel] = []
        sc0 = problem.cases[0].scenario
        self.duration = float(sc0.duration)
        self.output_step = float(problem.options.output_step or sc0.output_step)
        for case, system in zip(problem.cases, problem.systems, strict=True):
            sc = case.scenario
            t = output_grid(sc.duration, self.output_step)
            probe = np.linspace(0.0, float(sc.duration), PROBE_SAMPLES)
            try:
                desired = system.formation.desired(t)
            except SimulationError as exc:
                raise ScenarioError(f"{problem.source}: {self._label(case.name)}: {exc}") from None
            full = check_system(system, output_grid(sc.duration, sc.output_step))
            base_probe = check_system(system, probe)
            use_full = tuple(a.holds != b.holds for a, b in zip(full.conditions, base_probe.conditions, strict=True))
            self.models.append(_CaseModel(system, t, desired, full, use_full, probe))
        self.terms = tuple(problem.tuning.objective.terms)
        start = problem.start()
        bad = self.violations(start)
        if bad:
            raise ScenarioError(
                f"{problem.source}: no gains within the bounds can satisfy Theorem "
                f"{'3.2' if problem.law == 'dynamic' else '3.1'}: the first candidate (the base gains clipped into "
                f"the bounds) violates {'; '.join(bad)}")

    @staticmethod
    def _label(name: str) -> str:
        return f"cases.{name}" if name else "base"

    # ----------------------------------------------------------------------------------------- checks
    def systems(self, values: np.ndarray) -> list[System]:
        """The candidate's closed loop in every case."""
        return [with_gains(m.system, self.problem.parameters, values) for m in self.models]

    def violations(self, values: np.ndarray) -> list[str]:
        """The conditions of Theorem 3.1/3.2 a candidate violates, in any case (empty: admissible)."""
        out: list[str] = []
        for case, m, system in zip(self.problem.cases, self.models, self.systems(values), strict=True):
            rep = check_system(system, m.probe)
            for k, c in enumerate(rep.conditions):
                holds = m.full.conditions[k].holds if m.use_full[k] else c.holds
                if not holds and not c.informational:
                    detail = m.full.conditions[k].detail if m.use_full[k] else c.detail
                    text = f"{c.name} ({detail})"
                    if len(self.models) > 1:
                        text = f"{self._label(case.name)}: {text}"
                    out.append(text)
        return out

    # ------------------------------------------------------------------------------------- simulation
    def _run(self, systems: list[System]) -> list[np.ndarray | SimulationError]:
        """States (n_t, N, K) of each system, or the error of a member that failed (found by bisection)."""
        try:
            with warnings.catch_warnings(), np.errstate(all="ignore"):
                # a diverging member is reported by the engine as a SimulationError, not as numpy noise
                warnings.simplefilter("ignore", RuntimeWarning)
                ens = Ensemble.from_systems(systems, self.duration, self.output_step)
                out = run_ensemble(ens, self.options)
        except SimulationError as exc:
            if len(systems) == 1:
                return [exc]
            mid = len(systems) // 2
            return self._run(systems[:mid]) + self._run(systems[mid:])
        return [np.asarray(out.state[:, b]) for b in range(len(systems))]

    def _measure(self, case_states: Sequence[np.ndarray | SimulationError], systems: Sequence[System]) -> Outcome:
        """Aggregate one candidate's runs (one per case) into an :class:`Outcome`."""
        tuning = self.problem.tuning
        per_case: list[float] = []
        per_terms: list[list[float]] = []
        shares, ratios, dists = [], [], []
        for case, m, system, states in zip(self.problem.cases, self.models, systems, case_states, strict=True):
            if isinstance(states, SimulationError):
                who = f"{self._label(case.name)}: " if len(self.models) > 1 else ""
                return Outcome("diverged", message=f"{who}{states}")
            s = Signals.of_states(system, m.t, states, m.desired)
            values = [term_value(term, s, self.problem.after_of(case, term.after) if hasattr(term, "after") else None)
                      for term in self.terms]
            if not all(math.isfinite(v) for v in values):
                return Outcome("diverged", message=f"{self._label(case.name)}: a term is not finite: {values}")
            per_terms.append(values)
            per_case.append(float(sum(term.weight * v for term, v in zip(self.terms, values, strict=True))))
            if tuning.constraints.wheels is not None:
                w = wheel_measure(s, tuning.constraints.wheels)
                shares.append(w.saturated_share)
                ratios.append(w.peak_ratio)
            dists.append(min_distance(s))
        if tuning.objective.aggregate == "worst":
            k = int(np.argmax(per_case))
            objective, terms = per_case[k], per_terms[k]
        else:
            objective = float(np.mean(per_case))
            terms = [float(x) for x in np.mean(np.array(per_terms), axis=0)]
        share = max(shares) if shares else math.nan
        ratio = max(ratios) if ratios else math.nan
        dist = min(dists)
        violation = 0.0
        wheels = tuning.constraints.wheels
        if wheels is not None and share > wheels.max_saturated_share + 1e-12:
            violation += (share - wheels.max_saturated_share) + max(0.0, ratio - 1.0)
        need = tuning.constraints.min_distance
        if need is not None and dist < need:
            violation += (need - dist) / need
        return Outcome("complete", objective, tuple(per_case), tuple(terms), share, ratio, dist, violation == 0.0,
                       violation)

    def evaluate_systems(self, candidates: Sequence[Sequence[System]]) -> list[Outcome]:
        """Simulate candidates given as their systems (one per case), all in one ensemble."""
        flat = [s for systems in candidates for s in systems]
        if not flat:
            return []
        states = self._run(flat)
        n = len(self.models)
        return [self._measure(states[k * n:(k + 1) * n], candidates[k]) for k in range(len(candidates))]

    def evaluate(self, batch: np.ndarray | Sequence[np.ndarray]) -> list[Outcome]:
        """Evaluate a batch of candidates (rows: gain vectors in the order of ``problem.parameters``)."""
        rows = [np.asarray(v, dtype=float) for v in batch]
        out: list[Outcome | None] = [None] * len(rows)
        admitted: list[int] = []
        for k, values in enumerate(rows):
            bad = self.violations(values)
            if bad:
                out[k] = Outcome("rejected", message="violates " + "; ".join(bad))
            else:
                admitted.append(k)
        done = self.evaluate_systems([self.systems(rows[k]) for k in admitted])
        for k, o in zip(admitted, done, strict=True):
            out[k] = o
        return [o for o in out if o is not None]

    def baseline(self) -> Outcome:
        """The base scenario's own gains (rejected, not simulated, if they violate the theorem)."""
        bad = [f"{c.name} ({c.detail})" for m in self.models for c in m.full.violated]
        if bad:
            return Outcome("rejected", message="violates " + "; ".join(bad))
        return self.evaluate_systems([[m.system for m in self.models]])[0]

    def base_signals(self, values: np.ndarray | None) -> list[Signals]:
        """The signals of every case for the base gains (``values`` None) or a candidate (for figures)."""
        systems = [m.system for m in self.models] if values is None else self.systems(values)
        states = self._run(systems)
        out = []
        for m, system, st in zip(self.models, systems, states, strict=True):
            if isinstance(st, SimulationError):
                raise st
            out.append(Signals.of_states(system, m.t, st, m.desired))
        return out


def evaluate_chunk(evaluator: Evaluator, rows: np.ndarray) -> list[Outcome]:
    """:meth:`Evaluator.evaluate` as a plain function (what a Dask worker runs on its share of a batch)."""
    return evaluator.evaluate(rows)
