"""Scenario -> core objects: the one translation from the validated schema to the paper's numbers.

:func:`build_system` resolves defaults, parses expressions, builds the graph and the matrices (18)-(20)
and returns the :class:`~vsform.core.closed_loop.System` every driver (the adaptive simulator, the
engines, the sampled-data timeline, the runtime's agents) runs; :func:`topology_of` turns the graph and
its ``network.schedule`` into the edges in force at each control instant. Nothing else reads a scenario
to make core objects.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vsform.config.extensions import make_law, make_plant, make_reference
from vsform.config.resolve import formation_places, formation_seed, graph_edge_arrays, schedule, switch_edges
from vsform.config.scenario import PathCentre, Scenario, constant_value
from vsform.core.closed_loop import PoseJump, System
from vsform.core.formation import Formation, Shape
from vsform.core.graph import Graph
from vsform.core.law import DynamicGains, GainMatrices, TrackingGains
from vsform.core.reference import PathReference, Reference, UnicycleReference
from vsform.errors import ScenarioError
from vsform.expr import number_value
from vsform.timebase import time_key


def reference_of(sc: Scenario) -> Reference:
    """The virtual centre's trajectory: a path (45)-(46), a unicycle (44), or a registered one."""
    own = make_reference(sc)  # a registered reference of the user's own (vsform.core.extension)
    if own is not None:
        return own
    if isinstance(sc.reference, PathCentre):
        return PathReference(sc.reference.x, sc.reference.y)
    start = tuple(constant_value(s, f"reference.start[{k + 1}]") for k, s in enumerate(sc.reference.start))
    return UnicycleReference(sc.reference.v, sc.reference.omega, start)  # type: ignore[arg-type]


def formation_inputs(sc: Scenario) -> tuple:
    """What :func:`build_system` builds the formation from: equal tuples, equal formations."""
    if sc.formation is not None:  # the places: the formation's keys and the seed of a random layout
        return (sc.reference, sc.formation, sc.seed if sc.formation.seed is None else None)
    return (sc.reference, tuple(r.place for r in sc.robots))


def shape_of(sc: Scenario) -> Shape:
    """The places p_i(t): the listed robots' (numbers stay numbers: no expression per robot), or the
    generated formation's array."""
    if sc.formation is not None:
        return Shape(formation_places(sc))
    return Shape([r.place for r in sc.robots])


def _constant(value: float | str, where: str) -> float:
    """:func:`constant_value`, without sympy for a plain number (the same float)."""
    num = number_value(value, where)
    return num if num is not None else constant_value(value, where)


def generated_poses(sc: Scenario, formation: Formation) -> np.ndarray:
    """(N, 3) initial poses of a generated formation: the desired poses at t = 0 (Eqs. (12)-(13)) plus a
    normal offset of standard deviations ``formation.offset``, from the second stream of its seed."""
    f = sc.formation
    assert f is not None  # callers check: internal use only
    pose = formation.start_pose()
    rng = np.random.default_rng(formation_seed(sc).spawn(2)[1])
    scale = np.array([float(s) for s in f.offset])
    if np.any(scale > 0):
        pose = pose + scale * rng.standard_normal(size=pose.shape)
    return pose


def build_graph(sc: Scenario) -> Graph:
    """The communication graph of a scenario: its topology, then its explicit edges (overriding gains).

    The edges come sorted and unique (:func:`~vsform.config.resolve.graph_edge_arrays`; the schema refuses
    an explicit edge listed twice), so the graph is made from the arrays as they are: O(E) in numpy.
    """
    edges, gains = graph_edge_arrays(sc)
    return Graph(sc.n_robots, edges, gains[:, 0].copy(), gains[:, 1].copy(), gains[:, 2].copy())


