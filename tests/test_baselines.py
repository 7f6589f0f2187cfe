"""Baselines: tracking only, and the leader-follower law of Desai et al. (2001) (vsform.sim.baselines)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import triangle_dict

from vsform.build import build_system
from vsform.config.load import scenario_from_dict
from vsform.config.resolve import leader_of, levels_of
from vsform.errors import ScenarioError
from vsform.sim.baselines import (
    LeaderFollowerLoop,
    LeaderFollowerOverNetwork,
    desired_separation_bearing,
    separation_bearing,
)
from vsform.sim.run import simulate

LF = {"offset": 0.3, "k_l": 1.7, "k_psi": 1.1}


def scenario(**extra):
    return scenario_from_dict(triangle_dict(duration=extra.pop("duration", 6.0), **extra), "test")


def test_tracking_only_ignores_the_network():
    jump = [{"time": 1.0, "robot": 2, "displacement": [0.5, 0.4]}]
    quiet = simulate(scenario(tracking_only=True, sample_period=0.05, perturbations=jump))
    noisy = simulate(scenario(tracking_only=True, sample_period=0.05, perturbations=jump,
                              network={"delay": 0.2, "loss": 0.6, "timeout": 0.5}))
    np.testing.assert_allclose(noisy.pose, quiet.pose, rtol=0, atol=1e-13)


def test_separation_and_bearing_converge_exponentially_at_their_gains():
    """Closed form of the l-psi loop: l - l_d = (l0 - l_d0) exp(-k_l t), psi - psi_d likewise with k_psi."""
    sc = scenario(leader_follower=LF, integrator={"method": "DOP853", "rtol": 1e-11, "atol": 1e-11})
    r = simulate(sc)
    system = build_system(sc)
    d = system.formation.desired(r.t)
    lead, fol = np.array([0, 0]), np.array([1, 2])
    l_d, psi_d, _, _ = desired_separation_bearing(d, lead, fol, LF["offset"])
    l, psi, _ = separation_bearing(r.pose[:, lead], r.pose[:, fol], LF["offset"])
    el = l - l_d
    ep = (psi - psi_d + np.pi) % (2 * np.pi) - np.pi
    np.testing.assert_allclose(el, el[0] * np.exp(-LF["k_l"] * r.t)[:, None], rtol=0, atol=1e-7)
    np.testing.assert_allclose(ep, ep[0] * np.exp(-LF["k_psi"] * r.t)[:, None], rtol=0, atol=1e-7)
    assert np.all(np.abs(el[0]) > 0.1)  # the test starts far from the set point
    # and the shape is reached (the followers' headings are stable internal dynamics)
    from vsform.result import formation_index

    index = formation_index(r)
    assert index[-1] < 1e-3 * index[0]


def test_set_point_rates_are_the_derivatives_of_the_set_points():
    sc = scenario(leader_follower=LF, robots=[
        {"pose": [0, 0, 0], "place": ["-1.5 + 0.3*sin(t)", -0.8]},
        {"pose": [0, 0, 0], "place": [1.4, "-0.9*cos(0.4*t)"]},
        {"pose": [0, 0, 0], "place": [0.1, 1.7]},
    ])
    f = build_system(sc).formation
    t = np.linspace(0.5, 5.0, 9)
    eps = 1e-6
    lead, fol = np.array([0, 1]), np.array([1, 2])
    _, _, dl, dp = desired_separation_bearing(f.desired(t), lead, fol, 0.3)
    lp, pp, _, _ = desired_separation_bearing(f.desired(t + eps), lead, fol, 0.3)
    lm, pm, _, _ = desired_separation_bearing(f.desired(t - eps), lead, fol, 0.3)
    np.testing.assert_allclose(dl, (lp - lm) / (2 * eps), rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(dp, np.angle(np.exp(1j * (pp - pm))) / (2 * eps), rtol=1e-6, atol=1e-7)


def test_sampled_leader_follower_converges_to_the_continuous_one():
    cont = simulate(scenario(leader_follower=LF, duration=4.0))
    errs = [np.abs(simulate(scenario(leader_follower=LF, duration=4.0, sample_period=h)).pose - cont.pose).max()
            for h in (0.04, 0.01)]
    assert errs[1] < 0.4 * errs[0]  # first order in the period
    assert errs[1] < 0.05


def test_network_step_equals_the_continuous_law_with_a_perfect_link(rng):
    sc = scenario(leader_follower={**LF, "leaders": [None, 1, 2]}, sample_period=0.1)
    system = build_system(sc)
    loop = LeaderFollowerLoop.of(system, sc)
    t = 0.1 * np.arange(61)
    step = LeaderFollowerOverNetwork(sc, system, t)
    for k in (0, 7, 23):
        state = system.initial_state + rng.normal(scale=0.5, size=(3, 3))
        d = system.formation.desired(t[k:k + 1])
        a = step(k, float(t[k]), state, d)
        b = loop.evaluate(t[k:k + 1], state[None], d)
        np.testing.assert_allclose(a.v, b.v, rtol=0, atol=1e-12)
        np.testing.assert_allclose(a.omega, b.omega, rtol=0, atol=1e-12)


def test_a_delayed_leader_message_is_the_leader_of_delay_ago(rng):
    delay = 0.3
    sc = scenario(leader_follower=LF, sample_period=0.1, network={"delay": delay, "timeout": 0.5})
    system = build_system(sc)
    loop = LeaderFollowerLoop.of(system, sc)
    t = 0.1 * np.arange(61)
    step = LeaderFollowerOverNetwork(sc, system, t)
    states = system.initial_state[None] + rng.normal(scale=0.3, size=(12, 3, 3))
    for k in range(12):
        d = system.formation.desired(t[k:k + 1])
        a = step(k, float(t[k]), states[k], d)
        if k < 3:  # nothing heard yet: the followers fall back on the tracking law (16)
            np.testing.assert_allclose(a.v[0, 1:], (d.v + 0)[0, 1:] + _tracking(system, states[k], d)[1:], atol=1e-12)
            continue
        mixed = states[k].copy()
        mixed[0] = states[k - 3][0]  # what the followers know of the leader: its pose 3 steps ago
        d_old = system.formation.desired(t[k - 3:k - 2])
        old = loop.evaluate(t[k - 3:k - 2], states[k - 3][None], d_old)  # and its input then
        want = _follower_inputs(loop, mixed, old.v[0, 0], old.omega[0, 0], d)
        np.testing.assert_allclose(a.v[0, 1:], want[0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(a.omega[0, 1:], want[1], rtol=0, atol=1e-12)


def _tracking(system, state, d):
    from vsform.core.tracking import tracking_error

    e = tracking_error(state[None], d.x, d.y, d.theta)[0]
    return e[:, 0] * system.gains.c_x - d.omega[0] * e[:, 1] * system.gains.c_y


def _follower_inputs(loop, state, v_l, w_l, d):
    from vsform.sim.baselines import leader_follower_inputs

    lead, fol = np.array([0, 0]), np.array([1, 2])
    sp = desired_separation_bearing(d, lead, fol, loop.lf.offset)
    v, w = leader_follower_inputs(state[None, lead], np.full((1, 2), v_l), np.full((1, 2), w_l), state[None, fol],
                                  sp, loop.lf)
    return v[0], w[0]


def test_leader_trees_and_their_errors():
    sc = scenario(leader_follower={"leaders": [None, 1, 2]})
    np.testing.assert_array_equal(leader_of(sc), [-1, 0, 1])
    assert [x.tolist() for x in levels_of(leader_of(sc))] == [[0], [1], [2]]
    star = scenario(leader_follower={"leader": 2})
    np.testing.assert_array_equal(leader_of(star), [1, -1, 1])
    with pytest.raises(ScenarioError, match="cycle"):
        scenario(leader_follower={"leaders": [2, 1, None]})
    with pytest.raises(ScenarioError, match="kinematic law"):
        scenario_from_dict(triangle_dict("dynamic", leader_follower={}), "f.yaml")
    with pytest.raises(ScenarioError, match="tracking_only"):
        scenario(leader_follower={}, tracking_only=True)
    with pytest.raises(ScenarioError, match="one entry per robot"):
        scenario(leader_follower={"leaders": [None, 1]})
