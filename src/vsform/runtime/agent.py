"""One robot's controller as a process: its own law, from its own pose and its neighbours' messages.

:class:`RobotLaw` is robot i's part of the closed loop, evaluated with the simulator's law code --
:func:`vsform.core.tracking.tracking_error` (14), :func:`~vsform.core.tracking.tracking_error_rate`
(15)/(33), :func:`vsform.core.law.coupled_sum_local` (the row i of (18)-(20)), and
:func:`vsform.core.law.formation_law` ((16), or (30)-(36)) -- then the robot's wheels
(:meth:`vsform.sim.drive.WheelModel.velocity_command` / ``force_command``), exactly as the
sampled loop of :mod:`vsform.sim.sampled` and the networked law of :mod:`vsform.sim.network` compose them.

:class:`Agent` runs it over Zenoh. At each control instant k (the world's :class:`PoseMsg`):

1. it computes its error e_i(t_k) (and rate) from the pose it received and publishes a
   :class:`StateMsg` (at the send instants of ``network.period``);
2. it waits for its neighbours' StateMsg of instant k -- lockstep: from every neighbour the world
   lists as a member of the step and that is alive; realtime: at most ``gather`` of a period;
3. the messages pass through the scenario's simulated channels (``network``: the simulator's channel
   set-up, :class:`vsform.sim.network.CoupledChannels` -- lost, delayed, out of order), and the latest message received
   from each neighbour is kept (an older one never replaces a newer one);
4. under the ``drop_both`` timeout policy it publishes an :class:`AckMsg` (what it has heard; lockstep
   waits for its neighbours' acks): edge {i, j} is used iff i's latest message from j and j's latest
   from i are both at most ``network.timeout`` old -- the handshake that :mod:`vsform.sim.network`
   idealises, here carried by messages (acks are not subject to the simulated channel);
5. it evaluates its law and publishes its wheel command (:class:`CommandMsg`).

Messages that fail validation are dropped and counted (``malformed``); valid messages from robots that
are not its neighbours in any graph of the run are ignored and counted (``non_neighbour``). The
counters go to the recorder (:class:`AgentReport`) when the run ends.
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from types import FrameType

import numpy as np

from vsform.build import build_system
from vsform.config.load import scenario_from_dict
from vsform.config.realistic import Actuation
from vsform.config.scenario import Scenario
from vsform.core.closed_loop import robot_desired
from vsform.core.law import (
    DynamicGains,
)
from vsform.core.tracking import tracking_error, tracking_error_rate
from vsform.errors import VsformError
from vsform.runtime import messages as m
from vsform.runtime.bus import Bus, Item
from vsform.runtime.config import RuntimeConfig, read_config
from vsform.runtime.security import open_bus, security_summary
from vsform.sim.drive import WheelModel
from vsform.sim.network import CoupledChannels
from vsform.sim.safety import filter_robot, safety_setup
from vsform.sim.sampled import DesiredTable, robot_profiles
from vsform.timebase import instants, time_key

_EPS = 1e-9
MAX_REPORTED = 5  # the reasons of the first few malformed / non-neighbour messages go into the report


@dataclass(frozen=True)
class Command:
    """A robot's command: body (v, omega) or (F, tau), wheels (right, left) or None, saturation flag."""

    body: tuple[float, float]
    wheels: tuple[float, float] | None
    saturated: bool


