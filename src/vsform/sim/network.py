"""Imperfect communication: a channel per directed link, link failures, switching topologies, and the
coupled laws (16) and (36) evaluated by each robot from the messages it received.

In the paper every robot knows its neighbours' current errors exactly. Here robot j *broadcasts* a
message at its control instants, every ``network.period`` seconds (default: every ``sample_period``):
its error (14) ``(xe_j, ye_j, thetae_j)`` and, for the dynamic law, its error rate (33) (which it
computes from its own velocity). The message to neighbour i travels on the directed link j -> i, whose
channel may

- delay it by a fixed ``delay`` plus a random ``jitter`` (uniform on [0, jitter], or exponential with
  mean ``jitter``), so messages may arrive out of order;
- lose it: independently with probability ``loss`` (Bernoulli), or in bursts (``burst``: a Gilbert-Elliott
  two-state Markov chain, advanced once per message, losing with ``loss_good`` / ``loss_bad``);
- be down: a scheduled ``failure`` from ``start`` to ``end`` (null: for good) loses every message sent
  in between (messages already in flight still arrive).

At its control instant t_k robot i uses, from each neighbour, the *latest message it has received*:
the one with the latest send time among those arrived by t_k (a late, older message never replaces a
newer one). It knows each message's age t_k - t_send. The graph itself may switch on a ``schedule``:
from each entry's ``time`` on, the edges are that entry's (a named topology and/or explicit edges; an
edge of the scenario's ``graph`` keeps its gains, a new edge takes ``graph.coupling``).

Timeout policy (``on_timeout``), for a neighbour silent longer than ``timeout`` seconds (or never heard):

- ``drop_both`` (default): the coupling term of edge {i, j} is dropped *at both ends* as long as either
  direction is silent: robot i uses j iff i's latest message from j and j's latest message from i are
  both at most ``timeout`` old. This idealises a handshake (every message acknowledging what its sender
  hears) as instantaneous. The gains stay symmetric at every instant: the coupling in use is that of a
  subgraph G(t) of the graph, so C^x(t), C^y(t), C^theta(t) of (18)-(20) remain symmetric with
  C_ii >= c_i > 0, i.e. positive definite (Gershgorin), and every frozen G(t) satisfies the gain
  conditions of Theorems 3.1 and 3.2. What the theorems do not cover is the switching and the staleness:
  (a) Theta_e obeys dTheta_e/dt = -C^theta(t) Theta_e(stale) in the kinematic loop; without delay the
  common Lyapunov function |Theta_e|^2/2 decreases at rate >= 2 min_i c^theta_i under *any* switching;
  (b) the Lyapunov function (23), V = (Xe'Xe + Ye'(I + C^y(t))Ye)/2, jumps *down* when an edge is
  dropped and *up* when it recovers (by at most the factor lambda_max(I + C^y_full) / lambda_min(I +
  C^y_min)), so exponential stability is kept if recoveries are separated by a dwell time longer than
  ln(that factor) / (the decay rate of the frozen loops) -- finitely many switches (scheduled failures,
  a schedule) are always fine; (c) a delayed or held message makes the loop a delay system, outside the
  paper's proofs: it is stable for small delays (continuity of the exponentially stable loop), and this
  module is the way to measure how small. With ``timeout`` below the delay every message is stale and
  the law is the tracking-only law (all couplings dropped), which Theorem 3.1 covers (c~ = 0).
- ``drop_one``: only the receiver drops the term. The gains in use become *asymmetric* (c~_ij used by i,
  not c~_ji by j), which violates the symmetry that Theorems 3.1/3.2 assume (C^y symmetric in (24));
  offered to measure what that costs.
- ``hold``: no timeout; the last message is used whatever its age (a neighbour never heard is left out).
  A link that fails for good then couples robot i to a frozen error e_j, which biases i's steady state
  (c_i e_i + c~_ij (e_i - e_j) = 0 gives e_i = c~_ij e_j / (c_i + c~_ij) != 0).

With zero delay, no loss and ``period`` = ``sample_period``, robot i receives every neighbour's current
error and the loop equals the ideal sampled-data loop (to rounding: the sum c_i e_i + sum_j c~_ij (e_i -
e_j) of :func:`vsform.core.law.coupled_sum_local` against the row of C e of :func:`vsform.core.law.coupled_sums`).

Randomness: link j -> i draws from its own streams, ``SeedSequence(seed, spawn_key=(NETWORK_STREAM, j, i))``
spawned into loss / burst-state / delay streams, one draw per message whether or not the parameter is
in use, so each realisation is reproducible bit for bit and changing one parameter leaves the other
draws unchanged. All channels are realised before the run (:func:`deliver`): which message is the
latest received by each link at each control instant is a table, fixed before the first step.
The channel set-up -- the links, their realised deliveries and the timeout rule -- is :class:`Channels`
(:class:`CoupledChannels` for the coupled law's two links per edge), written once for the simulator's
laws (:class:`CoupledOverNetwork`, :class:`vsform.sim.baselines.LeaderFollowerOverNetwork`) and the
runtime's agents (:class:`vsform.runtime.agent.RobotLaw`).
"""


