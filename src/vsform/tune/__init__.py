"""Gain design: the best formation the theorems allow and the robots can drive (``vsform tune``).

A tuning file (YAML or TOML; every key in docs/tune.md; this one is examples/tune-triangle.yaml)::

    name: triangle-push
    base: ../scenarios/kinematic-connected.yaml    # a scenario file (relative to this file) or a mapping
    set: {duration: 260}                           # overrides of the base, for every case
    gains:                                         # the free gains, with bounds inside Theorem 3.1/3.2
      - {gain: c_x, bounds: [0.1, 20]}             # per robot: one free value each
      - {gain: c_theta, tie: all, bounds: [0.05, 5]}   # tied: one value for every robot
      - {gain: ct_x, bounds: [0.1, 40]}            # per edge (symmetric by construction)
      - {gain: ct_y, edges: [[2, 3]], bounds: [0.1, 60]}
    objective:
      terms:                                       # a weighted sum, minimised
        - {type: index_integral, window: [200, 260]}
        - {type: effort, signal: v, weight: 0.001, window: [200, 260]}
      aggregate: worst                             # over the cases: mean | worst
    cases:                                         # disturbance cases: overrides of the base
      push-1: {}
      push-3: {"perturbations[1].robot": 3}
    constraints:                                   # Theorem 3.1/3.2 is always hard; wheels: {profile: epuck}...
      min_distance: 2.0
    search: {sampler: cmaes, trials: 97, batch: 16, seed: 0}
    engine: {step: 0.01, output_step: 0.1}

How it works: :mod:`~vsform.tune.spec` reads the file against its base scenario (:func:`load_tuning`);
:mod:`~vsform.tune.objective` evaluates candidates in batches through the fixed-step engine -- one
ensemble for all candidates x cases -- after the Theorem-3.1/3.2 check, which a candidate must pass to be
simulated (:class:`Evaluator`); :mod:`~vsform.tune.search` runs optuna's sampler in ask-and-tell with a
journal on disk that makes a killed run resumable with the same trials (:func:`run_tuning`);
:mod:`~vsform.tune.outputs` writes the tuned scenario, the trials table, the figures and the report
(:func:`write_outputs`). :func:`tune` does all four. The optimiser is the optional extra ``[tune]``
(``pip install 'vsform[tune]'``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from vsform.tune.objective import Evaluator, Outcome, Signals, term_value, wheel_measure, with_gains
from vsform.tune.outputs import TuningOutputs, tuned_data, write_outputs
from vsform.tune.search import TrialRecord, TuneProgress, TuningRun, run_tuning
from vsform.tune.spec import Case, Parameter, Problem, load_tuning, tuning_from_dict


@dataclass(frozen=True)
class TuningResult:
    """A finished tuning: the search's record and the files written."""

    run: TuningRun
    outputs: TuningOutputs


def tune(
    path: str | Path,
    out: str | Path,
    *,
    trials: int | None = None,
    dask: str | None = None,
    workers: int | None = None,
    force: bool = False,
    report: bool = False,
    progress: Callable[[TuneProgress], None] | None = None,
) -> TuningResult:
    """Tune the gains of a tuning file into ``out`` (resuming what a journal there holds).

    Parameters are those of :func:`run_tuning` and :func:`write_outputs`.

    Raises
    ------
    ScenarioError
        For a tuning file that cannot be tuned (naming the file, the field, the rule and the value), or
        an ``out`` that holds another tuning's journal (without ``force``).
    """
    problem = load_tuning(path)
    run = run_tuning(problem, out, trials=trials, dask=dask, workers=workers, force=force, progress=progress)
    return TuningResult(run, write_outputs(run, out, report=report))


__all__ = [
    "Case",
    "Evaluator",
    "Outcome",
    "Parameter",
    "Problem",
    "Signals",
    "TrialRecord",
    "TuneProgress",
    "TuningOutputs",
    "TuningResult",
    "TuningRun",
    "load_tuning",
    "run_tuning",
    "term_value",
    "tune",
    "tuned_data",
    "tuning_from_dict",
    "wheel_measure",
    "with_gains",
    "write_outputs",
]
