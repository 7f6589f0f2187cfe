import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vsform.core.graph import Graph, topology_edges
from vsform.errors import ScenarioError


def test_gain_matrices_18_20():
    g = Graph.from_edges(3, [(0, 1), (1, 2)], [19, 27], [15, 15], [3, 3])
    c = np.array([6.0, 6.0, 2.0])
    C = g.gain_matrix(c, "x").toarray()
    np.testing.assert_array_equal(C, [[6 + 19, -19, 0], [-19, 6 + 19 + 27, -27], [0, -27, 2 + 27]])


@settings(max_examples=30, deadline=None)
@given(st.integers(2, 12), st.integers(0, 2**31 - 1))
def test_positive_gains_give_symmetric_positive_definite(n, seed):
    r = np.random.default_rng(seed)
    edges = [(i, j) for i in range(n) for j in range(i + 1, n) if r.random() < 0.4]
    g = Graph.from_edges(n, edges, r.uniform(0.01, 9, len(edges)), 1.0, 1.0)
    C = g.gain_matrix(r.uniform(0.01, 2, n), "x").toarray()
    np.testing.assert_array_equal(C, C.T)
    assert np.linalg.eigvalsh(C).min() > 0


@pytest.mark.parametrize(("name", "n", "n_edges"), [("path", 5, 4), ("ring", 6, 6), ("complete", 5, 10),
                                                     ("star", 5, 4), ("grid", 6, 7), ("none", 4, 0)])
def test_topologies(name, n, n_edges):
    edges = topology_edges(name, n, rows=2)
    assert len(edges) == n_edges
    assert all(0 <= i < j < n for i, j in edges)


def test_bad_edges_rejected():
    with pytest.raises(ScenarioError):
        Graph.from_edges(3, [(0, 3)], 1, 1, 1)
    with pytest.raises(ScenarioError):
        Graph.from_edges(3, [(0, 1), (1, 0)], 1, 1, 1)
