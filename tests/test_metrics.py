import importlib.util
import tracemalloc

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from vsform.core.metrics import (
    closest_pair_of,
    decay_rate,
    edge_formation_index_of,
    formation_index_of,
    graph_pairs,
    time_below,
)


@settings(max_examples=40, deadline=None)
@given(st.integers(2, 8), st.floats(-np.pi, np.pi), st.integers(0, 2**31 - 1))
def test_index_zero_for_rotated_translated_shape(n, phi, seed):
    r = np.random.default_rng(seed)
    places = r.normal(size=(n, 2))
    R = np.array([[np.cos(phi), -np.sin(phi)], [np.sin(phi), np.cos(phi)]])
    pos = places @ R.T + r.normal(size=2)
    assert formation_index_of(pos[None], places[None])[0] < 1e-20 + 1e-18 * n


def test_index_closed_form_counts_each_pair_twice():
    places = np.array([[0.0, 0.0], [3.0, 0.0]])
    pos = np.array([[0.0, 0.0], [3.5, 0.0]])
    assert np.isclose(formation_index_of(pos[None], places[None])[0], 2 * 0.5**2)
    # triangle with one robot moved: (43) summed by hand
    places = np.array([[0.0, 0.0], [2.0, 0.0], [0.0, 1.5]])
    pos = places.copy()
    pos[2] = [0.4, 1.9]
    i_hand = 0.0
    for i in range(3):
        for j in range(3):
            if i != j:
                i_hand += (np.linalg.norm(pos[i] - pos[j]) - np.linalg.norm(places[i] - places[j])) ** 2
    assert np.isclose(formation_index_of(pos[None], places[None])[0], i_hand)


def test_decay_rate_of_exponential_is_exact():
    t = np.linspace(0, 10, 101)
    assert np.isclose(decay_rate(t, 3.0 * np.exp(-0.37 * t), (2, 8)), 0.37)


def test_time_below_fraction_of_peak():
    t = np.linspace(0, 10, 1001)
    s = np.where(t < 2, 0.0, np.exp(-(t - 2)))
    assert np.isclose(time_below(t, s, 0.05), np.log(20), atol=0.011)
    assert time_below(t, np.ones_like(t), 0.5) == np.inf


# ---------------------------------------------------------------------------------------------------
# Index (43) in bounded memory (issue 19): the same bits as the one-shot formula it replaced.


def one_shot_index(positions, places):
    """The formula formation_index_of had before issue 19, kept here as the reference: every pair at every
    sample at once (O(n_t N^2) memory)."""
    places = np.broadcast_to(places, positions.shape)
    n = positions.shape[1]
    if n < 2:
        return np.zeros(positions.shape[0])
    i, j = np.triu_indices(n, k=1)
    dr = np.linalg.norm(positions[:, i] - positions[:, j], axis=-1)
    dp = np.linalg.norm(places[:, i] - places[:, j], axis=-1)
    return 2.0 * np.sum((dr - dp) ** 2, axis=1)


HAVE_NUMBA = importlib.util.find_spec("numba") is not None
PATHS = [{"compiled": False}, {"compiled": False, "chunk": 64}, {"compiled": False, "chunk": 1000}]
if HAVE_NUMBA:
    PATHS += [{"compiled": True}, {"compiled": True, "chunk": 64}]


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 70), st.integers(1, 40), st.sampled_from(["constant", "moving", "one", "view"]),
       st.integers(0, 2**31 - 1))
def test_index_is_bit_for_bit_the_one_shot_formula(n, n_t, places_kind, seed):
    r = np.random.default_rng(seed)
    pose = r.normal(size=(n_t, n, 3)) * 10.0 ** r.integers(-3, 4)
    positions = pose[..., :2]  # a strided view, as result.pose[..., :2]
    places = {"constant": r.normal(size=(n, 2)), "moving": r.normal(size=(n_t, n, 2)),
              "one": r.normal(size=(1, n, 2)), "view": r.normal(size=(n_t, n, 3))[..., 1:]}[places_kind]
    ref = one_shot_index(positions, places)
    for kw in PATHS:
        got = formation_index_of(positions, places, **kw)
        assert got.shape == ref.shape and np.array_equal(got, ref), kw


def test_index_of_one_sample_sums_as_numpy_does_for_a_row():
    r = np.random.default_rng(7)
    pos, places = r.normal(size=(1, 300, 2)), r.normal(size=(300, 2))  # 44850 pairs: numpy's pairwise tree
    ref = one_shot_index(pos, places)
    for chunk in (None, 200, 4096, 50000):
        assert np.array_equal(formation_index_of(pos, places, chunk=chunk), ref)


def test_index_holds_a_bounded_amount_of_memory():
    r = np.random.default_rng(3)
    n, n_t = 1500, 24  # the one-shot formula held ~1.5 GB here (27 M pair-samples, several arrays)
    pos, places = r.normal(size=(n_t, n, 2)), r.normal(size=(n_t, n, 2))
    tracemalloc.start()
    try:
        for kw in ({"compiled": False}, *([{"compiled": True}] if HAVE_NUMBA else [])):
            formation_index_of(pos[:2, :20], places[:2, :20], **kw)  # load the kernel outside the measure
            tracemalloc.reset_peak()
            formation_index_of(pos, places, **kw)
            peak = tracemalloc.get_traced_memory()[1]
            assert peak < 100 * 2**20, (kw, peak)
    finally:
        tracemalloc.stop()


def test_edge_index_is_43_over_the_edges_and_equals_it_for_the_complete_graph():
    r = np.random.default_rng(11)
    n, n_t = 40, 9
    pos, places = r.normal(size=(n_t, n, 2)), r.normal(size=(n, 2))
    i, j = np.triu_indices(n, 1)
    complete = np.stack([j, i], axis=-1)[::-1]  # any order and direction
    for kw in PATHS:
        assert np.array_equal(edge_formation_index_of(pos, places, complete, **kw), one_shot_index(pos, places))
    ring = np.array([(k, (k + 1) % n) for k in range(n)] + [(1, 0)])  # a repeat, reversed
    by_hand = np.zeros(n_t)
    for a, b in {tuple(sorted(e)) for e in ring.tolist()}:
        d = np.linalg.norm(pos[:, a] - pos[:, b], axis=-1) - np.linalg.norm(places[a] - places[b])
        by_hand += 2 * d**2
    got = edge_formation_index_of(pos, places, ring)
    np.testing.assert_allclose(got, by_hand, rtol=1e-13)
    assert np.all(got <= formation_index_of(pos, places))
    assert np.array_equal(edge_formation_index_of(pos, places, np.zeros((0, 2), int)), np.zeros(n_t))
    assert graph_pairs(ring, n).shape == (n, 2)


def test_closest_pair_equals_the_one_shot_min_and_argmin():
    r = np.random.default_rng(5)
    for n, n_t in [(1, 3), (2, 4), (37, 11), (200, 3)]:
        pos = np.round(r.normal(size=(n_t, n, 2)), 1)  # rounded: ties, the first in the order wins
        d, pair = closest_pair_of(pos, chunk=64)
        if n < 2:
            assert np.all(d == np.inf) and np.all(pair == -1)
            continue
        i, j = np.triu_indices(n, 1)
        full = np.linalg.norm(pos[:, i] - pos[:, j], axis=-1)
        k = np.argmin(full, axis=1)
        assert np.array_equal(d, full.min(axis=1))
        assert np.array_equal(pair, np.stack([i[k], j[k]], axis=-1))
