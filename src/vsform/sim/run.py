"""The one dispatcher behind :func:`vsform.simulate`: a scenario to the driver that runs it.

- ``safety`` without sampling: the sampled-data timeline at the filter's ``control_period``, on the
  ideal plant (:func:`vsform.sim.safety.continuous_as_sampled`);
- ``leader_follower`` without sampling: the baseline's continuous loop (:mod:`vsform.sim.baselines`);
- a ``sample_period``, robot profiles or a plant of its own: the sampled-data timeline
  (:mod:`vsform.sim.sampled`);
- a generated formation (``formation:``) of at least :data:`ENGINE_FROM` robots: the compiled fixed-step
  engine (:mod:`vsform.engine`: classical RK4, the law at every stage, step :func:`engine_step`), recorded
  in blocks of samples (:func:`record_in_blocks`); docs/large-formations.md;
- else the continuous closed loop of law (16)/(36), integrated adaptively (:mod:`vsform.sim.integrate`).

Why the rule: the adaptive path integrates one state of 3N numbers with LSODA, whose stiff phase forms
a dense 3N x 3N Jacobian (an exact one only up to 400 states, estimated by finite differences above):
10^4 robots need 7 GiB for it and 10^5 robots 720 GiB. The engine holds O(N + E) per step and runs about
10^7 robot-steps per second compiled.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from vsform.build import build_system
from vsform.config.scenario import Scenario
from vsform.core.closed_loop import System
from vsform.engine.ensemble import Ensemble, unsupported_features
from vsform.engine.fixed import EngineOptions, MemorySink, run_ensemble
from vsform.errors import ScenarioError
from vsform.record import record
from vsform.result import Result
from vsform.sim.baselines import simulate_leader_follower
from vsform.sim.budget import check_fits
from vsform.sim.integrate import SolverOptions, integrate
from vsform.sim.safety import continuous_as_sampled
from vsform.sim.sampled import realistic_loop_needed, simulate_realistic, simulate_sampled
from vsform.timebase import output_grid


def simulate(
    scenario: Scenario,
    *,
    options: SolverOptions | None = None,
    progress: Callable[[float, float], None] | None = None,
    timings: dict[str, float] | None = None,
) -> Result:
    """Simulate a scenario: the closed loop of all robots from t = 0 to ``scenario.duration``.

    Parameters
    ----------
    scenario : Scenario
        The scenario (see :mod:`vsform.config.scenario`).
    options : SolverOptions, optional
        Overrides ``scenario.integrator``.
    progress : callable(t, duration), optional
        Called as integration advances (at most about 100 times).
    timings : dict, optional
        Filled with the wall time of the run's stages [s] where the driver reports them (the engine:
        ``build``, ``engine``, ``record``); kept out of the result, whose content stays the same run to run.

    The driver is chosen by the rule of this module's docstring: a generated formation of at least
    :data:`ENGINE_FROM` robots runs on the fixed-step engine (unless ``options`` asks for solve_ivp).

    Returns
    -------
    Result
        Recorded on the grid ``0, output_step, ...``; a sample at a perturbation time is taken just
        after the jump.

    Raises
    ------
    SimulationError
        If the solver fails, the state becomes non-finite, or a desired speed vanishes (names the time
        and the robot).
    TooLargeError
        A ScenarioError, before anything runs, if the run cannot fit in the memory available
        (:func:`vsform.sim.budget.check_fits`: the numbers are in the message).
    """
    h = engine_step(scenario) if options is None else None
    check_fits(scenario, engine=h is not None)  # refuse, with the numbers, a run that cannot fit -- before the work
    if h is not None:  # a large generated formation: the fixed-step engine (see the module's docstring)
        return simulate_engine(scenario, h, progress=progress, timings=timings)
    if scenario.safety is not None and scenario.sample_period is None:
        # a QP in the loop makes it only piecewise smooth: the law and the filter at control instants
        return simulate_sampled(continuous_as_sampled(scenario), progress=progress)
    if scenario.leader_follower is not None and scenario.sample_period is None:
        return simulate_leader_follower(scenario, options=options, progress=progress)
    if realistic_loop_needed(scenario):  # sample_period / robot profiles / plant of its own
        return simulate_realistic(scenario, options=options, progress=progress)
    system = build_system(scenario)
    if options is None:
        ig = scenario.integrator
        options = SolverOptions(ig.method, ig.rtol, ig.atol, ig.max_step)
    grid = output_grid(scenario.duration, scenario.output_step)
    states, stats = integrate(system, grid, scenario.duration, options, progress)
    return record(system, grid, states, scenario.to_dict(), {"solver": stats, "options": options.__dict__})


ENGINE_FROM = 1000
"""Robots of a generated formation (``formation:``) from which :func:`simulate` runs it on the fixed-step
engine rather than with solve_ivp (the rule of this module's docstring)."""

ENGINE_STEP = 0.01
"""The largest RK4 step [s] the rule takes when ``integrator.max_step`` does not give one."""

RECORD_BLOCK_BYTES = 256 * 2**20
"""About the most memory :func:`record_in_blocks` lets the closed loop's evaluation of one block of samples
use (its temporaries: about :data:`EVALUATION_BYTES_PER_ROBOT_SAMPLE` per robot and sample)."""

EVALUATION_BYTES_PER_ROBOT_SAMPLE = 1200
"""What :meth:`vsform.core.closed_loop.System.evaluate` holds per robot and sample while it runs (measured at
10^5 robots: about 1 KiB, the recorded result's 120-152 bytes included)."""


@dataclass(frozen=True)
class EngineRoute:
    """How :func:`simulate` runs a scenario the rule sends to the fixed-step engine."""

    step: float
    """The RK4 step h [s]."""
    robots: int

    def describe(self) -> str:
        """One line for the console and the result's ``info``."""
        return (f"{self.robots} robots of a generated formation (>= {ENGINE_FROM}) run on the fixed-step engine "
                f"(vsform.engine: RK4, h = {self.step:g} s, the law at every stage; integrator.method, rtol and "
                "atol are not used; its first use after installing compiles it, about 2 minutes on 2 cores, "
                "then it is cached): docs/large-formations.md")


def engine_route(scenario: Scenario) -> EngineRoute | None:
    """The fixed-step engine's settings for a scenario the rule sends there (:func:`engine_step`), else None."""
    h = engine_step(scenario)
    return None if h is None else EngineRoute(h, scenario.n_robots)


def engine_step(scenario: Scenario) -> float | None:
    """The RK4 step [s] of a scenario that :func:`simulate` runs on the fixed-step engine; None for the others.

    The rule: a generated formation (``formation:``) of at least :data:`ENGINE_FROM` robots whose every
    other key the engine implements (:func:`vsform.engine.unsupported_features`: the continuous loop of
    (16)/(36) on (10)/(29), no sampling, network, safety, baselines or extension of your own). The step is
    ``integrator.max_step`` when given, else the largest step of at most :data:`ENGINE_STEP` that divides
    ``output_step`` and the duration (``output_step / k``, k = 1, 2, ...); the duration, the output step
    and every perturbation time must be multiples of it.

    Raises
    ------
    ScenarioError
        If the duration or the output step is not a multiple of the step (naming the fields and the rule).
    """
    if scenario.formation is None or scenario.n_robots < ENGINE_FROM:
        return None
    if [f for f in unsupported_features(scenario) if f[0] != "formation"]:
        return None  # keys the engine does not implement: the drivers above take it as before
    out, duration = float(scenario.output_step), float(scenario.duration)
    given = scenario.integrator.max_step
    if given is None:
        first = math.ceil(out / ENGINE_STEP - 1e-9)
        for k in range(first, 1000 * first + 1):  # the largest out / k <= ENGINE_STEP that divides the duration
            if _multiple(duration, out / k):
                return out / k
        h, how = out / first, f"the largest step <= {ENGINE_STEP:g} s dividing output_step"
    else:
        h, how = float(given), "integrator.max_step"
    for field, value in (("output_step", out), ("duration", duration)):
        if not _multiple(value, h):
            raise ScenarioError(
                f"{field}: a generated formation of {scenario.n_robots} robots (>= {ENGINE_FROM}) runs on the "
                f"fixed-step engine with the step h = {h:g} s ({how}); {field} = {value:g} s is not a multiple of "
                "it: give a duration and an output_step that are multiples of one step (set it as "
                "integrator.max_step) (docs/large-formations.md)")
    return h


def _multiple(value: float, step: float) -> bool:
    """Whether ``value`` is a whole number (at least 1) of ``step`` (as the engine's own test)."""
    n = round(value / step)
    return n >= 1 and abs(n * step - value) <= 1e-9 * max(1.0, value)


class _ProgressSink(MemorySink):
    """The engine's states in memory, the progress callback called as each block of samples arrives."""

    def __init__(self, t: np.ndarray, duration: float, progress: Callable[[float, float], None] | None) -> None:
        super().__init__()
        self.t, self.duration, self.progress = t, duration, progress

    def write(self, start: int, block: np.ndarray) -> None:
        super().write(start, block)
        if self.progress is not None and len(block):
            self.progress(float(self.t[min(start + len(block), self.t.size) - 1]), self.duration)


def simulate_engine(scenario: Scenario, step: float, progress: Callable[[float, float], None] | None = None,
                    timings: dict[str, float] | None = None) -> Result:
    """A scenario on the compiled fixed-step engine (RK4 with the law at every stage, step ``step``),
    recorded by :func:`record_in_blocks`; ``info["solver"]`` says which driver ran it and why. ``timings``:
    as for :func:`simulate`."""
    clock = time.perf_counter()
    times = timings if timings is not None else {}
    system = build_system(scenario)
    ens = Ensemble.from_systems([system], scenario.duration, scenario.output_step)
    grid = output_grid(scenario.duration, scenario.output_step)
    sink = _ProgressSink(grid, float(scenario.duration), progress)
    steps = max(1, round(float(scenario.duration) / step))
    times["build"] = time.perf_counter() - clock
    try:
        # chunks of about 1 % of the run (at most the engine's default): the progress advances with them
        out = run_ensemble(ens, EngineOptions(step=step, chunk_steps=max(16, min(2048, steps // 100))), sink)
    except ScenarioError as exc:  # a perturbation time off the steps: say where the step came from
        raise ScenarioError(f"{exc} ({EngineRoute(step, scenario.n_robots).describe()})") from None
    states, t = out.member(0), out.t
    info = {"solver": {"driver": "vsform.engine", "method": "RK4", **out.info,
                       "rule": EngineRoute(step, scenario.n_robots).describe()}}
    del ens, sink, out
    times["engine"] = time.perf_counter() - clock - times["build"]
    result = record_in_blocks(system, t, states, scenario.to_dict(), info)
    times["record"] = time.perf_counter() - clock - times["build"] - times["engine"]
    return result


_RECORDED = ("pose", "velocity", "desired", "desired_velocity", "error", "place", "force", "velocity_error")


def record_in_blocks(system: System, t: np.ndarray, states: np.ndarray, scenario: dict, info: dict,
                     block_bytes: int = RECORD_BLOCK_BYTES) -> Result:
    """:func:`vsform.record.record` over blocks of output samples, each block's closed-loop evaluation written
    into the result's arrays: the numbers of one call, in the memory of the result plus one block's
    evaluation (:data:`RECORD_BLOCK_BYTES`) instead of the whole run's."""
    n_t, n = states.shape[:2]
    per = max(1, block_bytes // max(1, n * EVALUATION_BYTES_PER_ROBOT_SAMPLE))
    if per >= n_t:
        return record(system, t, states, scenario, info)
    first = record(system, t[:per], states[:per], scenario, info)
    arrays: dict[str, np.ndarray | None] = {}
    for name in _RECORDED:
        a = getattr(first, name)
        if a is None:
            arrays[name] = None
            continue
        full = np.empty((n_t, *a.shape[1:]), dtype=a.dtype)
        full[:per] = a
        arrays[name] = full
    del first
    for a in range(per, n_t, per):
        b = min(n_t, a + per)
        part = record(system, t[a:b], states[a:b], scenario, info)
        for name in _RECORDED:
            target = arrays[name]
            if target is not None:
                target[a:b] = getattr(part, name)
        del part
    return Result(t=t, names=system.names, law=system.law, scenario=scenario, info=info,
                  **arrays)  # type: ignore[arg-type]
