"""A scenario turned into numbers: the formation, the gains, the graph and the closed loop.

:class:`System` holds everything the laws need, built once from a :class:`~vsform.config.scenario.Scenario`.
:meth:`System.evaluate` is the closed loop of all robots -- desired motion (12)-(13), errors (14),
rates (15)/(33), the law (16) or (36), the model (10) or (29) -- vectorised over robots and over time,
so the ODE right-hand side and the recorded outputs are computed by the same code.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vsform.core.law import (
    DynamicGains,
    GainMatrices,
    TrackingGains,
    coupled_sums,
    formation_law,
)
from vsform.core.formation import DesiredMotion, Formation, Shape
from vsform.core.graph import Graph
from vsform.core.unicycle import dynamic_unicycle, kinematic_unicycle
from vsform.core.reference import PathReference, Reference, UnicycleReference
from vsform.config.scenario import PathCentre, Scenario, constant_value
from vsform.core.tracking import tracking_error, tracking_error_rate


@dataclass(frozen=True)
class PoseJump:
    """A perturbation: at ``time`` robot ``robot`` (0-based) jumps by (dx, dy, dtheta)."""

    time: float
    robot: int
    delta: tuple[float, float, float]


@dataclass(frozen=True)
class Evaluation:
    """The closed loop evaluated at times t for states (n_t, N, k). Arrays are (n_t, N[, ...])."""

    desired: DesiredMotion
    error: np.ndarray  # (n_t, N, 3) (xe, ye, thetae), Eq. (14)
    error_rate: np.ndarray  # (n_t, N, 3), Eq. (15)/(33)
    v: np.ndarray  # actual speed (the input of (10), the state of (29))
    omega: np.ndarray
    v_bar: np.ndarray  # nominal velocities (16)/(30)
    omega_bar: np.ndarray
    force: np.ndarray | None  # F, tau of Eq. (36) (dynamic law only)
    torque: np.ndarray | None
    derivative: np.ndarray  # (n_t, N, k) time derivative of the state


@dataclass(frozen=True)
class System:
    """Everything the closed loop needs, as arrays. Build it with :meth:`from_scenario`."""

    formation: Formation
    graph: Graph
    gains: TrackingGains
    dynamic_gains: DynamicGains
    matrices: GainMatrices
    law: str  # "kinematic" or "dynamic"
    mass: np.ndarray
    inertia: np.ndarray
    initial_state: np.ndarray  # (N, 3) kinematic or (N, 5) dynamic
    jumps: tuple[PoseJump, ...]
    names: tuple[str, ...]

    @property
    def n_robots(self) -> int:
        return self.formation.n_robots

    @property
    def state_size(self) -> int:
        return 3 if self.law == "kinematic" else 5

    @classmethod
    def from_scenario(cls, sc: Scenario, *, formation: Formation | None = None) -> System:
        """Resolve defaults, parse expressions, build the graph and the matrices (18)-(20).

        ``formation``: a :class:`Formation` already built from a scenario with the same ``reference``
        and the same robot places (an ensemble shares one; see :func:`formation_inputs`), else built here.
        """
        n = sc.n_robots
        if formation is None:
            ref: Reference
            if isinstance(sc.reference, PathCentre):
                ref = PathReference(sc.reference.x, sc.reference.y)
            else:
                start = tuple(
                    constant_value(s, f"reference.start[{k + 1}]") for k, s in enumerate(sc.reference.start)
                )
                ref = UnicycleReference(sc.reference.v, sc.reference.omega, start)  # type: ignore[arg-type]
            formation = Formation(ref, Shape([r.place for r in sc.robots]))

        def gain(name: str) -> np.ndarray:
            out = np.empty(n)
            default = getattr(sc.defaults.gains, name)
            for k, r in enumerate(sc.robots):
                val = getattr(r.gains, name)
                out[k] = val if val is not None else (default if default is not None else 1.0)
            return out

        gains = TrackingGains(gain("c_x"), gain("c_y"), gain("c_theta"))
        dyn = DynamicGains(gain("c_vx"), gain("c_vv"), gain("c_omega"))
        graph = build_graph(sc)
        if sc.tracking_only:
            graph = graph.without_coupling()
        mass = np.array([r.mass if r.mass is not None else sc.defaults.mass for r in sc.robots])
        inertia = np.array([r.inertia if r.inertia is not None else sc.defaults.inertia for r in sc.robots])
        poses = np.array(
            [[constant_value(x, f"robots[{k + 1}].pose") for x in r.pose] for k, r in enumerate(sc.robots)]
        )
        if sc.law == "dynamic":
            vel = np.array([r.velocity if r.velocity is not None else sc.defaults.velocity for r in sc.robots])
            initial = np.concatenate([poses, vel], axis=1)
        else:
            initial = poses
        jumps = tuple(
            sorted(
                (
                    PoseJump(
                        p.time,
                        sc.robot_index(p.robot, f"perturbations[{k + 1}].robot"),
                        (p.displacement[0], p.displacement[1], constant_value(p.heading)),
                    )
                    for k, p in enumerate(sc.perturbations)
                ),
                key=lambda j: j.time,
            )
        )
        return cls(
            formation=formation, graph=graph, gains=gains, dynamic_gains=dyn,
            matrices=GainMatrices.build(gains, graph), law=sc.law, mass=mass, inertia=inertia,
            initial_state=initial, jumps=jumps, names=tuple(sc.robot_names()),
        )

    def evaluate(self, t: np.ndarray, state: np.ndarray, desired: DesiredMotion | None = None) -> Evaluation:
        """The closed loop at times ``t`` (n_t,) for states ``state`` (n_t, N, k).

        Kinematic: errors (14), law (16), model (10). Dynamic: errors (14), nominal velocities (30),
        velocity errors (31), error rates (33), exact dv_bar/dt and domega_bar/dt, law (36), model (29).
        ``desired``: ``self.formation.desired(t)`` if already computed (the sampled loop computes it
        for all its sampling instants at once).
        """
        d = self.formation.desired(t) if desired is None else desired
        err = tracking_error(state[..., :3], d.x, d.y, d.theta)
        sums = coupled_sums(self.matrices, err)
        if self.law == "kinematic":
            v, omega, _, _ = formation_law(d.v, d.omega, sums)
            rate = tracking_error_rate(err, v, omega, d.v, d.omega)
            deriv = kinematic_unicycle(state, v, omega)
            return Evaluation(d, err, rate, v, omega, v, omega, None, None, deriv)
        v, omega = state[..., 3], state[..., 4]
        rate = tracking_error_rate(err, v, omega, d.v, d.omega)
        v_bar, omega_bar, force, torque = formation_law(
            d.v, d.omega, sums, dv_d=d.dv, domega_d=d.domega, rate_sums=coupled_sums(self.matrices, rate),
            xe=err[..., 0], v=v, omega=omega, gains=self.dynamic_gains, mass=self.mass, inertia=self.inertia,
        )
        assert force is not None and torque is not None
        deriv = dynamic_unicycle(state, force, torque, self.mass, self.inertia)
        return Evaluation(d, err, rate, v, omega, v_bar, omega_bar, force, torque, deriv)


def formation_inputs(sc: Scenario) -> tuple:
    """What :meth:`System.from_scenario` builds the formation from: equal tuples, equal formations."""
    return (sc.reference, tuple(r.place for r in sc.robots))


def build_graph(sc: Scenario) -> Graph:
    """The communication graph of a scenario: its topology, then its explicit edges (overriding gains)."""
    g = sc.graph
    n = sc.n_robots
    from vsform.core.graph import topology_edges

    base = topology_edges(
        g.topology, n, rows=g.rows, radius=g.radius, seed=g.seed if g.seed is not None else sc.seed,
        center=sc.robot_index(g.center, "graph.center") if g.topology == "star" else 0,
    )
    gains = {e: [g.coupling.ct_x, g.coupling.ct_y, g.coupling.ct_theta] for e in base}
    for k, e in enumerate(g.edges):
        i = sc.robot_index(e.between[0], f"graph.edges[{k + 1}].between")
        j = sc.robot_index(e.between[1], f"graph.edges[{k + 1}].between")
        if i == j:
            from vsform.errors import ScenarioError

            raise ScenarioError(f"graph.edges[{k + 1}].between: an edge joins robot {i + 1} to itself")
        key = (min(i, j), max(i, j))
        cur = gains.get(key, [g.coupling.ct_x, g.coupling.ct_y, g.coupling.ct_theta])
        gains[key] = [
            e.ct_x if e.ct_x is not None else cur[0],
            e.ct_y if e.ct_y is not None else cur[1],
            e.ct_theta if e.ct_theta is not None else cur[2],
        ]
    keys = sorted(gains)
    arr = np.array([gains[k] for k in keys]).reshape(-1, 3)
    return Graph.from_edges(n, keys, arr[:, 0], arr[:, 1], arr[:, 2])
