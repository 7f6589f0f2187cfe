"""Fixed-step engine for speed and scale: RK4 of the closed loop of many robots and many runs.

* :class:`Ensemble` -- B scenarios of one structure (same N, law and graph edges) as arrays; a single
  scenario is an ensemble of one; :func:`large_formation` builds 10^4-10^5 robots from arrays.
* :func:`run_ensemble` -- classical RK4 with the law evaluated at every stage or held over a step
  (:class:`EngineOptions`), compiled with numba (extra ``[fast]``) or in numpy; decimated output in
  memory (:class:`MemorySink`) or streamed to a ``.npy`` file (:class:`NpySink`).
* :func:`run` -- one scenario to a :class:`~vsform.result.Result`, like :func:`vsform.sim.integrate.simulate`;
  :func:`run_many` -- many scenarios of one structure to a list of Results.
* :func:`unsupported_features` -- the keys of a scenario the engine does not implement (the sampled-data
  loop, sensing, actuation, robot profiles, other plants, networks, leader-follower); the engine refuses
  such a scenario with a ScenarioError naming it and the key (:func:`check_supported`) rather than
  simulate something else than :func:`vsform.sim.integrate.simulate` would. ``vsform sweep`` batches runs
  into ensembles by this rule (:mod:`vsform.sweep`, 'Engines').

The hot loop is fused: desired motion (12)-(13), errors (14), coupling sums over the CSR rows of
(18)-(20), the law (16) or (36) and the model (10) or (29), robot by robot, in one pass per stage.
"""

from __future__ import annotations

from collections.abc import Sequence

from vsform.config.scenario import Scenario
from vsform.engine._jit import HAVE_NUMBA
from vsform.engine.ensemble import (
    Ensemble,
    FormationSpec,
    Jump,
    check_supported,
    large_formation,
    unsupported_features,
)
from vsform.engine.fixed import EngineOptions, EngineOutput, MemorySink, NpySink, run_ensemble
from vsform.record import record
from vsform.result import Result


def run_many(scenarios: Sequence[Scenario], options: EngineOptions | None = None) -> list[Result]:
    """Simulate scenarios of one structure together (one ensemble) with the fixed-step engine.

    Returns one :class:`~vsform.result.Result` per scenario, recorded by
    :func:`vsform.sim.integrate.record` (the reference closed loop :meth:`vsform.core.closed_loop.System.evaluate`)
    along the engine's states.

    Raises
    ------
    ScenarioError
        If a scenario uses a key the engine does not implement (:func:`unsupported_features`), the
        scenarios do not share their structure, or the step does not divide their times.
    SimulationError
        If a member diverges or a desired speed vanishes.
    """

    opt = options or EngineOptions()
    ens = Ensemble.from_scenarios(scenarios)
    out = run_ensemble(ens, opt)
    assert ens.systems is not None
    return [
        record(system, out.t, out.member(b), sc.to_dict(), {"engine": out.info})
        for b, (system, sc) in enumerate(zip(ens.systems, scenarios, strict=True))
    ]


def run(scenario: Scenario, options: EngineOptions | None = None) -> Result:
    """One scenario with the fixed-step engine (see :func:`run_many`)."""
    return run_many([scenario], options)[0]


__all__ = [
    "HAVE_NUMBA",
    "EngineOptions",
    "EngineOutput",
    "Ensemble",
    "FormationSpec",
    "Jump",
    "MemorySink",
    "NpySink",
    "check_supported",
    "large_formation",
    "run",
    "run_ensemble",
    "run_many",
    "unsupported_features",
]
