"""Parameter studies: a base scenario, a grid and/or random samples of overrides, repeats, one row per run.

A sweep file (YAML or TOML)::

    name: robustness
    base: ../../scenarios/kinematic-connected.yaml   # a scenario file (relative to this file) or a mapping
    set: {duration: 30, sample_period: 0.01}          # overrides of every run
    cases:                                            # named alternatives, crossed with the grid
      coupled: {}
      tracking_only: {tracking_only: true}
      leader_follower: {leader_follower: {offset: 0.5}}
    grid:                                             # the Cartesian product of these values
      network.delay: [0, 0.05, 0.1]
      network.loss: [0, 0.2]
    samples:                                          # random samples, crossed with the grid
      n: 4
      keys: {network.jitter: {uniform: [0, 0.05]}}
    repeats: 3                                        # each point under 3 derived seeds
    seed: 7
    metrics: {after: 5, recovery_fraction: 0.05}
    engine: {kind: auto, step: 0.005}                 # optional: batch what the fixed-step engine supports

The table's parameter columns are ``case`` and the grid's and samples' keys, its metric columns
:data:`METRICS` (:func:`table_roles`; the sweep report reads them from ``sweep.json``). Grid values and
``choice`` values that YAML 1.1 leaves as text but are numbers (``1.0e5``) are read as numbers
(:func:`coerce_number`). ``metrics.after`` must lie within every run's duration (checked before any run).

Keys are the scenario's key paths, exactly as ``vsform run --set`` takes them
(:func:`vsform.config.scenario.apply_overrides`: ``robots[2].gains.c_x``, ``graph.edges[1].ct_x``...).

Seeds: the seed of repeat r (numbered from 1, as in the table) = ``SeedSequence(seed, spawn_key=(SEED_STREAM,
r - 1))``'s first word (:func:`derived_seed`), the same for every
point of the grid (common random numbers: two points differ by their parameters, not by their draws);
random samples come from ``SeedSequence(seed, spawn_key=(SAMPLE_STREAM,))``.

Output directory::

    sweep.json        the sweep as resolved (its fingerprint guards a restart against a changed sweep)
    runs/<id>.json    one per finished run: its row, its overrides and seed, the run's info, wall time
    table.csv         one row per finished run, in plan order (floats with round-trip precision); ``run``
                      and ``repeat`` numbered from 1 (the run files keep 0-based plan positions)
    table.parquet     the same table (pyarrow, optional extra ``[sweep]``)

Each run's file is written atomically the moment the run (or the batch it is in) ends, so an
interrupted sweep, restarted with the same command, skips the runs already done and loses nothing; the
table is rebuilt from the run files, so it is the same as an uninterrupted sweep's. Runs go to a local
process pool by default, ``dask=ADDRESS`` to a dask.distributed scheduler, ``dask="local"`` to a
LocalCluster on 127.0.0.1 (optional extra ``[cluster]``); the unit of work sent is a batch.

Engines (the ``engine`` key, :class:`EngineSpec`): which simulator runs each run.

- ``adaptive``: every run by :func:`vsform.sim.integrate.simulate` (the scenario's own ``integrator``), one
  run per unit of work. Never batched.
- ``ensemble``: every run by the fixed-step engine :mod:`vsform.engine` (RK4 of step ``engine.step``),
  runs of one structure -- the same number of robots, law, graph edges, duration and output step --
  advanced together in batches (:class:`vsform.engine.Ensemble`). Refused (ScenarioError naming the run
  and the key) if a run uses a key the engine does not implement
  (:func:`vsform.engine.ensemble.unsupported_features`: ``sample_period``, ``network``,
  ``leader_follower``...) or a time that is not a multiple of the step.
- ``auto`` (the default): without ``engine.step`` exactly ``adaptive``. With a step, every run whose
  scenario the engine implements goes to the engine, batched with the runs of its structure, and every
  other run to ``simulate``. The choice is made per run from its own scenario only (never from which
  other runs the sweep holds), so a run's row does not depend on the rest of the plan.

The fixed-step results differ from the adaptive ones by the integration error of RK4 at that step
(order 4; see docs/performance.md), which is why a sweep switches to it only when a step is given. With
a step (and kind auto or ensemble), the table has an ``engine`` column (``fixed`` or ``adaptive``) saying
which simulator made each row. A batch's runs equal the same runs done one by one through
:func:`vsform.engine.run` exactly (the members of an ensemble do not interact), and their rows come from
the same :func:`run_metrics`.
"""

from __future__ import annotations

import csv
import hashlib
import io
import itertools
import json
import math
import os
import re
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from vsform.errors import ScenarioError, SimulationError
from vsform.result import atomic_path

SEED_STREAM = 0x73656564
"""Spawn key of the repeats' seeds ('seed')."""
SAMPLE_STREAM = 0x73616D70
"""Spawn key of the random samples ('samp')."""

METRICS = (
    "I_pre", "I_peak", "t_peak", "I_integral", "recovery_time", "I_final", "e_peak", "e_final",
    "net_loss_rate", "net_coupling_in_use", "net_mean_age", "net_fallback",
)
"""Metric columns of the table (see :func:`run_metrics`)."""


_FLOAT_TEXT = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")


def coerce_number(value: Any) -> Any:
    """A text that is a finite number written with a point or an exponent (``1.0e5``, ``1e-3``, ``.5``) as
    that float; anything else unchanged.

    YAML 1.1 (PyYAML) reads ``1.0e5`` and ``1e5`` as text (its floats need a point and a signed
    exponent); the scenario's validators accept such text for a number, but a sweep's grid values are
    also the table's columns, which should be numbers. Whole numbers in quotes (``"3"``: a robot's name?)
    stay text.
    """
    if isinstance(value, str):
        text = value.strip()
        if _FLOAT_TEXT.fullmatch(text) and ("." in text or "e" in text.lower()):
            number = float(text)
            if math.isfinite(number):
                return number
    return value