from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vsform.build import Topology, topology_of
from vsform.config.network import Channel, GilbertElliott, Network, TimeoutPolicy
from vsform.config.resolve import selected_pairs
from vsform.config.scenario import Scenario
from vsform.core.closed_loop import Evaluation, System, robot_desired
from vsform.core.formation import DesiredMotion
from vsform.core.graph import Links, both_directions
from vsform.core.law import coupled_sum_local, formation_law
from vsform.core.tracking import tracking_error, tracking_error_rate
from vsform.core.unicycle import dynamic_unicycle, kinematic_unicycle
from vsform.timebase import time_key

__all__ = [
    "NETWORK_STREAM", "Channels", "CoupledChannels", "CoupledOverNetwork", "Deliveries", "coupling_in_use", "deliver",
    "gilbert_elliott_states", "link_channels", "message_age", "topology_of", "uses_network",
]

_EPS = 1e-9
"""Slack of the timeout comparison [s]: an age equal to the timeout on paper is within it."""

NETWORK_STREAM = 0x6E6574
"""First spawn key of the network's random streams (``'net'``), apart from every other stream of a run."""



def coupling_in_use(policy: TimeoutPolicy, active: np.ndarray, have: np.ndarray, fresh_here: np.ndarray,
                    fresh_there: np.ndarray) -> np.ndarray:
    """The timeout rule, written once (used through :meth:`Channels.in_use` by the coupled law of the
    simulator and of the runtime's agents, and by the leader-follower baseline): whether each link's
    latest message is used.

    Parameters
    ----------
    policy : ``hold`` (any message, whatever its age), ``drop_one`` (the receiver drops a stale one) or
        ``drop_both`` (the edge's term is dropped at both ends while either direction is stale)
    active : the link's edge is in the graph at this instant (``network.schedule``)
    have : a message has been received on the link
    fresh_here : it is at most ``timeout`` old
    fresh_there : the reverse link's latest message is (what the neighbour holds from this robot);
        all True for a link without a reverse (leader -> follower)

    Returns
    -------
    (L,) bool. Under ``drop_both`` the coupling in use is that of a subgraph G(t) of the graph, so the
    matrices (18)-(20) in use stay symmetric (see the module docstring).
    """
    if policy == "hold":
        return active & have
    use = active & have & fresh_here
    return use & fresh_there if policy == "drop_both" else use


def message_age(control_t: np.ndarray, k: int, sent: np.ndarray) -> np.ndarray:
    """Age t_k - t_send [s] at control instant ``k`` of messages sent at instants ``sent`` (-1: none, inf)."""
    sent = np.asarray(sent)
    return np.where(sent >= 0, control_t[k] - control_t[np.maximum(sent, 0)], np.inf)


def uses_network(sc: Scenario) -> bool:
    """Whether the sampled loop's law goes over the network's channels: a ``network``, or the
    leader-follower baseline (whose followers hear their leaders over links)."""
    return sc.network is not None or sc.leader_follower is not None


