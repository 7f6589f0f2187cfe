"""Channels, link failures, switching topologies and the coupled law over the network (vsform.sim.network)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import triangle_dict

from vsform.build import build_system
from vsform.config.load import scenario_from_dict
from vsform.config.network import GilbertElliott
from vsform.core.graph import both_directions
from vsform.core.law import coupled_sum_local, kinematic_inputs
from vsform.errors import ScenarioError
from vsform.sim.network import CoupledOverNetwork, deliver, gilbert_elliott_states
from vsform.sim.run import simulate
from vsform.sim.sampled import DesiredTable

H = 0.05
JUMP = [{"time": 1.0, "robot": 1, "displacement": [0.8, -0.5], "heading": 0.3}]


def sampled(law: str = "kinematic", duration: float = 3.0, **extra):
    d = triangle_dict(law, duration, sample_period=H, output_step=H, perturbations=JUMP)
    d.update(extra)
    return scenario_from_dict(d, "test")


def gains(sc):
    s = build_system(sc)
    c = np.stack([s.gains.c_x, s.gains.c_y, s.gains.c_theta], axis=-1)
    ct = {tuple(e): np.array([a, b, g]) for e, a, b, g in zip(s.graph.edges.tolist(), s.graph.ct_x, s.graph.ct_y,
                                                               s.graph.ct_theta, strict=True)}
    return c, ct


def expected_inputs(result, k: int, c, ct, neighbours_seen) -> np.ndarray:
    """The law (16) at output sample k from the recorded errors, with robot i using e_j at sample
    ``neighbours_seen(i, j)`` (None: that term dropped)."""
    e = result.error
    vd, wd = result.desired_velocity[k, :, 0], result.desired_velocity[k, :, 1]
    out = np.empty((e.shape[1], 2))
    for i in range(e.shape[1]):
        terms, errs = [], []
        for (a, b), g in ct.items():
            if i in (a, b):
                j = b if i == a else a
                src = neighbours_seen(i, j)
                if src is not None:
                    terms.append(g)
                    errs.append(e[src, j])
        s = coupled_sum_local(c[i], np.reshape(terms, (-1, 3)), e[k, i], np.reshape(errs, (-1, 3)))
        v, w = kinematic_inputs(vd[i], wd[i], s[None])
        out[i] = v[0], w[0]
    return out


@pytest.mark.parametrize("law", ["kinematic", "dynamic"])
def test_perfect_network_reproduces_the_ideal_sampled_loop(law):
    ideal = simulate(sampled(law))
    net = simulate(sampled(law, network={}))
    assert net.info["network"]["coupling_in_use"] == 1.0
    assert net.info["network"]["messages_lost"] == 0
    np.testing.assert_allclose(net.pose, ideal.pose, rtol=0, atol=1e-12)
    np.testing.assert_allclose(net.velocity, ideal.velocity, rtol=0, atol=1e-12)
    if law == "dynamic":
        np.testing.assert_allclose(net.force, ideal.force, rtol=0, atol=1e-11)


def test_a_delay_shifts_what_a_neighbour_sees_by_exactly_the_delay():
    delay_steps = 3
    sc = sampled(network={"delay": delay_steps * H, "timeout": 0.5})
    links = both_directions(np.array([[0, 1], [1, 2]]))
    t = H * np.arange(round(sc.duration / H) + 1)
    d = deliver(sc, links, t, sc.seed)
    k = np.arange(t.size)
    np.testing.assert_array_equal(d.latest, np.where(k >= delay_steps, k - delay_steps, -1)[None].repeat(4, 0))
    np.testing.assert_allclose(d.age(10), delay_steps * H, atol=1e-12)
    # the closed loop: each robot's input is the law (16) on its own error now and its neighbours' 3 steps ago
    r = simulate(sc)
    c, ct = gains(sc)
    for kk in range(delay_steps, t.size - 1, 7):
        if abs(t[kk] - 1.0) < 1e-9:
            continue  # the sample at the jump shows the state after it, the input computed before
        want = expected_inputs(r, kk, c, ct, lambda i, j, kk=kk: kk - delay_steps)
        np.testing.assert_allclose(r.velocity[kk], want, rtol=0, atol=1e-11)
    # before the first message arrives every coupling term is dropped (never heard: silent)
    want = expected_inputs(r, 1, c, ct, lambda i, j: None)
    np.testing.assert_allclose(r.velocity[1], want, rtol=0, atol=1e-11)


def test_send_period_and_out_of_order_arrivals_keep_the_newest_message():
    sc = sampled(duration=20.0, network={"period": 2 * H, "delay": 0.02, "jitter": 0.3, "timeout": 1.0})
    links = both_directions(np.array([[0, 1], [1, 2]]))
    t = H * np.arange(round(sc.duration / H) + 1)
    d = deliver(sc, links, t, sc.seed)
    assert np.all(d.send_steps % 2 == 0)
    for l in range(links.n_links):
        lat = d.latest[l]
        assert np.all(np.diff(lat) >= 0)  # never goes back to an older message
        for k in range(0, t.size, 13):
            arrived = d.send_steps[(np.round(d.arrival[l], 9) <= np.round(t[k], 9))]
            assert lat[k] == (arrived.max() if arrived.size else -1)
    # the jitter really reorders some messages
    assert np.any(np.diff(d.arrival[0]) < 0)


def test_bernoulli_loss_rate_is_met_and_links_are_independent():
    p = 0.3
    sc = sampled(duration=200.0, network={"loss": p})
    links = both_directions(np.array([[0, 1], [1, 2]]))
    t = H * np.arange(round(sc.duration / H) + 1)
    d = deliver(sc, links, t, sc.seed)
    n = d.lost.shape[1]
    rate = d.lost.mean(axis=1)
    assert np.all(np.abs(rate - p) < 4 * np.sqrt(p * (1 - p) / n))
    corr = np.corrcoef(d.lost.astype(float))
    assert np.max(np.abs(corr - np.eye(4))) < 4 / np.sqrt(n)
    again = deliver(sc, links, t, sc.seed)
    np.testing.assert_array_equal(again.lost, d.lost)
    other = deliver(sc, links, t, sc.seed + 1)
    assert not np.array_equal(other.lost, d.lost)


def test_gilbert_elliott_loss_rate_and_burst_length():
    ge = GilbertElliott(p_good_bad=0.04, p_bad_good=0.25, loss_good=0.0, loss_bad=1.0)
    sc = sampled(duration=500.0, network={"burst": ge.model_dump()})
    links = both_directions(np.array([[0, 1]]))
    t = H * np.arange(round(sc.duration / H) + 1)
    d = deliver(sc, links, t, sc.seed)
    lost = d.lost[0]
    assert abs(lost.mean() - ge.loss_rate) < 0.025  # 1e4 correlated draws: a few standard errors
    edges = np.diff(np.concatenate([[0], lost.astype(int), [0]]))
    bursts = np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1)
    assert abs(bursts.mean() - 1 / ge.p_bad_good) < 0.6
    # bursty: a loss is followed by a loss far more often than the mean rate (Bernoulli would match it)
    assert np.mean(lost[1:][lost[:-1]]) > 0.6
    states = gilbert_elliott_states(np.array([0.01, 0.9, 0.9, 0.1, 0.5]), ge)
    np.testing.assert_array_equal(states, [True, True, True, False, False])


def test_changing_the_loss_leaves_the_delay_draws_unchanged():
    links = both_directions(np.array([[0, 1], [1, 2]]))
    a = sampled(duration=10.0, network={"jitter": 0.2, "loss": 0.0})
    b = sampled(duration=10.0, network={"jitter": 0.2, "loss": 0.5})
    t = H * np.arange(round(a.duration / H) + 1)
    da, db = deliver(a, links, t, 0), deliver(b, links, t, 0)
    ok = ~db.lost
    np.testing.assert_array_equal(da.arrival[ok], db.arrival[ok])


def test_switching_schedule_takes_effect_at_its_times():
    sc = sampled(duration=3.0, network={"schedule": [{"time": 1.5, "topology": "none"},
                                                     {"time": 2.25, "edges": [[1, 2], [2, 3]]}]})
    r = simulate(sc)
    c, ct = gains(sc)
    t = r.t
    for k in range(t.size - 1):
        if abs(t[k] - 1.0) < 1e-9:
            continue
        off = 1.5 - 1e-9 <= t[k] < 2.25 - 1e-9
        want = expected_inputs(r, k, c, ct, (lambda i, j: None) if off else (lambda i, j, k=k: k))
        np.testing.assert_allclose(r.velocity[k], want, rtol=0, atol=1e-11, err_msg=f"t = {t[k]}")
    # the schedule shifts the run's inputs exactly at 1.5 s, not before
    base = simulate(sampled(duration=3.0, network={}))
    k15 = int(round(1.5 / H))
    np.testing.assert_allclose(r.velocity[:k15], base.velocity[:k15], rtol=0, atol=0)
    assert np.abs(r.velocity[k15] - base.velocity[k15]).max() > 1e-6


def test_a_new_edge_of_a_schedule_takes_the_default_coupling():
    sc = sampled(duration=1.0, graph={"edges": [{"between": [1, 2], "ct_x": 2.5, "ct_y": 1.5, "ct_theta": 0.7}],
                                      "coupling": {"ct_x": 0.4, "ct_y": 0.3, "ct_theta": 0.2}},
                 network={"schedule": [{"time": 0.5, "topology": "complete"}]})
    from vsform.sim.network import topology_of

    s = build_system(sc)
    topo = topology_of(sc, s.graph.edges, np.stack([s.graph.ct_x, s.graph.ct_y, s.graph.ct_theta], -1), np.zeros(1))
    assert topo.edges.tolist() == [[0, 1], [0, 2], [1, 2]]
    np.testing.assert_allclose(topo.gains, [[2.5, 1.5, 0.7], [0.4, 0.3, 0.2], [0.4, 0.3, 0.2]])
    assert topo.active.tolist() == [[True, False, False], [True, True, True]]


def run_controller(sc):
    """Step a CoupledOverNetwork along fixed states (the policy bookkeeping, without a plant)."""
    system = build_system(sc)
    t = H * np.arange(round(sc.duration / H) + 1)
    ctl = CoupledOverNetwork(sc, system, t)
    table = DesiredTable(system.formation, t)
    state = system.initial_state
    used = []
    for k in range(t.size):
        ctl(k, float(t[k]), state, table.at(k))
        used.append(ctl.in_use(k))
    return t, np.array(used)  # (n_c, L): links 0: 1->2, 1: 2->1, 2: 2->3, 3: 3->2


def test_link_failure_and_recovery_with_timeout_drop_both():
    sc = sampled(duration=4.0, network={"timeout": 0.2, "failures": [{"sender": 1, "receiver": 2, "start": 1.0,
                                                                      "end": 3.0}]})
    t, used = run_controller(sc)
    silent = (t > 0.95 + 0.2 + 1e-9) & (t < 3.0 - 1e-9)  # last message before the failure: t = 0.95
    np.testing.assert_array_equal(used[:, 0], ~silent)
    np.testing.assert_array_equal(used[:, 1], ~silent)  # dropped at both ends: symmetric gains
    assert used[:, 2:].all()


def test_drop_one_is_asymmetric_and_hold_keeps_the_stale_message():
    fail = [{"sender": 1, "receiver": 2, "start": 1.0}]
    t, used = run_controller(sampled(duration=2.0, network={"timeout": 0.2, "on_timeout": "drop_one",
                                                            "failures": fail}))
    silent = t > 1.15 + 1e-9
    np.testing.assert_array_equal(used[:, 0], ~silent)
    assert used[:, 1].all()
    t, used = run_controller(sampled(duration=2.0, network={"on_timeout": "hold", "failures": fail}))
    assert used.all()


def test_network_scenario_errors_name_the_field():
    d = triangle_dict(duration=2.0, network={})
    with pytest.raises(ScenarioError, match="network: needs sample_period"):
        scenario_from_dict(d, "f.yaml")
    cases = [
        ({"period": 0.07}, "network.period: expected a whole multiple"),
        ({"delay": 0.5, "timeout": 0.3}, "network.timeout: the timeout 0.3 s must exceed the link delay 0.5 s"),
        ({"loss": 0.2, "burst": {}}, "give either loss"),
        ({"links": [{"between": [1, 3], "delay": 0.1}]}, r"network.links\[1\]: no link from robot 1 to robot 3"),
        ({"failures": [{"sender": 1, "start": 1}]}, "expected either between"),
        ({"schedule": [{"time": 9, "topology": "ring"}]}, r"network.schedule\[1\].time: expected a time within"),
        ({"schedule": [{"time": 1, "edges": [[1, 7]]}]}, r"network.schedule\[1\].edges\[1\]: expected a robot number"),
        ({"on_timeout": "drop"}, "on_timeout"),
        ({"loss": 1.0}, "loss"),
        ({"period": 20 * H, "delay": 0.1, "timeout": 0.2}, "shorter than the delay plus the send period"),
    ]
    for net, msg in cases:
        with pytest.raises(ScenarioError, match=msg):
            scenario_from_dict(triangle_dict(duration=2.0, sample_period=H, network=net), "f.yaml")


def test_per_link_channel_overrides_key_by_key():
    sc = sampled(duration=1.0, network={"delay": 0.1, "jitter": 0.05, "links": [
        {"sender": 2, "receiver": 3, "delay": 0.2}, {"between": [1, 2], "burst": {"p_good_bad": 0.5}}]})
    from vsform.sim.network import link_channels

    ch = link_channels(sc, both_directions(np.array([[0, 1], [1, 2]])))
    assert [c.delay for c in ch] == [0.1, 0.1, 0.2, 0.1]
    assert all(c.jitter == 0.05 for c in ch)
    assert ch[0].burst is not None and ch[1].burst is not None and ch[2].burst is None


@pytest.mark.parametrize("topology", ["ring", "complete", "star", "random_geometric"])
def test_perfect_network_equals_the_ideal_loop_on_other_graphs(topology):
    rng = np.random.default_rng(len(topology))
    robots = [{"pose": [float(x), float(y), float(th)], "place": [float(px), float(py)],
               "gains": {"c_x": float(a), "c_y": float(b), "c_theta": float(c)}}
              for x, y, th, px, py, a, b, c in zip(*rng.uniform(-2, 2, (5, 5)), *rng.uniform(0.5, 3, (3, 5)),
                                                    strict=True)]
    d = triangle_dict(duration=2.0, sample_period=H, output_step=H, robots=robots,
                      graph={"topology": topology, "radius": 0.6,
                             "coupling": {"ct_x": 1.3, "ct_y": 0.8, "ct_theta": 0.6}})
    ideal = simulate(scenario_from_dict(d, "test"))
    net = simulate(scenario_from_dict({**d, "network": {}}, "test"))
    np.testing.assert_allclose(net.pose, ideal.pose, rtol=0, atol=1e-12)


def test_resolved_scenario_with_link_overrides_reproduces_the_run():
    """A link that overrides only its loss keeps the network's delay, jitter and send period; the resolved
    scenario must say the same (it once wrote the class defaults delay 0, jitter 0 for that link)."""
    sc = sampled(duration=3.0, network={"delay": 0.1, "jitter": 0.02, "loss": 0.2, "timeout": 1.0,
                                        "links": [{"between": [1, 2], "loss": 0.5}]})
    a = simulate(sc)
    link = a.scenario["network"]["links"][0]
    assert set(link) == {"between", "loss"}
    b = simulate(scenario_from_dict(a.scenario, "resolved"))
    assert np.array_equal(a.pose, b.pose)
    assert a.info["network"] == b.info["network"]


def test_a_timeout_below_the_delay_rounded_up_to_the_grid_is_refused():
    """delay 0.07 s with h = 0.05 s: messages are used at age 0.10 s, so a 0.08 s timeout would drop every
    coupling (the check once compared the raw delay and let it through); off-grid switch times too."""
    with pytest.raises(ScenarioError, match=r"rounded up to the control grid \(0.1 s"):
        sampled(network={"delay": 0.07, "timeout": 0.08})
    sc = sampled(network={"delay": 0.07, "timeout": 0.12})
    assert simulate(sc).info["network"]["coupling_in_use"] > 0.95  # all but the instants before the first arrival
    with pytest.raises(ScenarioError, match=r"schedule\[1\].time: expected a control instant"):
        sampled(network={"schedule": [{"time": 1.52, "topology": "none"}]})
