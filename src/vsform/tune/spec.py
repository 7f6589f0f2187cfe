"""Reading a tuning file against its base scenario: :func:`load_tuning` -> :class:`Problem`.

The schema (:class:`~vsform.config.tune.Tuning`) says what each key may hold; this module resolves what
depends on the base scenario -- the robots and edges a free gain names, the cases (the base with their
overrides), the times of the objective's terms, the engine's step -- and refuses, with a message naming
the file, the field path, the rule and the value, what cannot be tuned: a gain the law does not have, an
edge the graph does not have, a case the fixed-step engine does not simulate (a law, plant or reference of
your own among them: :func:`check_paper_loop`), a step that does not divide the times or that the gains'
bounds make unstable.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import ValidationError

from vsform import registry
from vsform.build import build_system
from vsform.config.load import read_scenario_data, scenario_from_dict
from vsform.config.overrides import apply_overrides
from vsform.config.scenario import Scenario
from vsform.config.tune import DYNAMIC_GAINS, EDGE_GAINS, FreeGain, Tuning
from vsform.config.validation import format_validation_error
from vsform.core.closed_loop import System
from vsform.engine import EngineOptions, check_supported
from vsform.errors import ScenarioError, SimulationError, short_repr
from vsform.timebase import output_grid

RK4_STABLE = 2.5
"""Largest h * lambda accepted (classical RK4 is stable on a real decay for h lambda < 2.785)."""


@dataclass(frozen=True)
class Parameter:
    """One dimension of the search: a gain on one or more robots (or edges), with its bounds.

    Attributes
    ----------
    name : its name in tables, e.g. ``c_x[2]``, ``ct_y[1-2]``, ``c_theta[all]``
    gain : c_x, c_y, c_theta, c_vx, c_vv, c_omega, ct_x, ct_y, ct_theta
    targets : 0-based robots, or indices into the graph's edges (``Problem.edges``), that take the value
    low, high : bounds; log : searched on a log scale
    where : the tuning file's field that made it (``gains[2]``)
    """

    name: str
    gain: str
    targets: tuple[int, ...]
    low: float
    high: float
    log: bool
    where: str

    @property
    def per_edge(self) -> bool:
        return self.gain in EDGE_GAINS


@dataclass(frozen=True)
class Case:
    """A disturbance case: the base scenario with the case's overrides, validated."""

    name: str
    scenario: Scenario
    overrides: tuple[str, ...]
    first_perturbation: float | None


@dataclass(frozen=True)
class Problem:
    """A tuning file resolved against its base scenario.

    Attributes
    ----------
    source : the tuning file (or ``<tuning>``)
    tuning : the validated file
    base_data : the base scenario's data with ``set`` applied (what the tuned scenario is written from)
    base_source : where the base came from
    cases : the disturbance cases (at least one)
    parameters : the search's dimensions
    base_values : (d,) the base scenario's gains on the parameters (the mean over a tied parameter's targets)
    edges : (E, 2) the graph's edges, 0-based (what edge targets index)
    names : the robots' names
    options : the engine's settings
    fingerprint : what a journal is checked against on a restart (every key but ``search.trials``)
    systems : each case's closed loop with the base gains (:func:`vsform.build.build_system`)
    """

    source: str
    tuning: Tuning
    base_data: dict[str, Any]
    base_source: str
    cases: tuple[Case, ...]
    parameters: tuple[Parameter, ...]
    base_values: np.ndarray
    edges: np.ndarray
    names: tuple[str, ...]
    options: EngineOptions
    fingerprint: str
    systems: tuple[System, ...] = field(default=(), repr=False, compare=False)

    @property
    def law(self) -> str:
        return self.cases[0].scenario.law

    @property
    def dimension(self) -> int:
        return len(self.parameters)

    def lows(self) -> np.ndarray:
        return np.array([p.low for p in self.parameters])

    def highs(self) -> np.ndarray:
        return np.array([p.high for p in self.parameters])

    def clip(self, values: np.ndarray) -> np.ndarray:
        """``values`` within the bounds."""
        return np.clip(np.asarray(values, dtype=float), self.lows(), self.highs())

    def centre(self) -> np.ndarray:
        """The centre of the bounds (geometric for a log-scale parameter)."""
        return np.array([math.sqrt(p.low * p.high) if p.log else 0.5 * (p.low + p.high) for p in self.parameters])

    def start(self) -> np.ndarray:
        """The first candidate: the base scenario's gains, clipped into the bounds."""
        return self.clip(self.base_values)

    def after_of(self, case: Case, after: float | None) -> float:
        """A term's ``after``: as given, else the case's first perturbation (checked at load)."""
        if after is not None:
            return float(after)
        assert case.first_perturbation is not None  # load_tuning refuses a term without one
        return case.first_perturbation