# ------------------------------------------------------------------------------------------- deliveries
@dataclass(frozen=True)
class Deliveries:
    """What the channels delivered, realised before the run.

    Attributes
    ----------
    control_t : (n_c,) the control instants [s]
    send_steps : (n_s,) the control instants (indices) at which messages are sent
    latest : (L, n_c) index of the control instant at which the latest message link l has delivered by
        instant k was sent; -1 while it has delivered nothing
    lost : (L, n_s) bool, message lost (channel or failure)
    failed : (L, n_s) bool, sent while the link was down
    arrival : (L, n_s) arrival times [s] (inf for lost messages)
    available : (L, n_s) the first control instant at or after each message's arrival (n_c: lost, or
        after the run): from then on its receiver holds it
    """

    control_t: np.ndarray
    send_steps: np.ndarray
    latest: np.ndarray
    lost: np.ndarray
    failed: np.ndarray
    arrival: np.ndarray
    available: np.ndarray

    def age(self, k: int) -> np.ndarray:
        """(L,) age t_k - t_send of each link's latest message at instant k [s]; inf where none."""
        return message_age(self.control_t, k, self.latest[:, k])

    def report(self) -> dict[str, object]:
        """Counts for ``Result.info``: messages sent, lost in the channel, lost to failures."""
        n_links, n_s = self.lost.shape
        sent = n_links * n_s
        lost = int(self.lost.sum())
        return {"links": n_links, "messages_sent": sent, "messages_lost": lost,
                "messages_lost_to_failures": int(self.failed.sum()),
                "loss_rate": lost / sent if sent else 0.0}


def link_channels(sc: Scenario, links: Links) -> list[Channel]:
    """The channel of each link: the network's defaults, overridden key by key by ``network.links`` (in order)."""
    net: Network = sc.network if sc.network is not None else Network()
    base = net.channel().model_dump()
    per = [dict(base) for _ in range(links.n_links)]
    index = links.index()
    for k, item in enumerate(net.links):
        changes = {key: getattr(item, key) for key in item.model_fields_set if key in Channel.model_fields}
        if "burst" in changes and "loss" not in changes:
            changes["loss"] = 0.0  # a link given its own loss model replaces the default one
        if "loss" in changes and "burst" not in changes:
            changes["burst"] = None
        for pair in selected_pairs(sc, item, f"network.links[{k + 1}]"):
            per[index[pair]].update(changes)
    return [Channel.model_validate(d) for d in per]


def deliver(sc: Scenario, links: Links, control_t: np.ndarray, seed: int) -> Deliveries:
    """Realise every channel of a run: sends, losses, failures, delays, and the latest message per instant.

    Parameters
    ----------
    sc : the Scenario (its ``network``; a missing one is a perfect network)
    links : the directed links
    control_t : (n_c,) control instants [s], multiples of ``sample_period`` from 0
    seed : the scenario's seed

    Returns
    -------
    Deliveries
    """
    net: Network = sc.network if sc.network is not None else Network()
    n_c = control_t.size
    h = float(control_t[1] - control_t[0]) if n_c > 1 else float(sc.sample_period or 1.0)  # (n_c = 1: unused)
    every = 1 if net.period is None else max(1, round(net.period / h))
    send_steps = np.arange(0, n_c, every)
    t_send = control_t[send_steps]
    n_s, n_l = send_steps.size, links.n_links
    channels = link_channels(sc, links)
    down = np.zeros((n_l, n_s), dtype=bool)
    index = links.index()
    keys = time_key(t_send)
    for k, f in enumerate(net.failures):
        span = (keys >= time_key(f.start)) & ((keys < time_key(f.end)) if f.end is not None else True)
        for pair in selected_pairs(sc, f, f"network.failures[{k + 1}]"):
            down[index[pair]] |= span
    lost = np.zeros((n_l, n_s), dtype=bool)
    arrival = np.full((n_l, n_s), np.inf)
    available = np.full((n_l, n_s), n_c, dtype=np.int64)
    latest = np.full((n_l, n_c), -1, dtype=np.int64)
    ckeys = time_key(control_t)
    for l in range(n_l):
        ch = channels[l]
        ss = np.random.SeedSequence(seed, spawn_key=(NETWORK_STREAM, int(links.sender[l]), int(links.receiver[l])))
        r_loss, r_state, r_delay = (np.random.default_rng(s) for s in ss.spawn(3))
        u_loss = r_loss.random(n_s)
        u_state = r_state.random(n_s)
        u_delay = r_delay.random(n_s)
        if ch.burst is not None:
            p_loss = np.where(gilbert_elliott_states(u_state, ch.burst), ch.burst.loss_bad, ch.burst.loss_good)
        else:
            p_loss = np.full(n_s, ch.loss)
        gone = (u_loss < p_loss) | down[l]
        # uniform on [0, jitter], or the inverse CDF of the exponential of mean jitter
        extra = ch.jitter * u_delay if ch.jitter_distribution == "uniform" else -ch.jitter * np.log1p(-u_delay)
        arr = np.where(gone, np.inf, t_send + ch.delay + extra)
        lost[l], arrival[l] = gone, arr
        ok = ~gone
        step = np.searchsorted(ckeys, time_key(arr[ok]), side="left")  # first instant at or after the arrival
        available[l, ok] = step
        keep = step < n_c
        best = np.full(n_c, -1, dtype=np.int64)
        np.maximum.at(best, step[keep], send_steps[ok][keep])
        latest[l] = np.maximum.accumulate(best)
    return Deliveries(control_t, send_steps, latest, lost, down, arrival, available)


