"""Communication graph with mutual-coupling gains, and the gain matrices (18)-(20).

The graph is undirected: an edge {i, j} carries the coupling gains ct_x, ct_y, ct_theta (c-tilde in the
paper), equal in both directions, as Theorems 3.1 and 3.2 require. Robots are numbered 0..N-1 in code and
1..N in files and messages.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import networkx as nx
import numpy as np
import scipy.sparse as sps
from numpy.typing import ArrayLike

from vsform.errors import ScenarioError

TOPOLOGIES = ("none", "path", "ring", "complete", "star", "grid", "random_geometric")


@dataclass(frozen=True)
class Graph:
    """An undirected communication graph with per-edge coupling gains.

    Attributes
    ----------
    n_robots : int
    edges : (E, 2) int array of robot indices (0-based), i < j, no duplicates
    ct_x, ct_y, ct_theta : (E,) coupling gains c-tilde^x_ij, c-tilde^y_ij, c-tilde^theta_ij (>= 0)
    """

    n_robots: int
    edges: np.ndarray
    ct_x: np.ndarray
    ct_y: np.ndarray
    ct_theta: np.ndarray
    _laplacians: dict = field(default_factory=dict, compare=False, repr=False)

    @classmethod
    def from_edges(
        cls,
        n_robots: int,
        edges: Sequence[tuple[int, int]],
        ct_x: ArrayLike,
        ct_y: ArrayLike,
        ct_theta: ArrayLike,
    ) -> Graph:
        """Build a graph from 0-based edges and gains (scalars apply to every edge)."""
        e = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
        n_e = len(e)
        if n_e and (e.min() < 0 or e.max() >= n_robots):
            raise ScenarioError(f"graph.edges: robot numbers must be in 1..{n_robots}; got {(e + 1).tolist()}")
        if np.any(e[:, 0] == e[:, 1]):
            raise ScenarioError("graph.edges: an edge joins a robot to itself")
        e = np.sort(e, axis=1)
        if len({tuple(r) for r in e.tolist()}) != n_e:
            raise ScenarioError("graph.edges: an edge is listed twice")
        gx, gy, gt = (np.broadcast_to(np.asarray(g, dtype=float), (n_e,)).copy() for g in (ct_x, ct_y, ct_theta))
        return cls(n_robots, e, gx, gy, gt)

    @classmethod
    def topology(
        cls,
        name: str,
        n_robots: int,
        ct_x: float,
        ct_y: float,
        ct_theta: float,
        *,
        rows: int | None = None,
        radius: float = 0.3,
        seed: int = 0,
        center: int = 0,
    ) -> Graph:
        """A named topology: none, path, ring, complete, star (hub ``center``), grid (``rows`` rows),
        random_geometric (unit square, ``radius``, ``seed``), all with the same gains on every edge."""
        edges = topology_edges(name, n_robots, rows=rows, radius=radius, seed=seed, center=center)
        return cls.from_edges(n_robots, edges, ct_x, ct_y, ct_theta)

    @property
    def n_edges(self) -> int:
        return len(self.edges)

    def to_networkx(self) -> nx.Graph:
        g = nx.Graph()
        g.add_nodes_from(range(self.n_robots))
        for (i, j), a, b, c in zip(self.edges.tolist(), self.ct_x, self.ct_y, self.ct_theta, strict=True):
            g.add_edge(i, j, ct_x=a, ct_y=b, ct_theta=c)
        return g

    def active(self, kind: str = "any") -> np.ndarray:
        """Mask of edges that couple anything (``kind='any'``) or the given gain ('x', 'y', 'theta')."""
        if kind == "any":
            return (self.ct_x != 0) | (self.ct_y != 0) | (self.ct_theta != 0)
        return getattr(self, f"ct_{kind}") != 0

    def is_connected(self) -> bool:
        """Whether the graph of the edges that carry a nonzero coupling is connected."""
        g = nx.Graph()
        g.add_nodes_from(range(self.n_robots))
        g.add_edges_from(self.edges[self.active()].tolist())
        return nx.is_connected(g)

    def neighbours(self, i: int) -> list[int]:
        """Neighbours j of robot i (0-based) over edges with any nonzero coupling."""
        e = self.edges[self.active()]
        return sorted(set(e[e[:, 0] == i, 1].tolist()) | set(e[e[:, 1] == i, 0].tolist()))

    def laplacian(self, kind: str) -> sps.csr_matrix:
        """Weighted Laplacian L of the gains ct_kind: L_ii = sum_j ct_ij, L_ij = -ct_ij (sparse)."""
        if kind not in self._laplacians:
            w = getattr(self, f"ct_{kind}")
            i, j = self.edges[:, 0], self.edges[:, 1]
            n = self.n_robots
            a = sps.coo_matrix((np.concatenate([w, w]), (np.concatenate([i, j]), np.concatenate([j, i]))),
                               shape=(n, n)).tocsr()
            deg = np.asarray(a.sum(axis=1)).ravel()
            self._laplacians[kind] = (sps.diags(deg) - a).tocsr()
        return self._laplacians[kind]

    def gain_matrix(self, c: np.ndarray, kind: str) -> sps.csr_matrix:
        """Matrices (18)-(20): C_ii = c_i + sum_{j in N_i} ct_ij, C_ij = -ct_ij for i != j.

        Parameters
        ----------
        c : (N,) tracking gains c^kind_i
        kind : 'x', 'y' or 'theta'
        """
        return (sps.diags(np.asarray(c, dtype=float)) + self.laplacian(kind)).tocsr()

    def without_coupling(self) -> Graph:
        """The same edges with all coupling gains zero (tracking only)."""
        z = np.zeros(self.n_edges)
        return Graph(self.n_robots, self.edges.copy(), z, z.copy(), z.copy())


def topology_edges(
    name: str, n: int, *, rows: int | None = None, radius: float = 0.3, seed: int = 0, center: int = 0
) -> list[tuple[int, int]]:
    """0-based edges of a named topology on n robots (see :meth:`Graph.topology`)."""
    if name == "none":
        return []
    if name == "path":
        g = nx.path_graph(n)
    elif name == "ring":
        if n < 3:
            raise ScenarioError(f"graph.topology: a ring needs at least 3 robots; got {n}")
        g = nx.cycle_graph(n)
    elif name == "complete":
        g = nx.complete_graph(n)
    elif name == "star":
        if not 0 <= center < n:
            raise ScenarioError(f"graph.center: expected a robot in 1..{n}; got {center + 1}")
        g = nx.relabel_nodes(nx.star_graph(n - 1), {0: center, center: 0}) if n > 1 else nx.empty_graph(1)
    elif name == "grid":
        r = rows if rows is not None else max(1, int(round(np.sqrt(n))))
        if r <= 0 or n % r:
            raise ScenarioError(f"graph.rows: {n} robots do not fill a grid of {r} rows")
        g = nx.convert_node_labels_to_integers(nx.grid_2d_graph(r, n // r), ordering="sorted")
    elif name == "random_geometric":
        g = nx.random_geometric_graph(n, radius, seed=seed)
    else:
        raise ScenarioError(f"graph.topology: expected one of {', '.join(TOPOLOGIES)}; got {name!r}")
    return [(min(i, j), max(i, j)) for i, j in g.edges()]


@dataclass(frozen=True)
class Links:
    """Directed links: link l carries robot ``sender[l]``'s messages to robot ``receiver[l]`` (0-based)."""

    sender: np.ndarray
    receiver: np.ndarray

    @property
    def n_links(self) -> int:
        return int(self.sender.size)

    def pairs(self) -> np.ndarray:
        """(L, 2) (sender, receiver)."""
        return np.stack([self.sender, self.receiver], axis=-1).reshape(-1, 2)

    def index(self) -> dict[tuple[int, int], int]:
        return {(int(a), int(b)): k for k, (a, b) in enumerate(self.pairs())}


def both_directions(edges: np.ndarray) -> Links:
    """Links of undirected edges (E, 2): link 2e is i -> j, link 2e + 1 is j -> i, so ``l ^ 1`` reverses l."""
    e = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    pairs = np.stack([e, e[:, ::-1]], axis=1).reshape(-1, 2)
    return Links(pairs[:, 0].copy(), pairs[:, 1].copy())