def _value_text(value: Any) -> str:
    """An override value as ``--set`` text: text as is, anything else as JSON (which YAML reads back)."""
    return value if isinstance(value, str) else json.dumps(value)


def _overrides(mapping: dict[str, Any]) -> list[str]:
    return [f"{k}={_value_text(v)}" for k, v in mapping.items()]


def _fingerprint(tuning: Tuning, base_data: dict[str, Any]) -> str:
    data = tuning.model_dump(mode="json")
    data["base"] = base_data
    data["search"].pop("trials", None)  # more trials extend a journal; everything else must match
    return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()[:16]


def read_tuning(path: str | Path) -> tuple[Tuning, dict[str, Any], str]:
    """The validated tuning file, its base scenario's data and where that came from.

    Raises
    ------
    ScenarioError
        Naming the file, the field path, the rule and the value (or the base file's own problem).
    """
    p = Path(path)
    data = read_scenario_data(p)
    try:
        tuning = Tuning.model_validate(data)
    except ValidationError as exc:
        raise ScenarioError(format_validation_error(exc, str(path), model=Tuning, data=data)) from None
    if isinstance(tuning.base, str):
        base_path = Path(tuning.base) if Path(tuning.base).is_absolute() else p.parent / tuning.base
        try:
            return tuning, read_scenario_data(base_path), str(base_path)
        except ScenarioError as exc:
            raise ScenarioError(f"{path}: base: {exc}") from None
    return tuning, dict(tuning.base), f"{path}: base"


def tuning_from_dict(data: dict[str, Any], source: str = "<tuning>", directory: str | Path = ".") -> Problem:
    """:func:`load_tuning` of plain data (a base file is read relative to ``directory``)."""
    try:
        tuning = Tuning.model_validate(data)
    except ValidationError as exc:
        raise ScenarioError(format_validation_error(exc, source, model=Tuning, data=data)) from None
    if isinstance(tuning.base, str):
        base_path = Path(tuning.base) if Path(tuning.base).is_absolute() else Path(directory) / tuning.base
        try:
            base, base_source = read_scenario_data(base_path), str(base_path)
        except ScenarioError as exc:
            raise ScenarioError(f"{source}: base: {exc}") from None
    else:
        base, base_source = dict(tuning.base), f"{source}: base"
    return resolve(tuning, base, base_source, source)


def load_tuning(path: str | Path) -> Problem:
    """Read a tuning file (YAML or TOML) and resolve it against its base scenario.

    Raises
    ------
    ScenarioError
        Naming the file, the field path, the rule and the value: a key the schema does not know, bounds
        outside the region of Theorem 3.1/3.2, a robot or an edge the base does not have, a case the
        fixed-step engine does not simulate, a time outside a case's run, an unstable step...
    """
    tuning, base, base_source = read_tuning(path)
    return resolve(tuning, base, base_source, str(path))


def _robot_targets(sc: Scenario, spec: FreeGain, where: str) -> list[int]:
    if spec.robots == "all":
        return list(range(sc.n_robots))
    out = []
    for k, ref in enumerate(spec.robots):
        out.append(sc.robot_index(ref, f"{where}.robots[{k + 1}]"))
    return out


