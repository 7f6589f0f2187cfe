"""An ensemble: B scenarios of one structure (same N, same law, same graph edges) as arrays.

What may differ between members: tracking gains, coupling gains on the shared edges, dynamic gains,
masses and inertias, initial states, perturbations, and the formation (virtual centre and shape); members
with equal formations share one evaluation of the virtual centre. A single scenario is an ensemble of
one. Large formations (10^4-10^5 robots) are built from arrays directly (:func:`large_formation`),
without a :class:`~vsform.config.scenario.Scenario` per robot.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sps

from vsform.build import build_system, formation_inputs
from vsform.config.scenario import Scenario
from vsform.core.closed_loop import System
from vsform.core.formation import Shape
from vsform.core.graph import Graph
from vsform.core.law import DynamicGains, GainMatrices, TrackingGains
from vsform.core.reference import Reference, UnicycleReference
from vsform.errors import ScenarioError, short_repr


@dataclass(frozen=True)
class FormationSpec:
    """A virtual centre and the robots' places: constant ``places`` (N, 2) [m], or a time-varying ``shape``."""

    reference: Reference
    places: np.ndarray | None = None
    shape: Shape | None = None

    @property
    def n_robots(self) -> int:
        return len(self.places) if self.places is not None else self.shape.n_robots  # type: ignore[union-attr]


@dataclass(frozen=True)
class Jump:
    """At ``time`` [s] robot ``robot`` (0-based) of member ``member`` jumps by ``delta`` = (dx, dy, dtheta)."""

    time: float
    member: int
    robot: int
    delta: tuple[float, float, float]


