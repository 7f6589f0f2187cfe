"""A validated scenario read as the laws need it: the graph's edges and gains, its schedule, each
robot's leader and the directed links of the law.

These functions only read the schema (they are what the cross-field validators and :mod:`vsform.build`
share, so that the graph of a scenario is resolved in one place); they hold no state and run nothing.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from vsform.core.graph import Links, both_directions, topology_edges
from vsform.errors import ScenarioError

if TYPE_CHECKING:
    from vsform.config.network import GraphSwitch, LinkChannel, LinkFailure
    from vsform.config.scenario import Scenario


def graph_edge_gains(sc: Scenario) -> dict[tuple[int, int], list[float]]:
    """The communication graph: its named topology, then its explicit edges (overriding gains).

    Returns
    -------
    ``{(i, j): [ct_x, ct_y, ct_theta]}`` with 0-based ``i < j``, in the order of insertion (topology
    edges first); :func:`vsform.build.build_graph` sorts them.

    Raises
    ------
    ScenarioError
        An edge naming an unknown robot, or joining a robot to itself.
    """
    g = sc.graph
    base = topology_edges(
        g.topology, sc.n_robots, rows=g.rows, radius=g.radius, seed=g.seed if g.seed is not None else sc.seed,
        center=sc.robot_index(g.center, "graph.center") if g.topology == "star" else 0,
    )
    gains = {e: [g.coupling.ct_x, g.coupling.ct_y, g.coupling.ct_theta] for e in base}
    for k, e in enumerate(g.edges):
        i = sc.robot_index(e.between[0], f"graph.edges[{k + 1}].between")
        j = sc.robot_index(e.between[1], f"graph.edges[{k + 1}].between")
        if i == j:
            raise ScenarioError(f"graph.edges[{k + 1}].between: an edge joins robot {i + 1} to itself")
        key = (min(i, j), max(i, j))
        cur = gains.get(key, [g.coupling.ct_x, g.coupling.ct_y, g.coupling.ct_theta])
        gains[key] = [
            e.ct_x if e.ct_x is not None else cur[0],
            e.ct_y if e.ct_y is not None else cur[1],
            e.ct_theta if e.ct_theta is not None else cur[2],
        ]
    return gains


def schedule(sc: Scenario) -> list[GraphSwitch]:
    """The entries of ``network.schedule`` in time order (empty without a network)."""
    return sorted(sc.network.schedule, key=lambda s: s.time) if sc.network is not None else []


def switch_edges(sc: Scenario, sw: GraphSwitch, k: int) -> set[tuple[int, int]]:
    """The undirected edges (0-based, i < j) of schedule entry ``sw`` (the k-th in time order, 0-based)."""
    center = sc.robot_index(sw.center, f"network.schedule[{k + 1}].center") if sw.topology == "star" else 0
    es: set[tuple[int, int]] = set()
    for a, b in topology_edges(sw.topology, sc.n_robots, rows=sw.rows, radius=sw.radius,
                               seed=sw.seed if sw.seed is not None else sc.seed, center=center):
        es.add((min(int(a), int(b)), max(int(a), int(b))))
    for m, pair in enumerate(sw.edges):
        i, j = (sc.robot_index(r, f"network.schedule[{k + 1}].edges[{m + 1}]") for r in pair)
        es.add((min(i, j), max(i, j)))
    return es


def leader_of(sc: Scenario) -> np.ndarray:
    """(N,) each robot's leader (0-based), -1 for a leader, under ``leader_follower``.

    Raises
    ------
    ValueError
        A leader list of the wrong length, or robots leading each other in a cycle.
    """
    lf = sc.leader_follower
    assert lf is not None  # callers check: internal use only
    n = sc.n_robots
    if lf.leaders is None:
        top = sc.robot_index(lf.leader, "leader_follower.leader")
        out = np.full(n, top, dtype=np.int64)
        out[top] = -1
        return out
    if len(lf.leaders) != n:
        raise ValueError(f"leader_follower.leaders: expected one entry per robot ({n}); got {len(lf.leaders)}")
    out = np.array([-1 if r is None else sc.robot_index(r, f"leader_follower.leaders[{k + 1}]")
                    for k, r in enumerate(lf.leaders)], dtype=np.int64)
    for k in range(n):
        seen = {k}
        j = int(out[k])
        while j >= 0:
            if j in seen:
                raise ValueError(f"leader_follower.leaders[{k + 1}]: robots may not lead each other in a cycle; "
                                 f"robot {k + 1} is its own leader through {sorted(s + 1 for s in seen)}")
            seen.add(j)
            j = int(out[j])
    return out


def levels_of(leaders: np.ndarray) -> tuple[np.ndarray, ...]:
    """Robots by depth in the leader tree: leaders first, then their followers, and so on."""
    depth = np.zeros(leaders.size, dtype=np.int64)
    for k in range(leaders.size):
        j, dep = int(leaders[k]), 0
        while j >= 0:
            dep += 1
            j = int(leaders[j])
        depth[k] = dep
    return tuple(np.flatnonzero(depth == d) for d in range(int(depth.max(initial=0)) + 1))


def selected_pairs(sc: Scenario, item: LinkChannel | LinkFailure, where: str) -> list[tuple[int, int]]:
    """The directed (sender, receiver) pairs, 0-based, that a ``network.links`` or ``failures`` item names."""
    if item.between is not None:
        i, j = (sc.robot_index(r, f"{where}.between") for r in item.between)
        if i == j:
            raise ValueError(f"{where}.between: expected two different robots; got robot {i + 1} twice")
        return [(i, j), (j, i)]
    i = sc.robot_index(item.sender, f"{where}.sender")
    j = sc.robot_index(item.receiver, f"{where}.receiver")
    if i == j:
        raise ValueError(f"{where}: expected two different robots; got robot {i + 1} as sender and receiver")
    return [(i, j)]


def directed_links(sc: Scenario) -> Links:
    """Every directed link a scenario's law uses: both directions of each edge of the graph and of its
    schedule (coupled law), or leader -> follower (``leader_follower``), in the order
    :func:`vsform.build.topology_of` gives the edges (sorted union)."""
    if sc.leader_follower is not None:
        leaders = leader_of(sc)
        followers = np.flatnonzero(leaders >= 0)
        return Links(leaders[followers].astype(np.int64), followers.astype(np.int64))
    edges = set(graph_edge_gains(sc))
    for k, sw in enumerate(schedule(sc)):
        edges |= switch_edges(sc, sw, k)
    return both_directions(np.array(sorted(edges), dtype=np.int64).reshape(-1, 2))