def _edge_targets(sc: Scenario, spec: FreeGain, edges: np.ndarray, where: str) -> list[int]:
    if sc.tracking_only:
        raise ScenarioError(f"{where}.gain: the base scenario sets tracking_only: true (every coupling is 0, the "
                            f"theorems' c~ > 0 on an edge cannot hold); got a free {spec.gain}")
    if not len(edges):
        raise ScenarioError(f"{where}.gain: the base scenario's graph has no edge; got a free {spec.gain}")
    if spec.edges == "all":
        return list(range(len(edges)))
    index = {(int(a), int(b)): k for k, (a, b) in enumerate(edges.tolist())}
    listed = ", ".join(f"{a + 1}-{b + 1}" for a, b in edges.tolist()[:12])
    out = []
    for k, (ri, rj) in enumerate(spec.edges):
        at = f"{where}.edges[{k + 1}]"
        i, j = sc.robot_index(ri, at), sc.robot_index(rj, at)
        key = (min(i, j), max(i, j))
        if key not in index:
            raise ScenarioError(f"{at}: {i + 1}-{j + 1} is not an edge of the base scenario's graph (the theorems "
                                f"ask c~ > 0 exactly on its edges); its edges are {listed}")
        out.append(index[key])
    return out


def _parameters(tuning: Tuning, sc: Scenario, edges: np.ndarray, source: str) -> list[Parameter]:
    params: list[Parameter] = []
    owner: dict[tuple[str, int], str] = {}
    for k, spec in enumerate(tuning.gains):
        where = f"gains[{k + 1}]"
        if spec.gain in DYNAMIC_GAINS and sc.law != "dynamic":
            raise ScenarioError(f"{source}: {where}.gain: {spec.gain} is a gain of the dynamic law (36); the base "
                                f"scenario runs the {sc.law} law; got {spec.gain}")
        try:
            if spec.gain in EDGE_GAINS:
                targets = _edge_targets(sc, spec, edges, where)
                labels = [f"{edges[e, 0] + 1}-{edges[e, 1] + 1}" for e in targets]
            else:
                targets = _robot_targets(sc, spec, where)
                labels = [str(i + 1) for i in targets]
        except ScenarioError as exc:
            raise ScenarioError(f"{source}: {exc}") from None
        for t, label in zip(targets, labels, strict=True):
            key = (spec.gain, t)
            if key in owner:
                raise ScenarioError(f"{source}: {where}: {spec.gain}[{label}] is already free in {owner[key]}; give "
                                    "each gain of each robot (edge) once")
            owner[key] = where
        lo, hi = float(spec.bounds[0]), float(spec.bounds[1])
        if spec.tie == "all" and len(targets) > 1:
            every = targets == list(range(len(edges) if spec.gain in EDGE_GAINS else sc.n_robots))
            name = f"{spec.gain}[{'all' if every else ','.join(labels)}]"
            params.append(Parameter(name, spec.gain, tuple(targets), lo, hi, spec.log_scale, where))
        else:
            params += [Parameter(f"{spec.gain}[{label}]", spec.gain, (t,), lo, hi, spec.log_scale, where)
                       for t, label in zip(targets, labels, strict=True)]
    return params


def gain_array(system: System, gain: str) -> np.ndarray:
    """A system's values of one gain: per robot (N,) or per edge (E,)."""
    if gain in EDGE_GAINS:
        return np.asarray(getattr(system.graph, gain), dtype=float)
    if gain in DYNAMIC_GAINS:
        return np.asarray(getattr(system.dynamic_gains, gain), dtype=float)
    return np.asarray(getattr(system.gains, gain), dtype=float)


def _check_times(tuning: Tuning, case: Case, source: str) -> None:
    sc = case.scenario
    who = f" (case {case.name!r})" if case.name else ""
    for k, term in enumerate(tuning.objective.terms):
        at = f"{source}: objective.terms[{k + 1}]"
        if hasattr(term, "after"):
            after = term.after
            if after is None and case.first_perturbation is None:
                raise ScenarioError(f"{at}.after: the base scenario{who} has no perturbation to measure the response "
                                    f"to; give after: <time in s>; got null")
            if after is not None and not after < sc.duration:
                raise ScenarioError(f"{at}.after: expected a time within the run [0, {sc.duration:g}) s{who}; "
                                    f"got {after:g}")
        window = getattr(term, "window", None)
        if window is not None and not (window[0] >= 0 and window[1] <= sc.duration):
            raise ScenarioError(f"{at}.window: expected a window within the run [0, {sc.duration:g}] s{who}; got "
                                f"{short_repr(list(window))}")
    w = tuning.constraints.wheels
    if w is not None and w.window is not None and not (w.window[0] >= 0 and w.window[1] <= sc.duration):
        raise ScenarioError(f"{source}: constraints.wheels.window: expected a window within the run "
                            f"[0, {sc.duration:g}] s{who}; got {short_repr(list(w.window))}")