@dataclass(frozen=True)
class Ensemble:
    """B members of one structure, as the arrays of :mod:`vsform.engine.kernels`.

    Attributes
    ----------
    law : 'kinematic' or 'dynamic'
    duration, output_step : [s], shared by the members
    formations : the distinct formations; ``form_of`` (B,) maps each member to one
    indptr, indices : CSR pattern of the matrices (18)-(20), diagonal included, shared
    coupling : (B, 3, nnz) entries of C^x, C^y, C^theta on the pattern
    dynamic_gains : (B, 3, N) c^vx, c^vv, c^omega of Eq. (36)
    mass, inertia : (B, N) [kg], [kg m^2]
    initial_state : (B, N, K)
    jumps : the perturbations of all members, in time order
    systems : the members as :class:`~vsform.core.closed_loop.System` when built from scenarios (for results)
    """

    law: str
    duration: float
    output_step: float
    formations: tuple[FormationSpec, ...]
    form_of: np.ndarray
    indptr: np.ndarray
    indices: np.ndarray
    coupling: np.ndarray
    dynamic_gains: np.ndarray
    mass: np.ndarray
    inertia: np.ndarray
    initial_state: np.ndarray
    jumps: tuple[Jump, ...] = ()
    min_speed: float = 1e-9
    systems: tuple[System, ...] | None = None

    @property
    def n_members(self) -> int:
        return int(self.initial_state.shape[0])

    @property
    def n_robots(self) -> int:
        return int(self.initial_state.shape[1])

    @property
    def state_size(self) -> int:
        return int(self.initial_state.shape[2])

    @property
    def nnz(self) -> int:
        return int(self.indices.size)

    def nbytes(self) -> int:
        """Memory held by the ensemble's arrays [bytes]: O(B (N + E))."""
        arrays = (self.form_of, self.indptr, self.indices, self.coupling, self.dynamic_gains, self.mass,
                  self.inertia, self.initial_state)
        return int(sum(a.nbytes for a in arrays))

    # ----------------------------------------------------------------------------------------------
    @classmethod
    def from_systems(cls, systems: Sequence[System], duration: float, output_step: float) -> Ensemble:
        """Members from systems that share N, the law and the graph's edges (gains may differ)."""
        if not systems:
            raise ScenarioError("ensemble: expected at least one scenario; got none")
        first = systems[0]
        n, law = first.n_robots, first.law
        indptr, indices = csr_pattern(first.graph)
        keys: dict[tuple, int] = {}
        formations: list[FormationSpec] = []
        form_of = np.empty(len(systems), dtype=np.int64)
        coupling = np.empty((len(systems), 3, indices.size))
        key_of: dict[int, tuple] = {}  # members built on one Formation object share its key
        for b, s in enumerate(systems):
            if s.n_robots != n or s.law != law:
                raise ScenarioError(
                    f"ensemble: member {b + 1} has {s.n_robots} robots and the {s.law} law; member 1 has "
                    f"{n} robots and the {law} law (an ensemble shares its structure)"
                )
            if not np.array_equal(s.graph.edges, first.graph.edges):
                raise ScenarioError(
                    f"ensemble: member {b + 1} has other graph edges than member 1 (an ensemble shares its "
                    "graph; the gains on it may differ)"
                )
            key = key_of.get(id(s.formation))
            if key is None:
                key = key_of[id(s.formation)] = formation_key(s)
            if key not in keys:
                keys[key] = len(formations)
                shape = s.formation.shape
                places = np.array(shape(np.zeros(1))[0, 0]) if shape.is_constant else None
                formations.append(FormationSpec(s.formation.reference, places, None if shape.is_constant else shape))
            form_of[b] = keys[key]
            coupling[b] = pattern_values(s.matrices, indptr, indices)
        jumps = sorted(
            (Jump(j.time, b, j.robot, j.delta) for b, s in enumerate(systems) for j in s.jumps),
            key=lambda j: (j.time, j.member),
        )
        dg = [s.dynamic_gains for s in systems]
        return cls(
            law=law, duration=float(duration), output_step=float(output_step), formations=tuple(formations),
            form_of=form_of, indptr=indptr, indices=indices, coupling=coupling,
            dynamic_gains=np.array([[d.c_vx, d.c_vv, d.c_omega] for d in dg], dtype=float).reshape(-1, 3, n),
            mass=np.array([s.mass for s in systems], dtype=float).reshape(-1, n),
            inertia=np.array([s.inertia for s in systems], dtype=float).reshape(-1, n),
            initial_state=np.array([s.initial_state for s in systems], dtype=float),
            jumps=tuple(jumps), min_speed=first.formation.min_speed, systems=tuple(systems),
        )

    @classmethod
    def from_scenarios(cls, scenarios: Sequence[Scenario]) -> Ensemble:
        """Members from scenarios of one structure (same N, law, graph edges, duration and output step).

        Raises
        ------
        ScenarioError
            If a scenario uses a key the engine does not implement (:func:`unsupported_features`, naming
            the scenario and the key), or the members do not share their structure.
        """
        if not scenarios:
            raise ScenarioError("ensemble: expected at least one scenario; got none")
        for b, sc in enumerate(scenarios):
            check_supported(sc, b if len(scenarios) > 1 else None)
        d, o = scenarios[0].duration, scenarios[0].output_step
        for b, sc in enumerate(scenarios):
            if sc.duration != d or sc.output_step != o:
                raise ScenarioError(
                    f"ensemble: member {b + 1} has duration {sc.duration:g} s and output_step "
                    f"{sc.output_step:g} s; member 1 has {d:g} s and {o:g} s"
                )
        shared: dict[tuple, System] = {}
        systems = []
        for sc in scenarios:
            key = formation_inputs(sc)
            first = shared.get(key)
            systems.append(build_system(sc, formation=first.formation if first is not None else None))
            shared.setdefault(key, systems[-1])
        return cls.from_systems(systems, d, o)

    @classmethod
    def from_arrays(
        cls,
        *,
        law: str,
        reference: Reference,
        places: np.ndarray,
        graph: Graph,
        gains: TrackingGains,
        initial_state: np.ndarray,
        duration: float,
        output_step: float,
        dynamic_gains: DynamicGains | None = None,
        mass: np.ndarray | None = None,
        inertia: np.ndarray | None = None,
        jumps: Sequence[Jump] = (),
    ) -> Ensemble:
        """One member from arrays: constant places (N, 2), the graph, the gains, the initial state (N, K)."""
        places = np.asarray(places, dtype=float)
        n = len(places)
        k = 3 if law == "kinematic" else 5
        z0 = np.asarray(initial_state, dtype=float)
        if law not in ("kinematic", "dynamic") or places.shape != (n, 2) or z0.shape != (n, k):
            raise ScenarioError(
                f"ensemble: expected law 'kinematic' or 'dynamic', places (N, 2) and an initial state (N, {k}); "
                f"got {law!r}, {places.shape} and {z0.shape}"
            )
        indptr, indices = csr_pattern(graph)
        coupling = pattern_values(GainMatrices.build(gains, graph), indptr, indices)
        one = np.ones(n)
        dg = dynamic_gains if dynamic_gains is not None else DynamicGains(one, one, one)
        return cls(
            law=law, duration=float(duration), output_step=float(output_step),
            formations=(FormationSpec(reference, places),), form_of=np.zeros(1, dtype=np.int64),
            indptr=indptr, indices=indices, coupling=coupling[None],
            dynamic_gains=np.array([[dg.c_vx, dg.c_vv, dg.c_omega]], dtype=float).reshape(1, 3, n),
            mass=(one if mass is None else np.asarray(mass, dtype=float)).reshape(1, n),
            inertia=(one if inertia is None else np.asarray(inertia, dtype=float)).reshape(1, n),
            initial_state=z0[None], jumps=tuple(sorted(jumps, key=lambda j: j.time)),
        )


