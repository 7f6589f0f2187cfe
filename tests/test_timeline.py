"""The one sampled-data timeline (vsform.sim.timeline): its controller stage chain and the channel set-up."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import triangle

from vsform.build import build_system
from vsform.config.network import TimeoutPolicy
from vsform.sim.network import Channels, CoupledChannels, coupling_in_use
from vsform.sim.run import simulate
from vsform.sim.sampled import simulate_sampled
from vsform.sim.timeline import Commands, Sensed

H = 0.05


def _scenario(law: str = "kinematic", **extra: object):
    return triangle(law, duration=3.0, sample_period=H, output_step=H, **extra)


@pytest.mark.parametrize("law", ["kinematic", "dynamic"])
def test_a_pass_through_filter_stage_changes_nothing_bit_for_bit(law: str) -> None:
    """A stage between the law and the wheels that returns what it gets leaves the run as it was."""
    seen: list[int] = []

    def identity(sensed: Sensed, commands: Commands) -> Commands:
        seen.append(sensed.k)
        return commands

    sc = _scenario(law, network={"loss": 0.2, "timeout": 0.11})
    plain, filtered = simulate(sc), simulate_sampled(sc, filters=[identity])
    assert seen == list(range(61))  # called once per control instant, in order
    for name in ("pose", "velocity", "error"):
        np.testing.assert_array_equal(getattr(filtered, name), getattr(plain, name), err_msg=name)
    assert filtered.info == plain.info


def test_a_filter_stage_acts_on_the_laws_commands_before_the_wheels() -> None:
    """A speed cap as a filter (what a safety filter does): the applied (v, omega) of (10) obey it, and
    the filter sees exactly the law's commands (16) of the instant."""
    v_max = 0.3
    law_v: list[np.ndarray] = []

    def cap(sensed: Sensed, commands: Commands) -> Commands:
        law_v.append(commands.body[:, 0].copy())
        body = commands.body.copy()
        body[:, 0] = np.clip(body[:, 0], -v_max, v_max)
        return Commands(body, commands.wheels, commands.issued, commands.saturated, commands.delivered)

    sc = _scenario(perturbations=[{"time": 1.0, "robot": 1, "displacement": [0.8, -0.5]}])
    free, capped = simulate(sc), simulate_sampled(sc, filters=[cap])
    assert np.abs(free.velocity[..., 0]).max() > v_max  # the cap binds
    assert np.abs(capped.velocity[..., 0]).max() <= v_max
    # at t = 0 (all robots seen, same state) the law's commands are the free run's
    np.testing.assert_array_equal(law_v[0], free.velocity[0, :, 0])


@pytest.mark.parametrize("policy", ["hold", "drop_one", "drop_both"])
def test_one_timeout_rule_for_links_with_and_without_a_reverse(policy: TimeoutPolicy) -> None:
    """Channels.in_use is coupling_in_use on the ages of the messages held; a link without a reverse
    (leader -> follower) is the rule with the far end always fresh."""
    sc = _scenario(network={"timeout": 0.2, "on_timeout": policy})
    system = build_system(sc)
    t = H * np.arange(61)
    coupled = CoupledChannels.of(sc, system, t)
    ch: Channels = coupled.channels
    rng = np.random.default_rng(5)
    k = 40
    for _ in range(20):
        here = rng.integers(-1, k + 1, ch.links.n_links)
        there = here[np.arange(here.size) ^ 1]
        active = rng.random(here.size) < 0.8
        fresh = (t[k] - t[np.maximum(here, 0)] <= 0.2 + 1e-9) & (here >= 0)
        want = coupling_in_use(policy, active, here >= 0, fresh, fresh[np.arange(here.size) ^ 1])
        np.testing.assert_array_equal(ch.in_use(k, active, here, there), want)
        np.testing.assert_array_equal(ch.in_use(k, active, here),
                                      coupling_in_use(policy, active, here >= 0, fresh, np.ones(here.size, bool)))


def test_deliveries_available_is_when_the_latest_message_is_held() -> None:
    """latest[l, k] is the newest send instant among the messages available by instant k."""
    sc = _scenario(network={"delay": 0.02, "jitter": 0.2, "loss": 0.3, "timeout": 0.5})
    system = build_system(sc)
    t = H * np.arange(61)
    d = CoupledChannels.of(sc, system, t).channels.deliveries
    for l in range(d.latest.shape[0]):
        for k in range(t.size):
            held = d.send_steps[d.available[l] <= k]
            assert d.latest[l, k] == (held.max() if held.size else -1)
    assert np.all(d.available[d.lost] == t.size)