def build_system(sc: Scenario, *, formation: Formation | None = None) -> System:
    """Resolve defaults, parse expressions, build the graph and the matrices (18)-(20).

    Parameters
    ----------
    sc : the validated scenario
    formation : a :class:`Formation` already built from a scenario with the same ``reference`` and the
        same robot places (an ensemble shares one; see :func:`formation_inputs`), else built here.
    """
    n = sc.n_robots
    if formation is None:
        formation = Formation(reference_of(sc), shape_of(sc))

    def gain(name: str) -> np.ndarray:
        default = getattr(sc.defaults.gains, name)
        out = np.full(n, default if default is not None else 1.0)
        for k, r in enumerate(sc.robots):
            val = getattr(r.gains, name)
            if val is not None:
                out[k] = val
        return out

    gains = TrackingGains(gain("c_x"), gain("c_y"), gain("c_theta"))
    dyn = DynamicGains(gain("c_vx"), gain("c_vv"), gain("c_omega"))
    graph = build_graph(sc)
    if sc.tracking_only:
        graph = graph.without_coupling()
    if sc.formation is not None:  # every robot takes the defaults
        mass, inertia = np.full(n, float(sc.defaults.mass)), np.full(n, float(sc.defaults.inertia))
        poses = generated_poses(sc, formation)
        vel = np.tile(np.array(sc.defaults.velocity, dtype=float), (n, 1))
    else:
        mass = np.array([r.mass if r.mass is not None else sc.defaults.mass for r in sc.robots])
        inertia = np.array([r.inertia if r.inertia is not None else sc.defaults.inertia for r in sc.robots])
        poses = np.array(
            [[_constant(x, f"robots[{k + 1}].pose") for x in r.pose] for k, r in enumerate(sc.robots)]
        )
        vel = np.array([r.velocity if r.velocity is not None else sc.defaults.velocity for r in sc.robots])
    control, plant = make_law(sc), make_plant(sc)
    if plant is not None:
        initial = np.asarray(plant.initial_state(poses, vel), dtype=float)
        if initial.shape != (n, plant.state_size):
            raise ScenarioError(f"plant.type: the plant {sc.plant.type!r}: initial_state returned shape "
                                f"{initial.shape}; expected ({n}, {plant.state_size}) (robots, state_size)")
    else:
        initial = np.concatenate([poses, vel], axis=1) if sc.law == "dynamic" else poses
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
    return System(
        formation=formation, graph=graph, gains=gains, dynamic_gains=dyn,
        matrices=GainMatrices.build(gains, graph), law=sc.law, mass=mass, inertia=inertia,
        initial_state=initial, jumps=jumps, names=tuple(sc.robot_names()), control=control, plant=plant,
        control_key=sc.controller.type if sc.controller is not None else "",
        plant_key=sc.plant.type if plant is not None else "",
    )


@dataclass(frozen=True)
class Topology:
    """The union of every graph a run uses, and which of its edges exist at each control instant.

    Attributes
    ----------
    edges : (E, 2) 0-based, i < j, sorted
    gains : (E, 3) (c~^x, c~^y, c~^theta) of each edge
    mode : (n_c,) index into ``active`` of the graph in force at each control instant
    active : (n_modes, E) bool: edges of the base graph (mode 0) and of each schedule entry
    """

    edges: np.ndarray
    gains: np.ndarray
    mode: np.ndarray
    active: np.ndarray


def topology_of(sc: Scenario, graph_edges: np.ndarray, graph_gains: np.ndarray, control_t: np.ndarray) -> Topology:
    """The base graph (edges and gains of ``System.graph``) and the ``network.schedule`` as a :class:`Topology`.

    An edge of a schedule entry that is in the base graph keeps its gains; a new one takes
    ``graph.coupling`` (zero under ``tracking_only``).
    """
    switches = schedule(sc)
    gains: dict[tuple[int, int], np.ndarray] = {
        (int(a), int(b)): np.asarray(g, dtype=float)
        for (a, b), g in zip(graph_edges.tolist(), graph_gains, strict=True)
    }
    scale = 0.0 if sc.tracking_only else 1.0
    default = scale * np.array([sc.graph.coupling.ct_x, sc.graph.coupling.ct_y, sc.graph.coupling.ct_theta])
    modes: list[set[tuple[int, int]]] = [set(gains)]
    for k, sw in enumerate(switches):
        es = switch_edges(sc, sw, k)
        for e in es:
            gains.setdefault(e, default)
        modes.append(es)
    union = sorted(gains)
    pos = {e: k for k, e in enumerate(union)}
    active = np.zeros((len(modes), len(union)), dtype=bool)
    for m, es in enumerate(modes):
        active[m, [pos[e] for e in es]] = True
    times = time_key(np.array([s.time for s in switches], dtype=float))
    mode = np.searchsorted(times, time_key(control_t), side="right")
    return Topology(np.array(union, dtype=np.int64).reshape(-1, 2),
                    np.array([gains[e] for e in union], dtype=float).reshape(-1, 3), mode, active)