ENGINE_SCENARIO_KEYS = frozenset(
    {"name", "description", "seed", "duration", "output_step", "law", "tracking_only", "reference", "defaults",
     "robots", "graph", "perturbations", "integrator", "metrics", "formation"}
)
"""Keys of :class:`~vsform.config.scenario.Scenario` the engine implements (``integrator``: the adaptive solver's
settings, replaced by the engine's own step; ``seed``: where the graph draws from it; ``metrics``: run metrics
of your own, computed from a run's outputs, which leave the dynamics as they are). Any other key must keep
its default (``plant``: the ideal plant without mass or inertia of its own; ``reference``: a unicycle (44) or
a path (45)-(46), not a registered one)."""
ENGINE_ROBOT_KEYS = frozenset({"name", "pose", "place", "gains", "mass", "inertia", "velocity"})
"""Keys of a robot (and of ``defaults``) the engine implements; any other must keep its default."""

_WHAT = {
    "sample_period": "the sampled-data loop (the law held over sample_period, vsform.realistic)",
    "sensing": "localisation models (vsform.realistic)",
    "actuation": "actuation models (vsform.realistic)",
    "network": "imperfect communication (vsform.sim.network)",
    "leader_follower": "the leader-follower baseline (vsform.sim.baselines)",
    "profile": "robot profiles (wheel limits, steppers; vsform.realistic)",
    "plant": "a plant other than the ideal model (10)/(29) with the law's own mass and inertia",
    "controller": "a control law of your own (vsform.core.extension; run it with the adaptive or sampled path)",
    "registered plant": "a plant of your own (vsform.core.extension; run it with the adaptive or sampled path)",
    "registered reference": "a virtual centre of your own (vsform.core.reference.Reference: members would share "
                            "one centre whatever its parameters; run it with the adaptive or sampled path)",
}


def _changed(model: Any, keys: frozenset[str], prefix: str) -> list[tuple[str, str, Any]]:
    out = []
    for name, f in type(model).model_fields.items():
        value = getattr(model, name)
        if name not in keys and value != f.get_default(call_default_factory=True):
            out.append((prefix + name, name, value))
    return out