def gilbert_elliott_states(u: np.ndarray, model: GilbertElliott) -> np.ndarray:
    """Bad-state indicator of the Gilbert-Elliott chain for one uniform draw ``u`` per message.

    The chain starts good; before message m it moves good -> bad when ``u[m] < p_good_bad`` and
    bad -> good when ``u[m] < p_bad_good``.
    """
    bad = np.empty(u.size, dtype=bool)
    state = False
    pgb, pbg = model.p_good_bad, model.p_bad_good
    for m, x in enumerate(u.tolist()):
        state = (x >= pbg) if state else (x < pgb)
        bad[m] = state
    return bad


# ------------------------------------------------------------------------------------ the channel set-up
@dataclass(frozen=True)
class Channels:
    """The channel set-up of a run, written once for every user of the network (the coupled law of the
    simulator, :class:`CoupledOverNetwork`, and of the runtime's agents,
    :class:`vsform.runtime.agent.RobotLaw`; the leader-follower baseline,
    :class:`vsform.sim.baselines.LeaderFollowerOverNetwork`): the directed links, what their channels
    deliver (realised before the run, :func:`deliver`) and the timeout rule (:func:`coupling_in_use`).

    Attributes
    ----------
    links : the directed links
    deliveries : what each link's channel delivers, and when
    timeout : ``network.timeout`` [s]
    policy : ``network.on_timeout``
    """

    links: Links
    deliveries: Deliveries
    timeout: float
    policy: TimeoutPolicy

    @classmethod
    def of(cls, sc: Scenario, links: Links, control_t: np.ndarray) -> Channels:
        """The channels of ``links`` in scenario ``sc`` (a missing ``network`` is a perfect one)."""
        net = sc.network if sc.network is not None else Network()
        return cls(links, deliver(sc, links, control_t, sc.seed), float(net.timeout), net.on_timeout)

    @property
    def control_t(self) -> np.ndarray:
        return self.deliveries.control_t

    def age(self, k: int, sent: np.ndarray) -> np.ndarray:
        """Age at instant ``k`` of messages sent at instants ``sent`` (-1: none) [s] (:func:`message_age`)."""
        return message_age(self.deliveries.control_t, k, sent)

    def fresh(self, k: int, sent: np.ndarray) -> np.ndarray:
        """Whether messages sent at instants ``sent`` (-1: none) are at most ``timeout`` old at instant ``k``."""
        return self.age(k, sent) <= self.timeout + _EPS

    def in_use(self, k: int, active: np.ndarray, sent_here: np.ndarray,
               sent_there: np.ndarray | None = None) -> np.ndarray:
        """The timeout rule at instant ``k`` (:func:`coupling_in_use`), elementwise over any links.

        Parameters
        ----------
        active : (M,) the links' edges are in the graph now
        sent_here : (M,) send instant of the latest message held on each link (-1: none)
        sent_there : (M,) send instant of the latest message the neighbour holds on the reverse link
            (-1: none); None for links without a reverse (leader -> follower)
        """
        there = np.ones(np.shape(sent_here), dtype=bool) if sent_there is None else self.fresh(k, sent_there)
        return coupling_in_use(self.policy, active, np.asarray(sent_here) >= 0, self.fresh(k, sent_here), there)