class RobotLaw:
    """Robot ``robot`` (0-based)'s law, channels and schedule, from the scenario alone.

    Attributes
    ----------
    control_t : (n_c,) control instants k * sample_period
    coupled : the run's channel set-up (:class:`vsform.sim.network.CoupledChannels`, the simulator's)
    incoming : (M,) its incoming links, in the order :class:`vsform.sim.network.CoupledOverNetwork` sums them
    senders : (M,) the neighbour sending on each incoming link (0-based)
    neighbours : the robots it may ever be coupled to (any graph of the run), 0-based, sorted
    send_every : messages are sent every ``send_every`` control instants
    """

    def __init__(self, sc: Scenario, robot: int) -> None:
        if sc.sample_period is None:
            raise ValueError("the runtime needs a sample_period")
        self.scenario = sc
        self.i = i = robot
        self.system = system = build_system(sc)
        self.dynamic = system.law == "dynamic"
        self.h = float(sc.sample_period)
        self.control_t = instants(self.h, sc.duration)
        # the simulator's channel set-up (vsform.sim.network); this robot uses its incoming links
        self.coupled = coupled = CoupledChannels.of(sc, system, self.control_t)
        self.timeout = coupled.channels.timeout
        self.policy = coupled.channels.policy
        self.incoming = coupled.incoming(i)
        self.senders = coupled.links.sender[self.incoming].astype(int)
        self.gain = coupled.gains[self.incoming]  # (M, 3)
        self.neighbours = sorted(set(self.senders.tolist()))
        self.link_of = {int(j): k for k, j in enumerate(self.senders)}
        deliveries = coupled.channels.deliveries
        self.send_steps = deliveries.send_steps
        self.send_every = int(self.send_steps[1] - self.send_steps[0]) if self.send_steps.size > 1 else 1
        self.lost = deliveries.lost[self.incoming]  # (M, n_s)
        self.avail = deliveries.available[self.incoming]  # (M, n_s) first instant it is held (n_c: never)
        self.desired = DesiredTable(system.formation, self.control_t)
        self.c = np.stack([system.gains.c_x, system.gains.c_y, system.gains.c_theta], axis=-1)[i]
        dg = system.dynamic_gains
        self.dyn_gains = DynamicGains(dg.c_vx[i:i + 1], dg.c_vv[i:i + 1], dg.c_omega[i:i + 1])
        self.mass = system.mass[i:i + 1]
        self.inertia = system.inertia[i:i + 1]
        self.wheels = WheelModel.from_profiles([robot_profiles(sc)[i]])
        act = sc.actuation if sc.actuation is not None else Actuation.model_validate({})
        self.saturation, self.quantise = act.saturation, act.quantise
        # the decentralised safety filter (vsform.sim.safety), whatever safety.mode says: no agent sees all
        self.safety = safety_setup(sc, system)
        self._safety_warm: np.ndarray | None = None

    @property
    def n_steps(self) -> int:
        return int(self.control_t.size)

    def is_send_step(self, k: int) -> bool:
        return k % self.send_every == 0

    def edge_active(self, k: int) -> np.ndarray:
        """(M,) bool: whether each incoming link's edge is in the graph at instant k (``network.schedule``)."""
        return self.coupled.active(k)[self.incoming]

    def error(self, k: int, state: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """Its error (14) at instant k from its measured state (3,) or (5,), and (dynamic law) its error
        rate (33) from its own velocity; each (3,)."""
        d = self.desired.at(k)
        i = slice(self.i, self.i + 1)
        s = np.asarray(state, dtype=float)[None, None, :]
        err = tracking_error(s[..., :3], d.x[:, i], d.y[:, i], d.theta[:, i])
        if not self.dynamic:
            return err[0, 0], None
        vel = self.system.velocities(s)  # (29)'s state, or a plant's own
        assert vel is not None
        rate = tracking_error_rate(err, vel[..., 0], vel[..., 1], d.v[:, i], d.omega[:, i])
        return err[0, 0], rate[0, 0]

    def command(
        self, k: int, state: np.ndarray, err: np.ndarray, rate: np.ndarray | None,
        use: np.ndarray, errors_j: np.ndarray, rates_j: np.ndarray | None,
        poses_j: list[np.ndarray | None] | None = None, pose_ages_j: np.ndarray | None = None, own_age: float = 0.0,
    ) -> Command:
        """Its law at instant k: (16) or (36) with the coupled sums over the links in ``use`` (M,) bool,
        ``errors_j`` / ``rates_j`` (M, 3) the latest received from each incoming link; then, with
        ``safety``, its decentralised safety filter (:func:`vsform.sim.safety.filter_robot`) from its own
        state (``own_age`` old) and ``poses_j`` (M,) the latest state each neighbour sent (None: none yet),
        ``pose_ages_j`` (M,) their ages [s]; then its wheels."""
        d = self.desired.at(k)
        i = self.i
        u1, u2, _, _ = self.system.robot_law(  # (16)/(36), or the scenario's own law (vsform.core.extension)
            i, float(self.control_t[k]), np.asarray(state, dtype=float), robot_desired(d, i), err, rate,
            self.gain[use], errors_j[use], None if rates_j is None else rates_j[use])
        if not self.dynamic:
            v_bar, omega_bar = self._safe(state, own_age, poses_j, pose_ages_j, u1[0], u2[0])
            wheel, body, sat = self.wheels.velocity_command(v_bar, omega_bar, self.saturation, self.quantise)
        else:
            f, tq = self._safe(state, own_age, poses_j, pose_ages_j, u1[0], u2[0])
            wheel, body, sat = self.wheels.force_command(f, tq, self.saturation)
        has = bool(self.wheels.has_profile[0])
        return Command((float(body[0, 0]), float(body[0, 1])),
                       (float(wheel[0, 0]), float(wheel[0, 1])) if has else None, bool(sat[0]))

    def _safe(self, state: np.ndarray, own_age: float, poses_j: list[np.ndarray | None] | None,
              ages_j: np.ndarray | None, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The law's body command (1,) + (1,) through the safety filter (unchanged without ``safety``)."""
        if self.safety is None:
            return a, b
        have = [l for l, p in enumerate(poses_j or []) if p is not None]
        width = 5 if self.dynamic else 3
        others = np.array([np.asarray(poses_j[l], dtype=float)[:width] for l in have]).reshape(-1, width)  # type: ignore[index]
        ids = self.senders[have] if have else np.zeros(0, dtype=int)
        ages = np.asarray(ages_j, dtype=float)[have] if (have and ages_j is not None) else np.zeros(len(have))
        res, _ = filter_robot(self.safety, self.i, np.asarray(state, dtype=float), own_age, others, ids, ages,
                              np.array([a[0], b[0]]), self._safety_warm)
        if res.active:
            self._safety_warm = res.u / (np.array([self.mass[0], self.inertia[0]]) if self.dynamic else 1.0)
        return res.u[0:1], res.u[1:2]

    def rest(self) -> Command:
        """The command before the robot's first pose arrives: wheels at rest / no force (as the sampled loop)."""
        return Command((0.0, 0.0), (0.0, 0.0) if bool(self.wheels.has_profile[0]) else None, False)

    def fresh(self, k: int, sent: np.ndarray) -> np.ndarray:
        """Whether messages sent at instants ``sent`` (-1: none) are at most ``timeout`` old at instant k."""
        return self.coupled.channels.fresh(k, sent)

    def in_use(self, k: int, latest: np.ndarray, their_view: np.ndarray) -> np.ndarray:
        """(M,) bool: the links whose latest message the law uses at instant k, by the timeout rule of
        :meth:`vsform.sim.network.Channels.in_use`. ``latest``: send instant of the latest message received
        on each link; ``their_view``: the send instant of the latest message each neighbour reports having
        from this robot (-1 none), as of its latest ack/state."""
        return self.coupled.channels.in_use(k, self.edge_active(k), latest, their_view)


# ------------------------------------------------------------------------------------------- process
class Agent:
    """Robot ``robot`` (1-based)'s agent process: :class:`RobotLaw` over the bus (see the module doc).

    Counters (in its :class:`~vsform.runtime.messages.AgentReport`): ``steps``; ``states_sent``,
    ``acks_sent``, ``commands_sent`` (one per instant, whatever the number of neighbours);
    ``states_received``, ``acks_received``; ``lost_in_channel`` / ``delayed_in_channel`` (by the
    simulated channels of ``network``); ``late`` (arrived after the instant it was sent for had been
    computed here); ``out_of_order`` (older than the latest held: not used); ``malformed``;
    ``non_neighbour``; ``wait_timeouts`` (lockstep: a wait for a neighbour gave up after
    ``step_timeout``); ``missed_poses`` (realtime: instants skipped because a newer pose had come);
    ``saturated`` (a wheel limit bound); ``couplings_dropped`` / ``couplings_restored`` (timeout policy);
    ``coupling_in_use`` (fraction of the graph's links used) and ``mean_age_in_use`` [s].
    ``notes`` holds the reasons of the first dropped messages.
    """

    def __init__(self, cfg: RuntimeConfig, robot: int, bus: Bus) -> None:
        self.cfg = cfg
        self.run = cfg.run
        self.robot = robot
        self.bus = bus
        sc = scenario_from_dict(cfg.scenario, "runtime configuration")
        if m.scenario_digest(sc.to_dict()) != cfg.digest:
            raise ValueError("the scenario of the configuration does not match its digest")
        if not 1 <= robot <= sc.n_robots:
            raise ValueError(f"--robot: expected 1..{sc.n_robots}; got {robot}")
        self.law = RobotLaw(sc, robot - 1)
        law = self.law
        n_links = law.senders.size
        self.latest = np.full(n_links, -1, dtype=np.int64)
        self.latest_err = np.zeros((n_links, 3))
        self.latest_rate = np.zeros((n_links, 3))
        self.latest_pose: list[np.ndarray | None] = [None] * n_links  # neighbours' states, for the safety filter
        self.pose_of: dict[tuple[int, int], np.ndarray] = {}  # (link, instant) -> the state that message carried
        self.pending: list[list[tuple[int, int, np.ndarray, np.ndarray | None]]] = [[] for _ in range(n_links)]
        self.their_view = np.full(n_links, -1, dtype=np.int64)
        self.view_stamp = np.full((n_links, 2), -1, dtype=np.int64)  # (k, phase) of the view held
        self.got_state = np.full(n_links, -1, dtype=np.int64)
        self.got_ack = np.full(n_links, -1, dtype=np.int64)
        self.alive: set[int] = set()
        self.gone: set[int] = set()
        self.world_alive = False
        self.world_seen = False
        self.measured: np.ndarray | None = None
        self.step = -1
        self._computed = False  # whether instant ``step`` has been computed
        self.poses: list[m.PoseMsg] = []
        self.finished = False
        self.used_prev = np.zeros(n_links, dtype=bool)
        self.ever_used = np.zeros(n_links, dtype=bool)
        self.kill_at = cfg.faults.kill.get(robot)
        self.counts: dict[str, int | float] = {
            k: 0 for k in ("steps", "states_sent", "acks_sent", "commands_sent", "states_received", "acks_received",
                           "lost_in_channel", "delayed_in_channel", "late", "out_of_order", "malformed",
                           "non_neighbour", "wait_timeouts", "missed_poses", "saturated", "couplings_dropped",
                           "couplings_restored")
        }
        self._used = 0
        self._possible = 0
        self._age_sum = 0.0
        self.notes: dict[str, list[str]] = {}

    # ---------------------------------------------------------------------------------- plumbing
    def start(self) -> None:
        """Subscribe, declare the liveliness token, wait for the world and the neighbours, declare ready."""
        run, b = self.run, self.bus
        b.subscribe(m.robot_key(run, self.robot, "pose"), "pose")
        b.subscribe(m.link_key(run, self.robot, "*", "state"), "state")
        b.subscribe(m.link_key(run, self.robot, "*", "ack"), "ack")
        b.subscribe(m.world_key(run, "done"), "done")
        b.subscribe(m.stop_key(run), "stop")
        b.watch(f"{m.PREFIX}/{run}/alive/**")
        b.token(m.alive_key(run, "robot", self.robot))
        wait_for = {j + 1 for j in self.law.neighbours} - set(self.cfg.faults.join)
        deadline = time.monotonic() + self.cfg.startup_timeout
        self.pump(lambda: self.world_alive and wait_for <= self.alive, deadline)
        b.token(m.ready_key(run, "robot", self.cfg.digest, self.robot))

    def event(self, what: str, detail: str = "", t: float | None = None) -> None:
        tt = t if t is not None else (float(self.law.control_t[max(self.step, 0)]))
        self.bus.put(m.world_key(self.run, "event"),
                     m.EventMsg(run=self.run, t=tt, source=f"agent {self.robot}", what=what, robot=self.robot,
                                detail=detail))

    def _bad(self, counter: str, detail: str) -> None:
        """Count a dropped message; keep the reasons of the first few for the report."""
        self.counts[counter] += 1
        notes = self.notes.setdefault(counter, [])
        if len(notes) < MAX_REPORTED:
            notes.append(detail)

    def pump(self, until: Callable[[], bool], deadline: float | None) -> bool:
        """Handle inbox items until ``until()`` holds (True) or the wall-clock ``deadline`` passes (False)."""
        return self.bus.pump(until, deadline, lambda: self.finished, self.dispatch)

    def dispatch(self, item: Item) -> None:
        if item.tag == "token":
            kind, role, robot, _ = m.parse_token(item.key)
            if kind != "alive":
                return
            if role == "robot" and robot is not None:
                if item.alive:
                    self.alive.add(robot)
                    self.gone.discard(robot)
                else:
                    self.alive.discard(robot)
                    self.gone.add(robot)
            elif role == "world":
                self.world_alive = bool(item.alive)
                self.world_seen |= bool(item.alive)
                if not item.alive and self.world_seen:
                    self.finished = True
            elif role == "launcher" and self.cfg.watch_launcher and not item.alive:
                self.finished = True
            return
        kinds: dict[str, type[m.BaseMessage]] = {"pose": m.PoseMsg, "state": m.StateMsg, "ack": m.AckMsg,
                                                 "done": m.DoneMsg, "stop": m.StopMsg}
        expect = kinds[item.tag]
        try:
            msg = m.decode(item.payload, run=self.run, key=item.key, expect=expect)
        except m.MalformedMessageError as exc:
            self._bad("malformed", f"{item.key}: {exc}")
            return
        if isinstance(msg, m.DoneMsg | m.StopMsg):
            self.finished = True
            return
        if isinstance(msg, m.PoseMsg):
            if msg.k >= self.law.n_steps:
                self._bad("malformed", f"pose of instant {msg.k} beyond the run ({self.law.n_steps} instants)")
                return
            if time_key(msg.t) != time_key(self.law.control_t[msg.k]):
                self._bad("malformed", f"pose of instant {msg.k} at t = {msg.t:g} s; instant {msg.k} is at "
                                       f"{self.law.control_t[msg.k]:g} s")
                return
            width = self.law.system.state_size  # (10): 3, (29): 5, a plant of the user's own: its state_size
            if msg.state is not None and len(msg.state) != width:
                self._bad("malformed", f"pose of {len(msg.state)} numbers; this robot's state has {width}")
                return
            self.poses.append(msg)
            return
        if not isinstance(msg, m.StateMsg | m.AckMsg):  # the kinds subscribed leave only these
            return
        j = msg.robot - 1
        link = self.law.link_of.get(j)
        if link is None:
            self._bad("non_neighbour", f"a {msg.kind} message from robot {msg.robot}, which is not a neighbour of "
                      f"robot {self.robot} in any graph of the run: ignored")
            return
        if msg.k >= self.law.n_steps or (isinstance(msg, m.StateMsg) and not self.law.is_send_step(msg.k)):
            self._bad("malformed", f"{msg.kind} message of robot {msg.robot} for instant {msg.k}, which is not a "
                      "send instant of the run")
            return
        if any(not -1 <= s <= msg.k for s in msg.hears.values()):  # nobody hears a message from the future
            self._bad("malformed", f"{msg.kind} message of robot {msg.robot} for instant {msg.k} claims to have "
                      f"heard an instant outside -1..{msg.k}: {msg.hears}")
            return
        if isinstance(msg, m.AckMsg):
            self.counts["acks_received"] += 1
            self.got_ack[link] = max(self.got_ack[link], msg.k)
            self._view(link, msg.k, 1, msg.hears)
            return
        self.counts["states_received"] += 1
        self.got_state[link] = max(self.got_state[link], msg.k)
        if msg.k < self.step or (msg.k == self.step and self._computed):
            self.counts["late"] += 1  # it arrived after the instant it was sent for was computed here
        self._view(link, msg.k, 0, msg.hears)
        if msg.error is None:
            return  # the sender has no pose yet: nothing to use
        if self.law.dynamic and msg.rate is None:
            self._bad("malformed", f"state message of robot {msg.robot} for instant {msg.k} has an error but no "
                      "error rate (the dynamic law (36) couples both)")
            return
        s_idx = msg.k // self.law.send_every
        if self.law.lost[link, s_idx]:
            self.counts["lost_in_channel"] += 1
            return
        avail = int(self.law.avail[link, s_idx])
        if avail > msg.k:
            self.counts["delayed_in_channel"] += 1
        self.pending[link].append((avail, msg.k, np.array(msg.error), None if msg.rate is None else np.array(msg.rate)))
        if msg.pose is not None:
            self.pose_of[(link, msg.k)] = np.array(msg.pose)

    def _view(self, link: int, k: int, phase: int, hears: dict[int, int]) -> None:
        if (k, phase) > tuple(self.view_stamp[link]):
            self.view_stamp[link] = (k, phase)
            self.their_view[link] = int(hears.get(self.robot, -1))

    def hears(self) -> dict[int, int]:
        return {int(j) + 1: int(self.latest[l]) for l, j in enumerate(self.law.senders)}

    # ---------------------------------------------------------------------------------- the step
    def all_in(self, got: np.ndarray, k: int, members: set[int]) -> bool:
        """Whether every neighbour taking part in this step (and not known to be dead by now) has sent
        its message of instant k (``got``: the latest instant received from each link)."""
        return all(got[l] >= k for l, j in enumerate(self.law.senders)
                   if (j + 1) in members and (j + 1) not in self.gone)

    def do_step(self, pose: m.PoseMsg) -> None:
        law, k, run = self.law, pose.k, self.run
        t = float(law.control_t[k])
        if self.kill_at is not None and t >= self.kill_at - _EPS:
            os.kill(os.getpid(), signal.SIGKILL)  # fault injection: die now, mid-run, like a crash
        self.step, self._computed = k, False
        self.counts["steps"] += 1
        if pose.state is not None:
            self.measured = np.array(pose.state, dtype=float)
        err = rate = None
        if self.measured is not None:
            err, rate = law.error(k, self.measured)
        lockstep = self.cfg.clock == "lockstep"
        members = set(pose.members)
        started = time.monotonic()
        gather_deadline = started + (self.cfg.step_timeout if lockstep else self.cfg.gather * law.h)
        if law.is_send_step(k):
            msg = m.StateMsg(run=run, robot=self.robot, k=k, t=t, error=None if err is None else tuple(err.tolist()),
                             rate=None if rate is None else tuple(rate.tolist()), hears=self.hears(),
                             pose=None if law.safety is None or self.measured is None
                             else self.measured.tolist()).encode()
            for j in law.neighbours:
                self.bus.put(m.link_key(run, j + 1, self.robot, "state"), msg)
            self.counts["states_sent"] += 1
            ok = self.pump(lambda: self.all_in(self.got_state, k, members), gather_deadline)
            if lockstep and not ok and not self.finished:
                self.counts["wait_timeouts"] += 1
        self._deliver(k)
        if law.policy == "drop_both" and law.senders.size:
            msg = m.AckMsg(run=run, robot=self.robot, k=k, hears=self.hears()).encode()
            for j in law.neighbours:
                self.bus.put(m.link_key(run, j + 1, self.robot, "ack"), msg)
            self.counts["acks_sent"] += 1
            if lockstep:
                ok = self.pump(lambda: self.all_in(self.got_ack, k, members), time.monotonic() + self.cfg.step_timeout)
                if not ok and not self.finished:
                    self.counts["wait_timeouts"] += 1
        if err is None:
            cmd = law.rest()
        else:
            use = law.in_use(k, self.latest, self.their_view)
            cmd = law.command(k, self.measured, err, rate, use, self.latest_err,  # type: ignore[arg-type]
                              self.latest_rate if law.dynamic else None, self.latest_pose,
                              t - law.control_t[np.maximum(self.latest, 0)],
                              t - pose.frame_time if pose.frame_time is not None else 0.0)
            self._coupling_stats(k, use)
        self._computed = True
        self.counts["saturated"] += int(cmd.saturated)
        self.bus.put(m.robot_key(run, self.robot, "cmd"), m.CommandMsg(
            run=run, robot=self.robot, k=k, t=t, body=cmd.body, wheels=cmd.wheels, saturated=cmd.saturated))
        self.counts["commands_sent"] += 1

    def _deliver(self, k: int) -> None:
        """Hand over the messages the channel has delivered by instant k; keep the latest of each link."""
        for l, queue in enumerate(self.pending):
            keep = []
            for avail, s, err, rate in queue:
                if avail > k:
                    keep.append((avail, s, err, rate))
                elif s > self.latest[l]:
                    self.latest[l] = s
                    self.latest_err[l] = err
                    self.latest_pose[l] = self.pose_of.pop((l, s), self.latest_pose[l])
                    if rate is not None:
                        self.latest_rate[l] = rate
                else:
                    self.counts["out_of_order"] += 1  # an older message never replaces a newer one
            self.pending[l] = keep

    def _coupling_stats(self, k: int, use: np.ndarray) -> None:
        topo = self.law.edge_active(k)
        self._used += int(use.sum())
        self._possible += int(topo.sum())
        ages = self.law.coupled.channels.age(k, self.latest[use])
        self._age_sum += float(ages.sum())
        t = float(self.law.control_t[k])
        for l in np.flatnonzero(use != self.used_prev):
            j = int(self.law.senders[l]) + 1
            if self.used_prev[l] and topo[l]:
                self.counts["couplings_dropped"] += 1
                self.event("coupling_dropped", f"robot {self.robot} drops its coupling to robot {j} (policy "
                           f"{self.law.policy}, timeout {self.law.timeout:g} s)", t)
            elif use[l] and self.ever_used[l]:
                self.counts["couplings_restored"] += 1
                self.event("coupling_restored", f"robot {self.robot} uses robot {j} again", t)
            elif use[l] and k > 0:
                self.event("coupling_started", f"robot {self.robot} hears robot {j}: coupled from now on", t)
        self.ever_used |= use
        self.used_prev = use.copy()

    def report(self) -> m.AgentReport:
        counts = dict(self.counts)
        counts["coupling_in_use"] = self._used / self._possible if self._possible else float("nan")
        counts["mean_age_in_use"] = self._age_sum / self._used if self._used else float("nan")
        counts = {k: v for k, v in counts.items() if not (isinstance(v, float) and not math.isfinite(v))}
        return m.AgentReport(run=self.run, robot=self.robot, counts=counts, last_step=self.step, notes=self.notes,
                             security=security_summary(self.bus))

    def run_loop(self) -> None:
        """Step on every pose message until the run is done, stopped, or the world is gone."""
        while not self.finished:
            if not self.poses:
                self.pump(lambda: bool(self.poses), time.monotonic() + 0.5)
                continue
            # realtime: if poses queued up while we were busy, the newest wins (count the skipped ones)
            pose = max(self.poses, key=lambda p: p.k)
            self.counts["missed_poses"] += len([p for p in self.poses if p.k < pose.k])
            self.poses.clear()
            if pose.k <= self.step:
                continue
            self.do_step(pose)
        self.bus.put(m.robot_key(self.run, self.robot, "report"), self.report())


def main(argv: list[str] | None = None) -> int:
    """``python -m vsform.runtime.agent CONFIG --robot I [--credentials FILE] [--connect EP]... [--listen EP]...``"""
    p = argparse.ArgumentParser(prog="python -m vsform.runtime.agent", description="one robot's agent")
    p.add_argument("config", help="the run's launch.json")
    p.add_argument("--robot", type=int, required=True, help="robot number (1-based)")
    p.add_argument("--credentials", default=None, help="this agent's credentials file (agent-I.json; an "
                   "authenticated run: the launcher writes it in the run's credentials/ folder)")
    p.add_argument("--connect", action="append", default=[], help="Zenoh endpoint to connect to (repeatable)")
    p.add_argument("--listen", action="append", default=[], help="Zenoh endpoint to listen on (repeatable)")
    a = p.parse_args(argv)

    cfg = read_config(a.config)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the launcher stops us (stop message / SIGTERM)
    if not cfg.secure:
        print("warning: an insecure run (--insecure): unauthenticated links and messages", flush=True)
    try:
        bus = open_bus(cfg, m.agent_role(a.robot), a.credentials, tuple(a.connect), tuple(a.listen))
    except VsformError as exc:
        print(f"error: {exc}", flush=True)
        return 2
    stop = {"now": False}

    def on_term(signum: int, frame: FrameType | None) -> None:
        stop["now"] = True
        raise SystemExit(0)

    signal.signal(signal.SIGTERM, on_term)
    try:
        agent = Agent(cfg, a.robot, bus)
        agent.start()
        agent.run_loop()
    finally:
        time.sleep(0.05)  # let the last messages leave
        bus.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