def unsupported_features(sc: Scenario) -> list[tuple[str, str, Any]]:
    """Every key of ``sc`` the fixed-step engine does not implement: (field path, what it is, its value).

    Empty when the engine simulates ``sc`` exactly as :func:`vsform.sim.integrate.simulate` would (up to the
    integration error). The engine implements the continuous closed loop (16)/(36) with (10)/(29): not
    ``sample_period``, ``sensing``, ``actuation``, ``network``, ``leader_follower``, robot profiles,
    ``plant: mujoco`` or a plant mass/inertia of its own, nor any key added to the schema later that it
    has not learnt (keys outside :data:`ENGINE_SCENARIO_KEYS`, :data:`ENGINE_ROBOT_KEYS` that are set).
    Nor the extension points of :mod:`vsform.core.extension` (issue 17): a ``controller`` of your own, a
    registered ``plant.type`` or ``reference.type`` -- its kernels run only the paper's law (16)/(36).
    """
    found = _changed(sc, ENGINE_SCENARIO_KEYS | {"plant"}, "")
    ref_type = getattr(sc.reference, "type", None)
    if ref_type not in ("unicycle", "path"):  # a registered Reference (vsform.registry)
        found.append(("reference.type", "registered reference", ref_type))
    plant = sc.plant
    if plant.type != "ideal":
        found.append(("plant.type", "plant" if plant.type == "mujoco" else "registered plant", plant.type))
    found += [(path, "plant", value) for path, _, value in _changed(plant, frozenset({"type"}), "plant.")]
    found += _changed(sc.defaults, ENGINE_ROBOT_KEYS - {"name", "pose", "place"}, "defaults.")
    for k, r in enumerate(sc.robots):
        found += _changed(r, ENGINE_ROBOT_KEYS, f"robots[{k + 1}].")
    return [(path, _WHAT.get(name, "this key"), value) for path, name, value in found]


def check_supported(sc: Scenario, member: int | None = None) -> None:
    """Raise a :class:`~vsform.errors.ScenarioError` naming the scenario (and 0-based ``member``) and the
    first key of :func:`unsupported_features`; nothing when the engine implements the whole scenario."""
    bad = unsupported_features(sc)
    if not bad:
        return
    path, what, value = bad[0]
    more = f" (and {', '.join(p for p, _, _ in bad[1:])})" if len(bad) > 1 else ""
    who = f"scenario {sc.name!r}" + (f" (member {member + 1})" if member is not None else "")
    shown = value.model_dump(mode="json", exclude_defaults=True) if hasattr(value, "model_dump") else value
    raise ScenarioError(
        f"engine: {who}: {path}{more}: the fixed-step engine does not implement {what}; got {short_repr(shown)}. "
        "Run this scenario with vsform.simulate(scenario) (in a sweep: engine kind auto or adaptive)"
    )


def formation_key(system: System) -> tuple:
    """What makes two systems' desired motions equal: the virtual centre and the places, by the shape's own
    key (:meth:`vsform.core.formation.Shape.key`: the constant coordinates' values and the other coordinates'
    expressions; O(N) in numpy, no function per robot)."""
    f = system.formation
    return (type(f.reference).__name__, f.reference.describe(), f.shape.key())


def csr_pattern(graph: Graph) -> tuple[np.ndarray, np.ndarray]:
    """CSR pattern (indptr, indices) of the matrices (18)-(20): the diagonal and every edge, both ways."""
    n = graph.n_robots
    e = graph.edges
    rows = np.concatenate([np.arange(n), e[:, 0], e[:, 1]])
    cols = np.concatenate([np.arange(n), e[:, 1], e[:, 0]])
    pat = sps.csr_matrix((np.ones(rows.size), (rows, cols)), shape=(n, n))
    pat.sort_indices()
    return pat.indptr.astype(np.int64), pat.indices.astype(np.int32)  # int32: less memory traffic


def pattern_values(C: GainMatrices, indptr: np.ndarray, indices: np.ndarray) -> np.ndarray:
    """The entries of C^x, C^y, C^theta (Eqs. (18)-(20)) on a CSR pattern: (3, nnz)."""
    n = indptr.size - 1
    rows = np.repeat(np.arange(n, dtype=np.int64), np.diff(indptr))
    want = rows * n + indices
    out = np.zeros((3, indices.size))
    for k, M in enumerate((C.C_x, C.C_y, C.C_theta)):
        m = M.tocoo()
        keys = m.row.astype(np.int64) * n + m.col.astype(np.int64)
        order = np.argsort(keys)
        keys, data = keys[order], m.data[order]
        pos = np.clip(np.searchsorted(keys, want), 0, max(keys.size - 1, 0))
        hit = keys.size > 0
        if hit:
            found = keys[pos] == want
            out[k, found] = data[pos[found]]
            missing = np.setdiff1d(keys[data != 0], want[found])
            if missing.size:
                raise ValueError("a gain matrix has entries outside the graph's pattern")
    return out


