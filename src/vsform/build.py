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

from vsform.config.resolve import graph_edge_gains, schedule, switch_edges
from vsform.config.scenario import PathCentre, Scenario, constant_value
from vsform.core.closed_loop import PoseJump, System
from vsform.core.formation import Formation, Shape
from vsform.core.graph import Graph
from vsform.core.law import DynamicGains, GainMatrices, TrackingGains
from vsform.core.reference import PathReference, Reference, UnicycleReference
from vsform.timebase import time_key


def reference_of(sc: Scenario) -> Reference:
    """The virtual centre's trajectory: a path (45)-(46) or a unicycle (44)."""
    if isinstance(sc.reference, PathCentre):
        return PathReference(sc.reference.x, sc.reference.y)
    start = tuple(constant_value(s, f"reference.start[{k + 1}]") for k, s in enumerate(sc.reference.start))
    return UnicycleReference(sc.reference.v, sc.reference.omega, start)  # type: ignore[arg-type]


def formation_inputs(sc: Scenario) -> tuple:
    """What :func:`build_system` builds the formation from: equal tuples, equal formations."""
    return (sc.reference, tuple(r.place for r in sc.robots))


def build_graph(sc: Scenario) -> Graph:
    """The communication graph of a scenario: its topology, then its explicit edges (overriding gains)."""
    gains = graph_edge_gains(sc)
    keys = sorted(gains)
    arr = np.array([gains[k] for k in keys]).reshape(-1, 3)
    return Graph.from_edges(sc.n_robots, keys, arr[:, 0], arr[:, 1], arr[:, 2])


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
        formation = Formation(reference_of(sc), Shape([r.place for r in sc.robots]))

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
    return System(
        formation=formation, graph=graph, gains=gains, dynamic_gains=dyn,
        matrices=GainMatrices.build(gains, graph), law=sc.law, mass=mass, inertia=inertia,
        initial_state=initial, jumps=jumps, names=tuple(sc.robot_names()),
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
