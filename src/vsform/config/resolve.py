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
    from vsform.config.scenario import GeneratedFormation, Scenario


def formation_seed(sc: Scenario) -> np.random.SeedSequence:
    """The seed of a generated formation: ``formation.seed``, else the scenario's."""
    f = sc.formation
    assert f is not None  # callers check: internal use only
    return np.random.SeedSequence(f.seed if f.seed is not None else sc.seed)


def grid_rows(f: GeneratedFormation) -> int:
    """Rows of ``layout: grid``: ``formation.rows``, else round(sqrt(N)) (as ``graph.topology: grid``)."""
    return f.rows if f.rows is not None else max(1, int(round(np.sqrt(f.robots))))


def formation_places(sc: Scenario) -> np.ndarray:
    """(N, 2) the places p_i of a generated formation in the virtual centre's frame [m].

    circle: p_k = R (cos a_k, sin a_k), a_k = 2 pi (k - 1) / N, R = ``radius`` or N ``spacing`` / (2 pi);
    grid: row r = (k - 1) // C, column c = (k - 1) % C with C = ceil(N / rows), p_k = ``spacing``
    (c - (C - 1) / 2, r - (rows - 1) / 2); random: uniform in the square of side ``side`` (or ``spacing``
    sqrt(N)) centred on the VC, from the first stream of the formation's seed.
    """
    f = sc.formation
    assert f is not None  # callers check: internal use only
    n = f.robots
    if f.layout == "circle":
        radius = f.radius if f.radius is not None else n * f.spacing / (2.0 * np.pi)
        a = 2.0 * np.pi * np.arange(n) / n
        return radius * np.stack([np.cos(a), np.sin(a)], axis=1)
    if f.layout == "grid":
        rows = grid_rows(f)
        cols = -(-n // rows)
        k = np.arange(n)
        return f.spacing * np.stack([k % cols - (cols - 1) / 2.0, k // cols - (rows - 1) / 2.0], axis=1)
    side = f.side if f.side is not None else f.spacing * np.sqrt(n)
    rng = np.random.default_rng(formation_seed(sc).spawn(2)[0])
    return rng.uniform(-side / 2.0, side / 2.0, size=(n, 2))


def formation_edges(sc: Scenario, places: np.ndarray | None = None) -> np.ndarray:
    """(E, 2) 0-based edges i < j of ``formation.topology`` over the generated places, sorted; (0, 2) for
    none. ``places``: :func:`formation_places` (computed when not given; geometric needs them)."""
    f = sc.formation
    assert f is not None  # callers check: internal use only
    n = f.robots
    k = np.arange(n, dtype=np.int64)
    if f.topology == "ring":
        e = np.stack([k, (k + 1) % n], axis=1)
    elif f.topology == "grid":
        cols = -(-n // grid_rows(f))
        right = k[(k % cols < cols - 1) & (k + 1 < n)]
        up = k[k + cols < n]
        e = np.concatenate([np.stack([right, right + 1], axis=1), np.stack([up, up + cols], axis=1)])
    elif f.topology == "geometric":
        from scipy.spatial import cKDTree  # scipy's spatial index, imported where it is needed

        xy = formation_places(sc) if places is None else places
        e = cKDTree(xy).query_pairs(float(f.link_radius), output_type="ndarray")  # type: ignore[arg-type]
    else:
        return np.zeros((0, 2), dtype=np.int64)
    e = np.sort(np.asarray(e, dtype=np.int64).reshape(-1, 2), axis=1)
    return e[np.lexsort((e[:, 1], e[:, 0]))]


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
    if sc.formation is not None and sc.formation.topology is not None:
        base = [(int(i), int(j)) for i, j in formation_edges(sc).tolist()]
    else:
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


def graph_edge_arrays(sc: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """:func:`graph_edge_gains` as arrays, built without a dict of edges (O(E) in numpy, not in Python).

    Returns
    -------
    edges : (E, 2) int64, 0-based, i < j, sorted (lexicographically)
    gains : (E, 3) (ct_x, ct_y, ct_theta) of each edge

    Raises
    ------
    ScenarioError
        As :func:`graph_edge_gains`.
    """
    g = sc.graph
    n = sc.n_robots
    coupling = [g.coupling.ct_x, g.coupling.ct_y, g.coupling.ct_theta]
    if sc.formation is not None and sc.formation.topology is not None:
        base = formation_edges(sc)
    else:
        base = np.array(topology_edges(
            g.topology, n, rows=g.rows, radius=g.radius, seed=g.seed if g.seed is not None else sc.seed,
            center=sc.robot_index(g.center, "graph.center") if g.topology == "star" else 0,
        ), dtype=np.int64).reshape(-1, 2)
    key = np.sort(base[:, 0] * n + base[:, 1])
    gains = np.tile(np.array(coupling, dtype=float), (key.size, 1))
    if g.edges:  # few: merged one by one, as graph_edge_gains does
        extra: dict[int, list[float]] = {}
        for k, e in enumerate(g.edges):
            i = sc.robot_index(e.between[0], f"graph.edges[{k + 1}].between")
            j = sc.robot_index(e.between[1], f"graph.edges[{k + 1}].between")
            if i == j:
                raise ScenarioError(f"graph.edges[{k + 1}].between: an edge joins robot {i + 1} to itself")
            code = min(i, j) * n + max(i, j)
            pos = int(np.searchsorted(key, code))
            found = pos < key.size and key[pos] == code
            cur = gains[pos].tolist() if found else extra.get(code, coupling)
            new = [e.ct_x if e.ct_x is not None else cur[0], e.ct_y if e.ct_y is not None else cur[1],
                   e.ct_theta if e.ct_theta is not None else cur[2]]
            if found:
                gains[pos] = new
            else:
                extra[code] = new
        if extra:
            codes = np.array(sorted(extra), dtype=np.int64)
            at = np.searchsorted(key, codes)
            key = np.insert(key, at, codes)
            gains = np.insert(gains, at, np.array([extra[c] for c in codes.tolist()], dtype=float), axis=0)
    return np.stack([key // n, key % n], axis=1), gains.reshape(-1, 3)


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