@dataclass(frozen=True)
class CoupledChannels:
    """The coupled law's channels: both directions of every edge of every graph the run uses
    (:func:`~vsform.build.topology_of`: the graph and its ``network.schedule``; link 2e is i -> j, link
    2e + 1 is j -> i), with the coupling gains c~ of (18)-(20) of each link's edge.

    Attributes
    ----------
    topology : the union of the graphs and which edges are in force at each control instant
    channels : the links' channels and timeout rule
    edge_of : (L,) the edge of each link
    gains : (L, 3) (c~^x, c~^y, c~^theta) of each link's edge
    """

    topology: Topology
    channels: Channels
    edge_of: np.ndarray
    gains: np.ndarray

    @classmethod
    def of(cls, sc: Scenario, system: System, control_t: np.ndarray) -> CoupledChannels:
        g = system.graph
        topo = topology_of(sc, g.edges, np.stack([g.ct_x, g.ct_y, g.ct_theta], axis=-1), control_t)
        links = both_directions(topo.edges)
        edge_of = np.arange(links.n_links) // 2
        return cls(topo, Channels.of(sc, links, control_t), edge_of, topo.gains[edge_of])

    @property
    def links(self) -> Links:
        return self.channels.links

    def incoming(self, robot: int) -> np.ndarray:
        """The links into ``robot`` (0-based), in link order (the order the coupled sums run in)."""
        return np.flatnonzero(self.links.receiver == robot)

    def active(self, k: int) -> np.ndarray:
        """(L,) bool: whether each link's edge is in the graph at control instant ``k``."""
        return self.topology.active[self.topology.mode[k]][self.edge_of]


