"""The one dispatcher behind :func:`vsform.simulate`: a scenario to the driver that runs it.

- ``safety`` without sampling: the sampled-data timeline at the filter's ``control_period``, on the
  ideal plant (:func:`vsform.sim.safety.continuous_as_sampled`);
- ``leader_follower`` without sampling: the baseline's continuous loop (:mod:`vsform.sim.baselines`);
- a ``sample_period``, robot profiles or a plant of its own: the sampled-data timeline
  (:mod:`vsform.sim.sampled`);
- else the continuous closed loop of law (16)/(36), integrated adaptively (:mod:`vsform.sim.integrate`).
"""

from __future__ import annotations

from collections.abc import Callable

from vsform.build import build_system
from vsform.config.scenario import Scenario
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
    check_fits(scenario)  # refuse, with the numbers, a run that cannot fit -- before the work, not after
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