class _Spec(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True)


class Distribution(_Spec):
    """One random choice: exactly one of the keys."""

    uniform: tuple[float, float] | None = Field(None, description="uniform on [a, b)")
    loguniform: tuple[float, float] | None = Field(None, description="log-uniform on [a, b), 0 < a < b")
    normal: tuple[float, float] | None = Field(None, description="normal (mean, standard deviation)")
    integers: tuple[int, int] | None = Field(None, description="whole numbers a..b, both included")
    choice: list[Any] | None = Field(None, min_length=1, description="one of these values, equally likely")

    @field_validator("choice", mode="after")
    @classmethod
    def _numbers(cls, v: list[Any] | None) -> list[Any] | None:
        return None if v is None else [coerce_number(x) for x in v]

    @model_validator(mode="after")
    def _exactly_one(self) -> Distribution:
        given = [k for k in type(self).model_fields if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError(f"expected exactly one of uniform, loguniform, normal, integers, choice; got "
                             f"{', '.join(given) or 'none'}")
        if self.loguniform is not None and not (0 < self.loguniform[0] < self.loguniform[1]):
            raise ValueError(f"loguniform: expected 0 < a < b; got {list(self.loguniform)}")
        for key in ("uniform", "integers"):
            v = getattr(self, key)
            if v is not None and v[1] < v[0]:
                raise ValueError(f"{key}: expected a <= b; got {list(v)}")
        return self

    def draw(self, rng: np.random.Generator) -> Any:
        if self.uniform is not None:
            return float(rng.uniform(*self.uniform))
        if self.loguniform is not None:
            return float(math.exp(rng.uniform(math.log(self.loguniform[0]), math.log(self.loguniform[1]))))
        if self.normal is not None:
            return float(rng.normal(*self.normal))
        if self.integers is not None:
            return int(rng.integers(self.integers[0], self.integers[1], endpoint=True))
        assert self.choice is not None
        return self.choice[int(rng.integers(len(self.choice)))]


class Samples(_Spec):
    """``n`` random points; each key drawn from its distribution, in the order given."""

    n: int = Field(ge=1, description="number of random points")
    keys: dict[str, Distribution] = Field(min_length=1, description="scenario key path -> distribution")


class MetricOptions(_Spec):
    """How the response to a perturbation is measured."""

    after: float | None = Field(None, ge=0, description="start of the response [s] (default: the first "
                                "perturbation's time, else 0)")
    recovery_fraction: float = Field(0.05, gt=0, lt=1, description="recovered once I - I_pre stays below this "
                                     "fraction of its peak")
    baseline_window: float = Field(1.0, ge=0, description="I_pre is the mean of I over this long before 'after' [s]")


DEFAULT_BATCH = 256
"""Most runs per batch when ``engine.batch`` is not given (bounds what an interruption loses)."""
BATCH_BYTES = 256 * 2**20
"""Most bytes of output (states and the Results recorded from them) held for one batch."""
SHIP_BYTES = 64 * 2**20
"""Most bytes of scenarios (as JSON) the planner keeps to ship to the workers; past it, workers build the
remaining runs' scenarios from their overrides (the same scenarios, validated twice)."""


class EngineSpec(_Spec):
    """Which simulator runs the sweep's runs: the rule is in :mod:`vsform.sweep` ('Engines')."""

    kind: Literal["auto", "adaptive", "ensemble"] = Field(
        "auto", description="auto: the fixed-step engine for the runs it implements when a step is given, else "
        "simulate; adaptive: simulate for every run; ensemble: the fixed-step engine for every run (an error if "
        "one does not fit)")
    step: float | None = Field(None, gt=0, description="RK4 step of the fixed-step engine [s]; the duration, output "
                               "step and perturbation times must be multiples of it. null: no fixed-step runs")
    law_evaluation: Literal["stage", "hold"] = Field(
        "stage", description="stage: the law at every RK4 stage (the continuous loop); hold: once per step")
    backend: Literal["auto", "numpy", "numba"] = Field("auto", description="auto: numba when installed, else numpy")
    batch: int | None = Field(None, ge=1, description=f"most runs per batch (default {DEFAULT_BATCH}, fewer when "
                              "their output is large, and split so that every worker gets one)")

    @model_validator(mode="after")
    def _step_for_ensembles(self) -> EngineSpec:
        if self.kind == "ensemble" and self.step is None:
            raise ValueError("step: required with kind: ensemble (the fixed-step engine's RK4 step [s]); got none")
        return self

    @property
    def fixed(self) -> bool:
        """Whether any run may go to the fixed-step engine."""
        return self.kind != "adaptive" and self.step is not None

    def options(self) -> Any:
        """The :class:`vsform.engine.EngineOptions` of the fixed-step runs."""
        from vsform.engine import EngineOptions

        assert self.step is not None
        return EngineOptions(step=float(self.step), law_evaluation=self.law_evaluation, backend=self.backend)


class Sweep(_Spec):
    """A parameter study (see :mod:`vsform.sweep`)."""

    name: str = Field("sweep", description="name of the study")
    description: str = Field("", description="free text")
    base: str | dict[str, Any] = Field(description="the base scenario: a file (relative to the sweep file) or "
                                       "a mapping")
    set: dict[str, Any] = Field({}, description="overrides applied to every run, key path -> value")
    cases: dict[str, dict[str, Any]] = Field({}, description="named sets of overrides, crossed with the grid")
    grid: dict[str, list[Any]] = Field({}, description="key path -> values; all combinations are run")
    samples: Samples | None = Field(None, description="random points, crossed with the grid")
    repeats: int = Field(1, ge=1, description="runs of each point, under derived seeds")
    seed: int = Field(0, description="root of every seed of the sweep")
    metrics: MetricOptions = Field(MetricOptions(), description="how the metrics are measured")
    engine: EngineSpec = Field(EngineSpec(), description="which simulator runs the runs, and batching (see "
                               "vsform.sweep, 'Engines')")

    @field_validator("grid", mode="after")
    @classmethod
    def _numbers(cls, v: dict[str, list[Any]]) -> dict[str, list[Any]]:
        return {k: [coerce_number(x) for x in vals] for k, vals in v.items()}

    @model_validator(mode="after")
    def _non_empty(self) -> Sweep:
        for k, v in self.grid.items():
            if not v:
                raise ValueError(f"grid.{k}: expected at least one value; got []")
        return self


@dataclass(frozen=True)
class RunSpec:
    """One planned run: its place in the plan, the values that define it, its overrides and seed."""

    index: int
    run_id: str
    case: str | None
    values: tuple[tuple[str, Any], ...]
    repeat: int
    seed: int
    overrides: tuple[str, ...]


@dataclass(frozen=True)
class RunTask:
    """What a worker needs to run one :class:`RunSpec` (picklable, self-contained)."""

    spec: RunSpec
    base: dict[str, Any]
    source: str
    metrics: MetricOptions


@dataclass(frozen=True)
class BatchTask:
    """A unit of work: runs of one structure for the fixed-step engine (``engine`` set, advanced together
    as one :class:`vsform.engine.Ensemble`), or one run for :func:`vsform.sim.integrate.simulate` (``engine``
    None). Picklable and self-contained, like :class:`RunTask`."""

    specs: tuple[RunSpec, ...]
    base: dict[str, Any]
    source: str
    metrics: MetricOptions
    engine: Any = None  # vsform.engine.EngineOptions | None
    scenarios: tuple[Any, ...] = ()  # validated Scenario objects from the planner; empty: built from overrides


@dataclass(frozen=True)
class SweepOutcome:
    """What :func:`run_sweep` did."""

    directory: Path
    total: int
    ran: int
    skipped: int
    diverged: int
    table_csv: Path
    table_parquet: Path | None
    rows: list[dict[str, Any]] = field(default_factory=list)


# ------------------------------------------------------------------------------------------------ loading
def load_sweep(path: str | Path) -> tuple[Sweep, dict[str, Any], str]:
    """Read a sweep file and its base scenario's data.

    Returns
    -------
    (sweep, base scenario data, base source name)

    Raises
    ------
    ScenarioError
        Naming the file, the field path and the rule.
    """
    from vsform.config.validation import format_validation_error
    from vsform.config.load import read_scenario_data

    p = Path(path)
    data = read_scenario_data(p)
    try:
        sweep = Sweep.model_validate(data)
    except ValidationError as exc:
        raise ScenarioError(format_validation_error(exc, str(path), model=Sweep, data=data)) from None
    if isinstance(sweep.base, str):
        base_path = (p.parent / sweep.base) if not Path(sweep.base).is_absolute() else Path(sweep.base)
        try:
            return sweep, read_scenario_data(base_path), str(base_path)
        except ScenarioError as exc:
            raise ScenarioError(f"{path}: base: {exc}") from None
    return sweep, dict(sweep.base), f"{path}: base"


def _value_text(value: Any) -> str:
    """The text of an override value: text as is, anything else as JSON (which YAML reads back)."""
    return value if isinstance(value, str) else json.dumps(value)


def _overrides(mapping: dict[str, Any]) -> list[str]:
    return [f"{k}={_value_text(v)}" for k, v in mapping.items()]


def derived_seed(root: int, repeat: int) -> int:
    """The scenario seed of the 0-based repeat ``repeat`` (the table's ``repeat`` less 1): first 32-bit word
    of SeedSequence(root, (SEED_STREAM, repeat))."""
    return int(np.random.SeedSequence(root, spawn_key=(SEED_STREAM, repeat)).generate_state(1, np.uint32)[0])


def plan(
    sweep: Sweep, base: dict[str, Any], source: str = "<base>", validate: bool = True, *, path: str | Path = "sweep"
) -> list[RunSpec]:
    """Every run of a sweep, in order: cases x grid points x samples x repeats.

    ``path``: the sweep file, named in the messages about the sweep's own keys.

    Raises
    ------
    ScenarioError
        When ``validate``: if an override does not fit the scenario (naming the run), or if
        ``metrics.after`` is past a run's duration (:func:`check_metrics`).
    """

    cases: list[tuple[str | None, dict[str, Any]]] = list(sweep.cases.items()) or [(None, {})]
    keys = list(sweep.grid)
    points = list(itertools.product(*(sweep.grid[k] for k in keys)))
    samples: list[list[tuple[str, Any]]] = [[]]
    if sweep.samples is not None:
        rng = np.random.default_rng(np.random.SeedSequence(sweep.seed, spawn_key=(SAMPLE_STREAM,)))
        samples = [[(k, dist.draw(rng)) for k, dist in sweep.samples.keys.items()] for _ in range(sweep.samples.n)]
    seeds = [derived_seed(sweep.seed, r) for r in range(sweep.repeats)]
    out: list[RunSpec] = []
    common = _overrides(sweep.set)
    for (case, case_set), point, sample in itertools.product(cases, points, samples):
        values = tuple(zip(keys, point, strict=True)) + tuple(sample)
        for r, seed in enumerate(seeds):
            ovr = tuple(common + _overrides(case_set) + _overrides(dict(values)) + [f"seed={seed}"])
            ident = hashlib.sha256(json.dumps({"overrides": ovr}, sort_keys=True).encode()).hexdigest()[:16]
            out.append(RunSpec(len(out), ident, case, values, r, seed, ovr))
    if validate:
        check_metrics(sweep, out, [float(_scenario(spec, base, source).duration) for spec in out], path)
    return out


def check_metrics(sweep: Sweep, specs: Sequence[RunSpec], durations: Sequence[float], path: str | Path) -> None:
    """Refuse a ``metrics.after`` past the duration of a run (each run's own, after its overrides), which
    would leave the metrics no sample to measure.

    Raises
    ------
    ScenarioError
        ``SWEEP: metrics.after: expected a time within the duration D s; got A`` (naming the first run
        concerned when the runs' durations differ).
    """
    after = sweep.metrics.after
    if after is None:
        return
    for spec, duration in zip(specs, durations, strict=True):
        if after > duration:
            which = "" if len(set(durations)) == 1 else f" of run {spec.index + 1} ({_describe(spec)})"
            raise ScenarioError(f"{path}: metrics.after: expected a time within the duration {duration:g} s{which}; "
                                f"got {after:g}")


def _scenario(spec: RunSpec, base: dict[str, Any], source: str) -> Any:
    """The scenario of a planned run; a ScenarioError names the run."""
    from vsform.config.load import scenario_from_dict

    try:
        return scenario_from_dict(base, source, spec.overrides)
    except ScenarioError as exc:
        raise ScenarioError(f"run {spec.index + 1} of the sweep ({_describe(spec)}): {exc}") from None


@dataclass(frozen=True)
class Route:
    """Where one run goes: ``structure`` None for :func:`vsform.sim.integrate.simulate`; else the key of its
    structure (runs with equal keys can share an ensemble), its output's size in bytes (states and what is
    recorded from them, about 24 float64 per robot and output sample) and its validated scenario (the
    planner validates every run, so the workers need not build the scenarios again; None past
    :data:`SHIP_BYTES` in all)."""

    structure: tuple | None = None
    nbytes: int = 0
    scenario: Any = field(default=None, repr=False, compare=False)  # the validated Scenario (2 KB for 3 robots)


def route(
    sweep: Sweep, base: dict[str, Any], source: str, specs: Sequence[RunSpec], *, path: str | Path = "sweep"
) -> list[Route]:
    """Which simulator each run goes to, by the rule of :class:`EngineSpec` (validates every run, as
    :func:`plan` does; ``path`` as there).

    Raises
    ------
    ScenarioError
        Naming the run: if its overrides do not fit the scenario; with ``kind: ensemble`` if it uses a key
        the engine does not implement; with a step if its duration, output step or a perturbation time is
        not a multiple of the step. If ``metrics.after`` is past a run's duration (:func:`check_metrics`).
    """
    from vsform.engine.ensemble import check_supported, unsupported_features
    from vsform.engine.fixed import _multiple, output_times
    from vsform.build import build_graph

    eng = sweep.engine
    out: list[Route] = []
    shipped = 0
    durations: list[float] = []
    for spec in specs:
        sc = _scenario(spec, base, source)
        durations.append(float(sc.duration))
        if not eng.fixed:
            out.append(Route())
            continue
        where = f"run {spec.index + 1} of the sweep ({_describe(spec)})"
        if eng.kind == "ensemble":
            try:
                check_supported(sc)
            except ScenarioError as exc:
                raise ScenarioError(f"{where}: {exc} (or set engine.kind: auto)") from None
        elif unsupported_features(sc):
            out.append(Route())
            continue
        h = float(eng.step)  # type: ignore[arg-type]
        try:
            n_total = _multiple(sc.duration, h, "the duration")
            every = max(1, _multiple(sc.output_step, h, "the output step"))
            for k, pt in enumerate(sc.perturbations):
                _multiple(pt.time, h, f"perturbations[{k + 1}].time")
            # the engine's own output grid (and its refusal of grids that drift off its steps)
            n_out = output_times(float(sc.duration), float(sc.output_step), n_total, every, h).size
        except ScenarioError as exc:
            raise ScenarioError(f"{where}: {exc}") from None
        edges = build_graph(sc).edges
        key = (sc.law, sc.n_robots, edges.tobytes(), edges.shape, float(sc.duration), float(sc.output_step))
        ship = sc if shipped < SHIP_BYTES else None
        if ship is not None:
            shipped += len(sc.model_dump_json())  # about what the pool's pickling ships for it
        out.append(Route(key, 24 * 8 * n_out * sc.n_robots, ship))
    check_metrics(sweep, specs, durations, path)
    return out


def batches(
    specs: Sequence[RunSpec], routes: Sequence[Route], engine: EngineSpec, workers: int
) -> list[tuple[tuple[RunSpec, ...], tuple[Route, ...]]]:
    """The units of work: (runs, their routes), in plan order of their first run.

    Runs of one structure are cut into near-equal batches of consecutive runs, as few as allowed by the
    most runs per batch (``engine.batch``, default :data:`DEFAULT_BATCH`, and at most
    :data:`BATCH_BYTES` of output), and at least ``workers`` of them (when there are as many runs), so that
    every worker gets one. Every run for ``simulate`` is a unit of its own.
    """
    groups: dict[tuple, list[tuple[RunSpec, Route]]] = {}
    units: list[tuple[tuple[RunSpec, ...], tuple[Route, ...]]] = []
    for spec, r in zip(specs, routes, strict=True):
        if r.structure is None:
            units.append(((spec,), (r,)))
        else:
            groups.setdefault(r.structure, []).append((spec, r))
    for members in groups.values():
        most = min(engine.batch or DEFAULT_BATCH, max(1, BATCH_BYTES // max(1, members[0][1].nbytes)))
        n = max(math.ceil(len(members) / most), min(len(members), max(1, workers)))
        cuts = [round(k * len(members) / n) for k in range(n + 1)]
        units += [(tuple(m for m, _ in members[a:b]), tuple(r for _, r in members[a:b]))
                  for a, b in itertools.pairwise(cuts) if b > a]
    return sorted(units, key=lambda u: u[0][0].index)


def _describe(spec: RunSpec) -> str:
    parts = ([f"case {spec.case}"] if spec.case is not None else []) + [f"{k}={v!r}" for k, v in spec.values]
    return ", ".join([*parts, f"repeat {spec.repeat + 1}"])


# ----------------------------------------------------------------------------------------------- metrics
def recovery_time(t: np.ndarray, signal: np.ndarray, after: float, level: float, fraction: float) -> float:
    """Time from ``after`` until ``signal - level`` stays below ``fraction`` of its peak (after ``after``).

    Returns 0 when the signal never rises above ``level``, inf when it has not settled by the end. [s]
    """
    m = t >= after
    ts, excess = t[m], signal[m] - level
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


def run_metrics(result: Any, options: MetricOptions) -> dict[str, float]:
    """The table's metrics of one run (all floats; nan where they do not apply).

    I_pre: mean formation index (43) over ``baseline_window`` before ``after`` (nan if none);
    I_peak, t_peak: its maximum after ``after`` and when (relative to ``after``); I_integral: its integral
    from ``after`` to the end [m^2 s]; recovery_time: :func:`recovery_time` against I_pre (or 0);
    I_final: at the end; e_peak, e_final: the largest robot position error ||(xe, ye)|| after ``after`` and
    at the end [m]; net_*: the network's measured loss rate, the fraction of coupling terms in use, the mean
    age of the messages in use [s], and (leader-follower) the fraction of follower steps on the fallback.

    Raises
    ------
    ScenarioError
        If no output sample lies at or after ``after`` (a ``metrics.after`` past the run's duration, which
        :func:`plan` refuses before any run starts).
    """
    from vsform.core.metrics import formation_index, integral, peak, tracking_error_norm

    t = np.asarray(result.t)
    jumps = [p["time"] for p in result.scenario.get("perturbations", [])]
    after = options.after if options.after is not None else (min(jumps) if jumps else 0.0)
    if not np.any(t >= after):
        end = result.scenario.get("duration", float(t[-1]) if t.size else 0.0)
        raise ScenarioError(f"metrics.after: expected a time within the duration {end:g} s; got {after:g} (no output "
                            "sample at or after it to measure)")
    index = formation_index(result)
    pre = (t < after) & (t >= after - options.baseline_window)
    i_pre = float(np.mean(index[pre])) if pre.any() else float("nan")
    t_pk, i_pk = peak(t, index, after)
    err = tracking_error_norm(result).max(axis=1)
    net = result.info.get("network", {})
    return {
        "I_pre": i_pre,
        "I_peak": i_pk,
        "t_peak": t_pk - after,
        "I_integral": integral(t, index, after),
        "recovery_time": recovery_time(t, index, after, i_pre if pre.any() else 0.0, options.recovery_fraction),
        "I_final": float(index[-1]),
        "e_peak": float(np.max(err[t >= after])),
        "e_final": float(err[-1]),
        "net_loss_rate": float(net.get("loss_rate", float("nan"))),
        "net_coupling_in_use": float(net.get("coupling_in_use", float("nan"))),
        "net_mean_age": float(net.get("mean_age_in_use", float("nan"))),
        "net_fallback": float(net.get("follower_fallback", float("nan"))),
    }


def run_one(task: RunTask) -> dict[str, Any]:
    """Run one planned run (in a worker): simulate, measure, return its record (plain data)."""
    from vsform.config.load import scenario_from_dict
    from vsform.sim.run import simulate

    spec = task.spec
    t0 = time.perf_counter()
    sc = scenario_from_dict(task.base, task.source, spec.overrides)
    status, error = "ok", None
    try:
        result = simulate(sc)
        metrics = run_metrics(result, task.metrics)
        info = {k: v for k, v in result.info.items() if k in ("network", "loop", "baseline", "commands_lost")}
    except SimulationError as exc:
        status, error = "diverged", str(exc)
        metrics = dict.fromkeys(METRICS, float("nan"))
        info = {}
    return _record(spec, status, error, metrics, info, time.perf_counter() - t0, "adaptive")


def _record(spec: RunSpec, status: str, error: str | None, metrics: dict[str, float], info: dict[str, Any],
            wall: float, engine: str) -> dict[str, Any]:
    return {
        "run": spec.index, "run_id": spec.run_id, "case": spec.case, "values": [list(v) for v in spec.values],
        "repeat": spec.repeat, "seed": spec.seed, "overrides": list(spec.overrides), "status": status,
        "error": error, "metrics": metrics, "info": info, "wall_s": wall, "engine": engine,
    }


@dataclass(frozen=True)
class Recorded:
    """What :func:`run_metrics` reads of a :class:`~vsform.result.Result`, for runs of the fixed-step engine:
    ``t`` (n_t,), ``pose`` (n_t, N, 3), ``place`` (n_t, N, 2), ``error`` (n_t, N, 3) Eq. (14), ``scenario``
    (resolved dict), ``info``. The arrays are those :func:`vsform.sim.integrate.record` puts in a Result (the
    same functions on the same states; tests/test_sweep.py holds them equal), without the rest of the
    closed loop, and the desired motion of members that share a formation is evaluated once."""

    t: np.ndarray
    pose: np.ndarray
    place: np.ndarray
    error: np.ndarray
    scenario: dict[str, Any]
    info: dict[str, Any]


def ensemble_recorded(scenarios: Sequence[Any], options: Any) -> list[Recorded]:
    """Run scenarios of one structure as one ensemble of the fixed-step engine and record what the
    metrics need (:class:`Recorded`), member by member.

    Raises
    ------
    SimulationError
        If a member diverges or a desired speed vanishes.
    ScenarioError
        If a scenario uses a key the engine does not implement, or the structures differ.
    """
    from vsform.engine import Ensemble, run_ensemble
    from vsform.core.tracking import tracking_error

    ens = Ensemble.from_scenarios(scenarios)
    out = run_ensemble(ens, options)
    assert ens.systems is not None
    desired: dict[int, Any] = {}  # by formation object: members built on one share it
    recorded = []
    info = {"engine": {**out.info, "batch": len(scenarios)}}
    for b, (system, sc) in enumerate(zip(ens.systems, scenarios, strict=True)):
        f = system.formation
        d = desired.get(id(f))
        if d is None:
            d = desired[id(f)] = f.desired(out.t)
        states = out.member(b)
        recorded.append(Recorded(out.t, states[..., :3].copy(), np.ascontiguousarray(d.place),
                                 tracking_error(states[..., :3], d.x, d.y, d.theta), sc.to_dict(), info))
    return recorded


def run_batch(task: BatchTask) -> list[dict[str, Any]]:
    """Run one unit of work (in a worker) and return its runs' records, in the order of ``task.specs``.

    Fixed-step runs are advanced together as one ensemble (:func:`ensemble_recorded`) and measured by
    :func:`run_metrics`; the rows are those of :func:`vsform.engine.run` and :func:`run_metrics` one by one
    (the members of an ensemble do not interact; tested). If a member diverges, every member is run again
    alone, so that the others keep their rows and the diverged one is named. ``wall_s`` is the batch's wall
    time shared equally among its runs.
    """
    if task.engine is None:
        return [run_one(RunTask(spec, task.base, task.source, task.metrics)) for spec in task.specs]
    from vsform.config.load import scenario_from_dict

    t0 = time.perf_counter()
    scenarios = (list(task.scenarios) if task.scenarios
                 else [scenario_from_dict(task.base, task.source, spec.overrides) for spec in task.specs])
    try:
        recorded = ensemble_recorded(scenarios, task.engine)
    except SimulationError:
        recorded = None
    if recorded is not None:
        wall = (time.perf_counter() - t0) / len(scenarios)
        return [_record(spec, "ok", None, run_metrics(rec, task.metrics), rec.info, wall, "fixed")
                for spec, rec in zip(task.specs, recorded, strict=True)]
    records = []
    for spec, sc in zip(task.specs, scenarios, strict=True):
        t1 = time.perf_counter()
        try:
            (one,) = ensemble_recorded([sc], task.engine)
            status, error, metrics, info = "ok", None, run_metrics(one, task.metrics), one.info
        except SimulationError as exc:
            status, error, metrics, info = "diverged", str(exc), dict.fromkeys(METRICS, float("nan")), {}
        records.append(_record(spec, status, error, metrics, info, time.perf_counter() - t1, "fixed"))
    return records


# ---------------------------------------------------------------------------------------------- the table
def _column_kind(values: Sequence[Any]) -> str:
    if all(isinstance(v, bool) for v in values):
        return "bool"
    if all(isinstance(v, int) and not isinstance(v, bool) for v in values):
        return "int"
    if all(isinstance(v, int | float) and not isinstance(v, bool) for v in values):
        return "float"
    if all(isinstance(v, str) for v in values):
        return "str"
    return "json"


def _cell(value: Any, kind: str) -> Any:
    if kind == "float":
        return float(value)
    if kind == "json":
        return json.dumps(value, sort_keys=True)
    return value


def table_columns(specs: Sequence[RunSpec], engine: bool = False) -> list[tuple[str, str]]:
    """(name, kind) of every column, from the whole plan (so a partial table has the same schema).

    ``engine``: add the column ``engine`` (``fixed`` or ``adaptive``: which simulator made the row), for
    sweeps with a fixed step.
    """
    cols = [("run", "int"), ("run_id", "str")]
    if any(s.case is not None for s in specs):
        cols.append(("case", "str"))
    keys: list[str] = []
    for s in specs:
        keys += [k for k, _ in s.values if k not in keys]
    for k in keys:
        vals = [v for s in specs for kk, v in s.values if kk == k]
        cols.append((k, _column_kind(vals)))
    cols += [("repeat", "int"), ("seed", "int"), ("status", "str")]
    if engine:
        cols.append(("engine", "str"))
    cols += [(m, "float") for m in METRICS]
    return cols


def table_roles(sweep: Sweep) -> tuple[list[str], list[str]]:
    """(parameters, metrics): the columns of the sweep's table that :func:`table_columns` makes from its
    keys -- ``case`` (when the sweep has cases), the grid's keys, the samples' keys -- and :data:`METRICS`.
    The other columns (``run``, ``run_id``, ``repeat``, ``seed``, ``status``, ``engine``) are bookkeeping."""
    params = (["case"] if sweep.cases else []) + list(sweep.grid)
    params += [k for k in (sweep.samples.keys if sweep.samples is not None else {}) if k not in params]
    return params, list(METRICS)


def read_table_roles(directory: str | Path) -> tuple[list[str], list[str]] | None:
    """:func:`table_roles` of the sweep whose output ``directory`` is, from its ``sweep.json``; None when
    there is none or it is not a sweep's (unreadable, or no valid ``sweep`` in it)."""
    try:
        data = json.loads((Path(directory) / "sweep.json").read_text(encoding="utf-8"))
        sweep = Sweep.model_validate(data["sweep"])
    except (OSError, ValueError, KeyError, TypeError):  # ValidationError is a ValueError
        return None
    return table_roles(sweep)


def table_rows(records: Sequence[dict[str, Any]], columns: Sequence[tuple[str, str]]) -> list[dict[str, Any]]:
    """Rows of the table from run records, in plan order; ``run`` and ``repeat`` numbered from 1 (as in
    ``--dry-run`` and the messages; the run files keep the 0-based plan positions they always had, so a
    sweep interrupted before this numbering resumes into the same table)."""
    rows = []
    for rec in sorted(records, key=lambda r: r["run"]):
        flat = {"run": rec["run"] + 1, "run_id": rec["run_id"], "case": rec["case"], "repeat": rec["repeat"] + 1,
                "seed": rec["seed"], "status": rec["status"], "engine": rec.get("engine", "adaptive"),
                **dict(map(tuple, rec["values"])), **rec["metrics"]}
        rows.append({name: (_cell(flat[name], kind) if flat.get(name) is not None else None) for name, kind in columns})
    return rows


def _csv_text(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, bool):
        return "true" if value else "false"
    return str(value)


def write_tables(directory: Path, rows: Sequence[dict[str, Any]], columns: Sequence[tuple[str, str]]) -> Path | None:
    """Write table.csv (and table.parquet when pyarrow is installed) atomically. Returns the Parquet path or None."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow([c for c, _ in columns])
    for row in rows:
        w.writerow([_csv_text(row[c]) for c, _ in columns])
    with atomic_path(directory / "table.csv") as tmp:
        tmp.write_text(buf.getvalue(), encoding="utf-8")
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return None
    types = {"int": pa.int64(), "float": pa.float64(), "str": pa.string(), "bool": pa.bool_(), "json": pa.string()}
    table = pa.table({c: pa.array([r[c] for r in rows], type=types[k]) for c, k in columns})
    path = directory / "table.parquet"
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)
    return path


# ------------------------------------------------------------------------------------------------ running
def _dump(sweep: Sweep) -> dict[str, Any]:
    """The sweep as plain data; without ``engine`` when it is the default (the fingerprints of sweeps
    written before the key existed stay what they were)."""
    return sweep.model_dump(mode="json", exclude={"engine"} if sweep.engine == EngineSpec() else None)


def fingerprint(sweep: Sweep, base: dict[str, Any]) -> str:
    """A hash of the sweep and its base scenario's data."""
    blob = json.dumps({"sweep": _dump(sweep), "base": base}, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()


def _records(directory: Path, specs: Sequence[RunSpec]) -> dict[str, dict[str, Any]]:
    """The run files already written (only those of this plan)."""
    want = {s.run_id for s in specs}
    out = {}
    runs = directory / "runs"
    if runs.is_dir():
        for p in runs.glob("*.json"):
            if p.stem in want:
                try:
                    out[p.stem] = json.loads(p.read_text(encoding="utf-8"))
                except (OSError, ValueError):
                    continue  # unreadable: run it again
    return out


def _write_record(directory: Path, rec: dict[str, Any]) -> None:
    with atomic_path(directory / "runs" / f"{rec['run_id']}.json") as tmp:
        tmp.write_text(json.dumps(rec, indent=1, sort_keys=True), encoding="utf-8")


def _prepare(directory: Path, sweep: Sweep, base: dict[str, Any], force: bool) -> None:
    directory.mkdir(parents=True, exist_ok=True)
    stamp = directory / "sweep.json"
    fp = fingerprint(sweep, base)
    if stamp.exists():
        try:
            old = json.loads(stamp.read_text(encoding="utf-8")).get("fingerprint")
        except (OSError, ValueError):
            old = None
        if old != fp:
            if not force:
                raise ScenarioError(f"{directory}: holds the runs of a different sweep (the sweep file or its base "
                                    "scenario changed); use another --out, or --force to discard them")
            for p in (directory / "runs").glob("*.json") if (directory / "runs").is_dir() else []:
                p.unlink()
    elif any(directory.iterdir()) and not force:
        raise ScenarioError(f"{directory}: exists and is not a sweep's output; use another --out or --force")
    with atomic_path(stamp) as tmp:
        tmp.write_text(json.dumps({"fingerprint": fp, "sweep": _dump(sweep), "base": base},
                                  indent=1, sort_keys=True, default=str), encoding="utf-8")


def _serial(tasks: Sequence[BatchTask]) -> Iterator[list[dict[str, Any]]]:
    for task in tasks:
        yield run_batch(task)


def _pool(tasks: Sequence[BatchTask], workers: int) -> Iterator[list[dict[str, Any]]]:
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as ex:
        futures = [ex.submit(run_batch, t) for t in tasks]
        try:
            for f in as_completed(futures):
                yield f.result()
        finally:
            for f in futures:
                f.cancel()


def _dask(tasks: Sequence[BatchTask], address: str, workers: int | None) -> Iterator[list[dict[str, Any]]]:
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise ScenarioError("--dask needs dask.distributed: pip install 'vsform[cluster]'") from None
    cluster = None
    if address == "local":
        cluster = LocalCluster(host="127.0.0.1", n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                               processes=True, dashboard_address=None)
        address = cluster.scheduler_address
    try:
        with Client(address) as client:
            futures = [client.submit(run_batch, t, pure=False) for t in tasks]
            try:
                for f in as_completed(futures):
                    yield f.result()
            finally:
                client.cancel(futures)
    finally:
        if cluster is not None:
            cluster.close()


def run_sweep(
    path: str | Path,
    out: str | Path,
    *,
    workers: int | None = None,
    dask: str | None = None,
    force: bool = False,
    progress: Callable[[int, int], None] | None = None,
) -> SweepOutcome:
    """Run (or resume) a sweep; write its run files and tables under ``out``.

    Parameters
    ----------
    path : the sweep file
    out : the output directory (created; a restart into it resumes)
    workers : processes of the local pool (default: the CPU count); 1 runs in this process. Also the
        least number of batches each structure's fixed-step runs are cut into (with Dask too)
    dask : a dask.distributed scheduler address, or ``"local"`` for a LocalCluster on 127.0.0.1
    force : discard the runs of a different sweep found in ``out``
    progress : called as ``progress(done, total)`` after each run (after each batch of the fixed-step engine)

    Runs go to the simulator the sweep's ``engine`` key names (:class:`EngineSpec`); fixed-step runs of one
    structure go in batches (:func:`batches`, at least one per worker), whose records are written as each
    batch ends.

    Raises
    ------
    ScenarioError
        If the sweep file, its base scenario or an override is invalid, or ``out`` holds another sweep.
    """
    sweep, base, source = load_sweep(path)
    fixed = sweep.engine.fixed
    specs = plan(sweep, base, source, validate=not fixed, path=path)
    routes = route(sweep, base, source, specs, path=path) if fixed else [Route()] * len(specs)
    directory = Path(out)
    _prepare(directory, sweep, base, force)
    done = _records(directory, specs)
    todo = [(s, r) for s, r in zip(specs, routes, strict=True) if s.run_id not in done]
    n_workers = workers or os.cpu_count() or 1
    units = batches([s for s, _ in todo], [r for _, r in todo], sweep.engine, n_workers)
    options = sweep.engine.options() if fixed else None
    tasks = [BatchTask(unit, base, source, sweep.metrics, None) if rs[0].structure is None
             else BatchTask(unit, base, source, sweep.metrics, options,
                            tuple(r.scenario for r in rs) if all(r.scenario is not None for r in rs) else ())
             for unit, rs in units]
    columns = table_columns(specs, engine=fixed)
    records = dict(done)
    if progress is not None:
        progress(len(done), len(specs))
    parquet: Path | None = None
    try:
        if not tasks:
            stream: Iterator[list[dict[str, Any]]] = iter(())
        elif dask is not None:
            stream = _dask(tasks, dask, workers)
        elif n_workers <= 1 or len(tasks) == 1:
            stream = _serial(tasks)
        else:
            stream = _pool(tasks, min(n_workers, len(tasks)))
        for recs in stream:
            for rec in recs:
                _write_record(directory, rec)  # the moment its batch ends: an interruption loses nothing done
                records[rec["run_id"]] = rec
            if progress is not None:
                progress(len(records), len(specs))
    finally:
        rows = table_rows(list(records.values()), columns)
        parquet = write_tables(directory, rows, columns)
    return SweepOutcome(directory, len(specs), len(records) - len(done), len(done),
                        sum(r["status"] != "ok" for r in records.values()), directory / "table.csv", parquet, rows)


def describe_plan(path: str | Path) -> str:
    """A short text of what a sweep will run (for ``vsform sweep --dry-run``)."""
    sweep, base, source = load_sweep(path)
    specs = plan(sweep, base, source, path=path)
    lines = [f"{sweep.name}: {len(specs)} runs ({len(sweep.cases) or 1} case(s) x "
             f"{math.prod(len(v) for v in sweep.grid.values()) if sweep.grid else 1} grid point(s) x "
             f"{sweep.samples.n if sweep.samples else 1} sample(s) x {sweep.repeats} repeat(s))"]
    if sweep.engine.fixed:
        routes = route(sweep, base, source, specs, path=path)
        on = sum(r.structure is not None for r in routes)
        groups = len({r.structure for r in routes if r.structure is not None})
        lines.append(f"engine {sweep.engine.kind}, step {sweep.engine.step:g} s: {on} run(s) by the fixed-step engine "
                     f"in {groups} structure(s), {len(specs) - on} by simulate")
    lines += [f"  {s.index + 1:>4}  {s.run_id}  {_describe(s)}" for s in specs[:20]]
    if len(specs) > 20:
        lines.append(f"  ... and {len(specs) - 20} more")
    return "\n".join(lines)


__all__ = [
    "BATCH_BYTES",
    "DEFAULT_BATCH",
    "METRICS",
    "SHIP_BYTES",
    "BatchTask",
    "Distribution",
    "EngineSpec",
    "MetricOptions",
    "Recorded",
    "Route",
    "RunSpec",
    "RunTask",
    "Samples",
    "Sweep",
    "SweepOutcome",
    "batches",
    "check_metrics",
    "coerce_number",
    "derived_seed",
    "describe_plan",
    "ensemble_recorded",
    "load_sweep",
    "plan",
    "read_table_roles",
    "recovery_time",
    "route",
    "run_batch",
    "run_metrics",
    "run_one",
    "run_sweep",
    "table_columns",
    "table_roles",
    "table_rows",
    "write_tables",
]


def report_runs(path: str | Path, out: str | Path, run_ids: Sequence[str]) -> list[Path]:
    """Simulate named runs of a sweep again and write ``out/reports/<run_id>/{result.nc, report.html}``.

    The runs are rebuilt from the sweep file exactly as planned (same overrides and derived seed) and
    simulated with :func:`vsform.sim.integrate.simulate`; for a sweep whose runs went to the fixed-step engine
    the re-run differs from the table's row by the integration error only.

    Raises
    ------
    ScenarioError
        If a run id is not in the sweep's plan (the message lists a few that are).
    """
    from vsform.views.report import write_report
    from vsform.sim.run import simulate

    sweep, base, source = load_sweep(path)
    specs = {s.run_id: s for s in plan(sweep, base, source, path=path)}
    missing = [r for r in run_ids if r not in specs]
    if missing:
        known = ", ".join(list(specs)[:5])
        raise ScenarioError(f"--report-run: no run {missing[0]!r} in {path}; run ids look like {known}, ...")
    written = []
    for rid in run_ids:
        result = simulate(_scenario(specs[rid], base, source))
        directory = Path(out) / "reports" / rid
        result.save(directory / "result.nc")
        written.append(write_report(result, directory))
    return written