# -------------------------------------------------------------------------------------- the coupled law
class CoupledOverNetwork:
    """The law (16) or (36) of each robot from its own measured error and its neighbours' messages.

    A :class:`vsform.sim.timeline.ControlLaw`: called at control instant k with the measured states
    (N, k) and the desired motion there, it returns the :class:`~vsform.core.closed_loop.Evaluation` of that
    instant (n_t = 1). Every robot's coupled sums come from :func:`vsform.core.law.coupled_sum_local`
    over the neighbours it uses under the timeout policy (see the module docstring).
    """

    def __init__(self, sc: Scenario, system: System, control_t: np.ndarray) -> None:
        self._system = system
        self._coupled = coupled = CoupledChannels.of(sc, system, control_t)
        self._links = coupled.links
        self._link_gain = coupled.gains
        self._deliveries = coupled.channels.deliveries
        self._policy = coupled.channels.policy
        n, n_c = system.n_robots, control_t.size
        self._incoming = [coupled.incoming(i) for i in range(n)]
        self._c = np.stack([system.gains.c_x, system.gains.c_y, system.gains.c_theta], axis=-1)
        self._dynamic = system.law == "dynamic"
        self._err = np.full((n_c, n, 3), np.nan)
        self._rate = np.full((n_c, n, 3), np.nan) if self._dynamic else None
        self._computed = np.zeros(n_c, dtype=bool)
        self._used = 0
        self._possible = 0
        self._age_sum = 0.0
        self._age_n = 0

    @property
    def deliveries(self) -> Deliveries:
        return self._deliveries

    def in_use(self, k: int) -> np.ndarray:
        """(L,) bool: the links whose latest message robot ``receiver[l]`` uses at instant k (the timeout
        rule of :meth:`Channels.in_use`; a message sent at an instant its sender had no pose yet -- the
        law not run -- is not a message)."""
        src = self._deliveries.latest[:, k]
        have = src >= 0
        have[have] = self._computed[src[have]]
        sent = np.where(have, src, -1)
        return self._coupled.channels.in_use(k, self._coupled.active(k), sent, sent[np.arange(sent.size) ^ 1])

    def __call__(self, k: int, t: float, measured: np.ndarray, desired: DesiredMotion) -> Evaluation:
        sysm, d = self._system, desired
        state = measured[None]
        err = tracking_error(state[..., :3], d.x, d.y, d.theta)  # (1, N, 3): what each robot computes of itself
        self._err[k] = err[0]
        if self._dynamic:
            vel = sysm.velocities(state)  # (29)'s state, or a plant's own (vsform.core.extension)
            assert vel is not None
            v_now, w_now = vel[..., 0], vel[..., 1]
            rate = tracking_error_rate(err, v_now, w_now, d.v, d.omega)
            self._rate[k] = rate[0]  # type: ignore[index]
        self._computed[k] = True
        use = self.in_use(k)
        src = np.maximum(self._deliveries.latest[:, k], 0)
        recv_err = self._err[src, self._links.sender]  # (L, 3) what each link's receiver holds
        if sysm.control is not None:  # a law of the user's own: each robot's, from what it holds
            return self._own_law(k, t, state, d, err, use, src, recv_err)
        sums = np.empty_like(err)
        for i, inc in enumerate(self._incoming):
            ls = inc[use[inc]]
            sums[0, i] = coupled_sum_local(self._c[i], self._link_gain[ls], err[0, i], recv_err[ls])
        self._count(k, use)
        if not self._dynamic:
            v_bar, omega_bar, _, _ = formation_law(d.v, d.omega, sums)
            deriv = kinematic_unicycle(state, v_bar, omega_bar)
            rate = tracking_error_rate(err, v_bar, omega_bar, d.v, d.omega)
            return Evaluation(d, err, rate, v_bar, omega_bar, v_bar, omega_bar, None, None, deriv)
        recv_rate = self._rate[src, self._links.sender]  # type: ignore[index]
        rate_sums = np.empty_like(rate)
        for i, inc in enumerate(self._incoming):
            ls = inc[use[inc]]
            rate_sums[0, i] = coupled_sum_local(self._c[i], self._link_gain[ls], rate[0, i], recv_rate[ls])
        v_bar, omega_bar, force, torque = formation_law(
            d.v, d.omega, sums, dv_d=d.dv, domega_d=d.domega, rate_sums=rate_sums, xe=err[..., 0], v=v_now,
            omega=w_now, gains=sysm.dynamic_gains, mass=sysm.mass, inertia=sysm.inertia)
        assert force is not None and torque is not None
        deriv = dynamic_unicycle(state, force, torque, sysm.mass, sysm.inertia)
        return Evaluation(d, err, rate, v_now, w_now, v_bar, omega_bar, force, torque, deriv)

    def _own_law(self, k: int, t: float, state: np.ndarray, d: DesiredMotion, err: np.ndarray, use: np.ndarray,
                 src: np.ndarray, recv_err: np.ndarray) -> Evaluation:
        """A user's law (:meth:`System.robot_law`), robot by robot, on the messages it uses."""
        sysm = self._system
        rate = self._rate[k][None] if self._dynamic else None  # type: ignore[index]
        recv_rate = self._rate[src, self._links.sender] if self._dynamic else None  # type: ignore[index]
        out = np.empty((4, 1, sysm.n_robots))
        for i, inc in enumerate(self._incoming):
            ls = inc[use[inc]]
            parts = sysm.robot_law(i, t, state[0, i], robot_desired(d, i), err[0, i],
                                   None if rate is None else rate[0, i], self._link_gain[ls], recv_err[ls],
                                   None if recv_rate is None else recv_rate[ls])
            out[:, 0, i] = [p[0, 0] for p in parts]
        self._count(k, use)
        u1, u2, v_bar, omega_bar = out
        if not self._dynamic:
            deriv = kinematic_unicycle(state, u1, u2)
            return Evaluation(d, err, tracking_error_rate(err, u1, u2, d.v, d.omega), u1, u2, u1, u2, None, None,
                              deriv)
        deriv = dynamic_unicycle(state, u1, u2, sysm.mass, sysm.inertia)
        assert rate is not None
        vel = sysm.velocities(state)
        assert vel is not None
        return Evaluation(d, err, rate, vel[..., 0], vel[..., 1], v_bar, omega_bar, u1, u2, deriv)

    def _count(self, k: int, use: np.ndarray) -> None:
        self._used += int(use.sum())
        self._possible += int(self._coupled.active(k).sum())
        age = self._deliveries.age(k)[use]
        self._age_sum += float(age.sum())
        self._age_n += int(age.size)

    def report(self) -> dict[str, object]:
        """Network counts for ``Result.info['network']``: messages, losses, how much coupling was in use."""
        out = self._deliveries.report()
        out["coupling_in_use"] = self._used / self._possible if self._possible else float("nan")
        out["mean_age_in_use"] = self._age_sum / self._age_n if self._age_n else float("nan")
        out["policy"] = self._policy
        return out