def _multiple(value: float, step: float) -> bool:
    n = round(value / step)
    return n >= 0 and abs(n * step - value) <= 1e-9 * max(1.0, abs(value))


def _check_engine(tuning: Tuning, case: Case, source: str) -> EngineOptions:
    sc = case.scenario
    eng = tuning.engine
    h = float(eng.step)
    out_step = float(eng.output_step) if eng.output_step is not None else float(sc.output_step)
    who = f" of case {case.name!r}" if case.name else ""
    for value, what in [(sc.duration, "the duration"), (out_step, "the output step"),
                        *((p.time, f"the time of perturbations[{k + 1}]") for k, p in enumerate(sc.perturbations))]:
        if not _multiple(float(value), h):
            raise ScenarioError(f"{source}: engine.step: {what}{who}, {value:g} s, is not a multiple of the RK4 step; "
                                f"got step {h:g}")
    if not out_step <= sc.duration:
        raise ScenarioError(f"{source}: engine.output_step: expected at most the duration {sc.duration:g} s; got "
                            f"{out_step:g}")
    return EngineOptions(step=h, law_evaluation=eng.law_evaluation, backend=eng.backend,
                         output_step=None if eng.output_step is None else out_step)


def _check_stability(problem_params: Sequence[Parameter], system: System, h: float, source: str, t: np.ndarray) -> None:
    """Refuse a step at which the fastest rate the gains' upper bounds allow is beyond RK4's stability:
    Gershgorin's bound on C^x, C^theta (c_i + 2 sum_j c~_ij) and the dynamic gains, and the rotation
    omega_d sqrt(1 + C^y) of the (xe, ye) pair in (17)."""
    hi: dict[str, np.ndarray] = {g: gain_array(system, g).copy() for g in
                                 ("c_x", "c_y", "c_theta", "ct_x", "ct_y", "ct_theta", *DYNAMIC_GAINS)}
    for p in problem_params:
        hi[p.gain][list(p.targets)] = np.maximum(hi[p.gain][list(p.targets)], p.high)
    n = system.n_robots
    e = system.graph.edges

    def row_sum(ct: np.ndarray) -> np.ndarray:
        s = np.zeros(n)
        np.add.at(s, e[:, 0], ct)
        np.add.at(s, e[:, 1], ct)
        return s

    omega = float(np.abs(system.formation.desired(t[:: max(1, t.size // 2000)]).omega).max())
    rates = {
        "c^x_i + 2 sum_j c~^x_ij": float((hi["c_x"] + 2 * row_sum(hi["ct_x"])).max()),
        "c^theta_i + 2 sum_j c~^theta_ij": float((hi["c_theta"] + 2 * row_sum(hi["ct_theta"])).max()),
        "omega_d sqrt(1 + c^y_i + 2 sum_j c~^y_ij)": omega * math.sqrt(max(0.0, float(
            (1 + hi["c_y"] + 2 * row_sum(hi["ct_y"])).max()))),
    }
    if system.law == "dynamic":
        rates["c^vv_i"] = float(hi["c_vv"].max())
        rates["c^omega_i"] = float(hi["c_omega"].max())
        rates["sqrt(c^vx_i)"] = float(np.sqrt(hi["c_vx"]).max())
    what, rate = max(rates.items(), key=lambda kv: kv[1])
    if h * rate > RK4_STABLE:
        raise ScenarioError(
            f"{source}: engine.step: with the gains' upper bounds the closed loop has rates up to {rate:.4g} 1/s "
            f"({what}), and h * rate = {h * rate:.3g} is beyond RK4's stability ({RK4_STABLE:g}); expected a step "
            f"<= {RK4_STABLE / rate:.3g} s or lower bounds; got step {h:g}")


def check_paper_loop(sc: Scenario, label: str) -> None:
    """Refuse a law, plant or reference of your own (issue 17): the candidates run on the fixed-step engine
    (:mod:`vsform.engine`), whose kernels hold only the paper's closed loop. Metrics of your own are no
    obstacle (the tuner measures its own objective).

    Raises
    ------
    ScenarioError
        ``LABEL: FIELD: vsform tune: ...``, naming the field (controller, plant.type, reference.type) and the key.
    """
    own = []
    if sc.controller is not None:
        own.append(("controller", "control law", sc.controller.type))
    if sc.plant.type not in registry.RESERVED[registry.PLANTS]:
        own.append(("plant.type", "plant", sc.plant.type))
    ref = getattr(sc.reference, "type", None)
    if ref not in registry.RESERVED[registry.REFERENCES]:
        own.append(("reference.type", "virtual centre", ref))
    if own:
        where, what, key = own[0]
        raise ScenarioError(
            f"{label}: {where}: vsform tune: the candidates run on the fixed-step engine, which runs only the paper's "
            f"law (16)/(36) on the robots (10)/(29) behind a unicycle or path centre; {key!r} is a {what} of your own "
            "(vsform.core.extension). Compare its settings with a sweep instead (vsform sweep; engine kind auto "
            "runs it with simulate)")


def resolve(tuning: Tuning, base: dict[str, Any], base_source: str, source: str) -> Problem:
    """A validated tuning file and its base scenario's data -> :class:`Problem` (see :func:`load_tuning`)."""
    common = _overrides(tuning.set)
    try:
        base_sc = scenario_from_dict(base, base_source, common)
    except ScenarioError as exc:
        raise ScenarioError(f"{source}: base: {exc}" if not str(exc).startswith(source) else str(exc)) from None
    resolved_base = base_sc.to_dict()
    cases: list[Case] = []
    for name, mapping in (tuning.cases or {"": {}}).items():
        ovr = tuple(common + _overrides(mapping))
        label = f"{source}: cases.{name}" if name else f"{source}: base"
        try:
            sc = scenario_from_dict(base, base_source, ovr)
        except ScenarioError as exc:
            raise ScenarioError(f"{label}: {exc}") from None
        check_paper_loop(sc, label)
        try:
            check_supported(sc)
        except ScenarioError as exc:
            raise ScenarioError(f"{label}: {exc}; the tuner simulates candidates with the fixed-step engine") from None
        first = min((float(p.time) for p in sc.perturbations), default=None)
        cases.append(Case(name, sc, ovr, first))
    first_sc = cases[0].scenario
    for c in cases[1:]:
        sc = c.scenario
        same = (sc.n_robots, sc.law, sc.duration) == (first_sc.n_robots, first_sc.law, first_sc.duration)
        if not same:
            raise ScenarioError(
                f"{source}: cases.{c.name}: every case must share the number of robots, the law and the duration "
                f"(they run as one ensemble); got {sc.n_robots} robots, {sc.law}, {sc.duration:g} s against "
                f"{first_sc.n_robots}, {first_sc.law}, {first_sc.duration:g} s")
    try:
        systems = [build_system(c.scenario) for c in cases]
    except SimulationError as exc:
        raise ScenarioError(f"{source}: base: the desired motion cannot be built: {exc}") from None
    edges = systems[0].graph.edges
    for c, s in zip(cases[1:], systems[1:], strict=True):
        if not np.array_equal(s.graph.edges, edges):
            raise ScenarioError(f"{source}: cases.{c.name}: every case must have the base's graph edges (they run as "
                                "one ensemble); this case changes them")
    params = _parameters(tuning, first_sc, edges, source)
    options = None
    for c in cases:
        _check_times(tuning, c, source)
        options = _check_engine(tuning, c, source)
    assert options is not None
    grid = output_grid(first_sc.duration, options.output_step or first_sc.output_step)
    for s in systems:
        _check_stability(params, s, options.step, source, grid)
    base_values = np.array([float(np.mean(gain_array(systems[0], p.gain)[list(p.targets)])) for p in params])
    return Problem(
        source=source, tuning=tuning, base_data=base_data_of(base, common), base_source=base_source,
        cases=tuple(cases), parameters=tuple(params), base_values=base_values, edges=np.asarray(edges),
        names=tuple(first_sc.robot_names()), options=options,
        fingerprint=_fingerprint(tuning, resolved_base), systems=tuple(systems),
    )


def base_data_of(base: dict[str, Any], overrides: Sequence[str]) -> dict[str, Any]:
    """The base scenario's data as written, with the ``set`` overrides applied (validated by the caller)."""
    return apply_overrides(base, overrides)
