"""Planning a sweep: every run in order (:func:`plan`, with the derived seeds of its repeats), which
simulator each run goes to (:func:`route`), and the units of work (:func:`batches`).

Nothing here simulates; the plan is a pure function of the sweep file and its base scenario. (The module
is not named ``plan``: :mod:`vsform.sweep` re-exports the function :func:`plan`, which would hide a module
of that name -- ``import vsform.sweep.plan as m`` would give the function.)
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vsform.build import build_graph
from vsform.config.load import scenario_from_dict
from vsform.config.scenario import Scenario
from vsform.engine.ensemble import check_supported, unsupported_features
from vsform.engine.fixed import _multiple, output_times
from vsform.errors import ScenarioError
from vsform.sim.budget import TooLargeError, available_memory, check_fits
from vsform.sweep.spec import DEFAULT_BATCH, EngineSpec, Sweep, load_sweep

SEED_STREAM = 0x73656564
"""Spawn key of the repeats' seeds ('seed')."""
SAMPLE_STREAM = 0x73616D70
"""Spawn key of the random samples ('samp')."""

BATCH_BYTES = 256 * 2**20
"""Most bytes of output (states and the Results recorded from them) held for one batch."""
SHIP_BYTES = 64 * 2**20
"""Most bytes of scenarios (as JSON) the planner keeps to ship to the workers; past it, workers build the
remaining runs' scenarios from their overrides (the same scenarios, validated twice)."""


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
class Route:
    """Where one run goes: ``structure`` None for :func:`vsform.sim.run.simulate`; else the key of its
    structure (runs with equal keys can share an ensemble), its output's size in bytes (states and what is
    recorded from them, about 24 float64 per robot and output sample) and its validated scenario (the
    planner validates every run, so the workers need not build the scenarios again; None past
    :data:`SHIP_BYTES` in all)."""

    structure: tuple | None = None
    nbytes: int = 0
    scenario: Scenario | None = field(default=None, repr=False, compare=False)  # 2 KB for 3 robots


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
    TooLargeError
        When ``validate``: if a run cannot fit in the memory available (:func:`check_size`), before any
        run starts.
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
        have = available_memory()
        durations = []
        for spec in out:
            sc = scenario_of(spec, base, source)
            check_size(spec, sc, have)
            durations.append(float(sc.duration))
        check_metrics(sweep, out, durations, path)
    return out


def check_size(spec: RunSpec, sc: Scenario, available: int | None) -> None:
    """Refuse, naming the run, a run for :func:`vsform.sim.run.simulate` that cannot fit in ``available``
    bytes (:func:`vsform.sim.budget.check_fits`, which simulate applies again in the worker): the whole
    sweep is refused before it starts rather than failing at that run."""
    try:
        check_fits(sc, available)
    except TooLargeError as exc:
        raise TooLargeError(f"run {spec.index + 1} of the sweep ({describe_run(spec)}): {exc}", exc.estimate,
                            exc.available) from None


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
            which = "" if len(set(durations)) == 1 else f" of run {spec.index + 1} ({describe_run(spec)})"
            raise ScenarioError(f"{path}: metrics.after: expected a time within the duration {duration:g} s{which}; "
                                f"got {after:g}")


def scenario_of(spec: RunSpec, base: dict[str, Any], source: str) -> Scenario:
    """The scenario of a planned run: the base with the run's overrides; a ScenarioError names the run."""
    try:
        return scenario_from_dict(base, source, spec.overrides)
    except ScenarioError as exc:
        raise ScenarioError(f"run {spec.index + 1} of the sweep ({describe_run(spec)}): {exc}") from None


def route(
    sweep: Sweep, base: dict[str, Any], source: str, specs: Sequence[RunSpec], *, path: str | Path = "sweep"
) -> list[Route]:
    """Which simulator each run goes to, by the rule of :class:`~vsform.sweep.spec.EngineSpec` (validates
    every run, as :func:`plan` does; ``path`` as there).

    Raises
    ------
    ScenarioError
        Naming the run: if its overrides do not fit the scenario; with ``kind: ensemble`` if it uses a key
        the engine does not implement; with a step if its duration, output step or a perturbation time is
        not a multiple of the step. If ``metrics.after`` is past a run's duration (:func:`check_metrics`).
    """
    eng = sweep.engine
    out: list[Route] = []
    shipped = 0
    durations: list[float] = []
    have = available_memory()
    for spec in specs:
        sc = scenario_of(spec, base, source)
        durations.append(float(sc.duration))
        if not eng.fixed:
            check_size(spec, sc, have)
            out.append(Route())
            continue
        where = f"run {spec.index + 1} of the sweep ({describe_run(spec)})"
        if eng.kind == "ensemble":
            try:
                check_supported(sc)
            except ScenarioError as exc:
                raise ScenarioError(f"{where}: {exc} (or set engine.kind: auto)") from None
        elif unsupported_features(sc):
            check_size(spec, sc, have)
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
    most runs per batch (``engine.batch``, default :data:`~vsform.sweep.spec.DEFAULT_BATCH`, and at most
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


def describe_run(spec: RunSpec) -> str:
    """A run in words: its case, its values and its repeat (numbered from 1)."""
    parts = ([f"case {spec.case}"] if spec.case is not None else []) + [f"{k}={v!r}" for k, v in spec.values]
    return ", ".join([*parts, f"repeat {spec.repeat + 1}"])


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
    lines += [f"  {s.index + 1:>4}  {s.run_id}  {describe_run(s)}" for s in specs[:20]]
    if len(specs) > 20:
        lines.append(f"  ... and {len(specs) - 20} more")
    return "\n".join(lines)