def large_formation(
    n_robots: int,
    topology: str = "ring",
    *,
    law: str = "kinematic",
    duration: float = 10.0,
    output_step: float = 1.0,
    spacing: float = 1.0,
    degree: float = 6.0,
    seed: int = 0,
) -> Ensemble:
    """A large formation for studies of scale: N robots behind a slowly turning unicycle virtual centre.

    Places: a square grid of pitch ``spacing`` [m] ('ring', 'grid'), or uniform in a square of the same
    area ('random_geometric', edges between places closer than the radius that gives mean ``degree``).
    Graph 'ring' joins robots in index (row-major) order. The VC is Eq. (44) with v = 5 m/s and
    omega = 0.02 sin(0.2 t) rad/s (slow enough that no desired speed vanishes over a formation of
    10^5 robots). Gains are not 1. Initial poses: desired poses at t = 0 plus a seeded offset.
    """
    if n_robots < 3:
        raise ScenarioError(f"large_formation: expected at least 3 robots; got {n_robots}")
    rng = np.random.default_rng(seed)
    cols = int(np.ceil(np.sqrt(n_robots)))
    if topology in ("ring", "grid"):
        if topology == "grid":
            rows = max(1, int(np.floor(np.sqrt(n_robots))))
            while n_robots % rows:
                rows -= 1
            cols = n_robots // rows
        k = np.arange(n_robots)
        places = spacing * np.stack([k % cols - (cols - 1) / 2.0, k // cols - (n_robots // cols) / 2.0], axis=1)
        if topology == "ring":
            edges = np.stack([k, (k + 1) % n_robots], axis=1)
        else:
            i, j = k // cols, k % cols
            right = k[j < cols - 1]
            up = k[i < rows - 1]
            edges = np.concatenate([np.stack([right, right + 1], 1), np.stack([up, up + cols], 1)])
    elif topology == "random_geometric":
        from scipy.spatial import cKDTree

        side = spacing * np.sqrt(n_robots)
        places = rng.uniform(-side / 2, side / 2, size=(n_robots, 2))
        radius = side * np.sqrt(degree / (np.pi * n_robots))
        edges = cKDTree(places).query_pairs(radius, output_type="ndarray")
    else:
        raise ScenarioError(f"large_formation: topology must be ring, grid or random_geometric; got {topology!r}")
    edges = np.sort(edges, axis=1)
    n_e = len(edges)
    graph = Graph(n_robots, edges.astype(np.int64), np.full(n_e, 1.2), np.full(n_e, 0.9), np.full(n_e, 0.5))
    gains = TrackingGains(np.full(n_robots, 1.5), np.full(n_robots, 2.0), np.full(n_robots, 0.8))
    ref = UnicycleReference(5.0, "0.02*sin(0.2*t)", (0.0, 0.0, 0.0))
    sample = ref.sample(np.zeros(1))
    c, s = np.cos(sample.theta[0, 0]), np.sin(sample.theta[0, 0])
    x_d = sample.pos[0, 0, 0] + c * places[:, 0] - s * places[:, 1]
    y_d = sample.pos[0, 0, 1] + s * places[:, 0] + c * places[:, 1]
    pose = np.stack([x_d, y_d, np.full(n_robots, sample.theta[0, 0])], axis=1)
    pose = pose + rng.normal(scale=[0.5, 0.5, 0.2], size=(n_robots, 3))
    if law == "dynamic":
        state = np.concatenate([pose, np.zeros((n_robots, 2))], axis=1)
        dyn = DynamicGains(np.full(n_robots, 3.0), np.full(n_robots, 4.0), np.full(n_robots, 5.0))
        return Ensemble.from_arrays(law=law, reference=ref, places=places, graph=graph, gains=gains,
                                    initial_state=state, duration=duration, output_step=output_step,
                                    dynamic_gains=dyn, mass=np.full(n_robots, 1.7), inertia=np.full(n_robots, 0.3))
    return Ensemble.from_arrays(law=law, reference=ref, places=places, graph=graph, gains=gains,
                                initial_state=pose, duration=duration, output_step=output_step)
