import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from vsform.core.metrics import decay_rate, formation_index_of, time_below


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
