"""The plant process: the robots and the camera, on the simulator's sampled-data timeline.

The world runs :class:`vsform.sim.timeline.Timeline` -- the event loop of
:func:`vsform.sim.sampled.simulate_sampled` -- with the same plant (:func:`~vsform.sim.sampled.make_plant`:
the ideal models (10)/(29) advanced exactly between events, or MuJoCo), the same camera (frames every
``sensing.period`` with seeded noise, drops and latency, from the same random streams), the same
actuation link and command queue (latency and loss) and the same order of the events of one instant:
pose jumps, frames taken, frames received, the control instant, commands applied, the output sample.
What differs is the controller stage chain: instead of the law, the world publishes each robot's latest
received pose (:class:`~vsform.runtime.messages.PoseMsg`) and takes the robots' wheel commands
(:class:`~vsform.runtime.messages.CommandMsg`) from the bus; and the pace (how the timeline gets from
one event time to the next):

- ``lockstep``: at a control instant it waits for the command of instant k from every *member* of the
  step (the agents that are up and ready; one that dies is dropped as soon as Zenoh withdraws its
  liveliness token), so the run is deterministic and equals the sampled loop. The chain is
  commands from the bus -> :class:`~vsform.sim.timeline.Link` -> the robots' watchdog;
- ``realtime``: the event times follow the wall clock; a command is applied when it arrives (plus the
  actuation latency), whatever the instant. The chain is the poses published -> the watchdog.

Watchdog (the robots' firmware): a robot whose last command to reach it is older than
``command_timeout`` is stopped -- kinematic law: wheels at rest; dynamic law: braked to rest within one
sample (F = -m v / h, tau = -J omega / h with the plant's true m, J of (29)) -- at every instant until a
command reaches it again. The true state on the output grid goes to the recorder
(:class:`~vsform.runtime.messages.TruthMsg`).

Stop (a :class:`~vsform.runtime.messages.StopMsg`, or the launcher gone): the world ends the run at its
next instant, but never before the initial sample at t = 0; stopped while starting up, it first waits
up to ``STOP_GRACE`` seconds for the recorder, so that such a run is still written (stopped at t = 0).
"""

from __future__ import annotations

import argparse
import heapq
import signal
import sys
import time
from collections import deque
from collections.abc import Callable
from functools import partial
from types import FrameType

import numpy as np

from vsform.build import build_system
from vsform.config.load import scenario_from_dict
from vsform.errors import VsformError
from vsform.runtime import messages as m
from vsform.runtime.bus import Bus, Item
from vsform.runtime.config import RuntimeConfig, read_config
from vsform.runtime.security import open_bus, security_summary
from vsform.sim.drive import WheelModel, body_force, body_velocity
from vsform.sim.sampled import make_plant, robot_profiles, true_mass_inertia
from vsform.sim.timeline import Chain, Commands, Sensed, Stage, Timeline

_EPS = 1e-9
STOP_GRACE = 10.0
"""Seconds the world, stopped while starting up, waits for the recorder before it ends the run."""


class World:
    """The world process of one run (see the module docstring): the timeline's controller stages, its
    pace and its output, over the bus."""

    def __init__(self, cfg: RuntimeConfig, bus: Bus) -> None:
        self.cfg, self.bus, self.run = cfg, bus, cfg.run
        sc = scenario_from_dict(cfg.scenario, "runtime configuration")
        if m.scenario_digest(sc.to_dict()) != cfg.digest:
            raise ValueError("the scenario of the configuration does not match its digest")
        if sc.sample_period is None:
            raise ValueError("the runtime needs a sample_period")
        self.sc = sc
        self.system = system = build_system(sc)
        self.n = n = system.n_robots
        self.h = h = float(sc.sample_period)
        self.realtime = cfg.clock == "realtime"
        self.plant = make_plant(sc, system)
        # realtime commands arrive when they arrive: not through the timeline's command queue
        self.timeline = Timeline(sc, system, self.plant, queued_commands=not self.realtime)
        self.control_t, self.grid = self.timeline.control_t, self.timeline.grid
        self.actuation = self.timeline.actuation
        self.wheels = WheelModel.from_profiles(robot_profiles(sc))
        self.true_mass, self.true_inertia = true_mass_inertia(sc, system)
        self.command_timeout = cfg.command_timeout if cfg.command_timeout is not None else 5.0 * h
        # state
        self.alive: set[int] = set()
        self.ready: set[int] = set()
        self.recorder_ready = False
        self.stop_reason: str | None = None
        self.cmd_inbox: dict[int, m.CommandMsg] = {}  # lockstep: the commands of the current instant
        self.rt_cmds: deque[m.CommandMsg] = deque()  # realtime: commands as they arrive
        # realtime: commands on their way, (due time, seq, robot, body, wheels)
        self.rt_due: list[tuple[float, int, int, np.ndarray, np.ndarray]] = []
        self.rt_seq = 0
        self.t_plant = 0.0  # the plant's time (the pace's)
        self.t_wall0: float | None = None
        self.last_k = np.full(n, -1, dtype=np.int64)
        self.last_cmd_t = np.zeros(n)  # the watchdog counts from the start of the run
        self.commands_from = np.zeros(n, dtype=np.int64)  # commands received from each robot's agent
        self.stopped_robots = np.zeros(n, dtype=bool)
        self.ever_member: set[int] = set()
        self.members: set[int] = set()
        self.join_at = {r: t for r, t in cfg.faults.join.items() if 1 <= r <= n}
        self.join_asked: set[int] = set()
        self.counts: dict[str, int] = {k: 0 for k in (
            "commands_received", "malformed", "late_commands", "missing_commands", "watchdog_stops",
            "wait_timeouts", "instants")}
        self.lateness: list[float] = []
        self.notes: list[str] = []

    @property
    def t_now(self) -> float:
        """The event time the timeline is at [s]."""
        return self.timeline.now

    # ------------------------------------------------------------------------------------ plumbing
    def event(self, what: str, robot: int | None = None, detail: str = "") -> None:
        self.bus.put(m.world_key(self.run, "event"), m.EventMsg(run=self.run, t=self.t_now, source="world",
                                                                what=what, robot=robot, detail=detail))

    def start(self) -> None:
        run, b = self.run, self.bus
        b.subscribe(m.robots_key(run, "cmd"), "cmd")
        b.subscribe(m.stop_key(run), "stop")
        b.watch(f"{m.PREFIX}/{run}/alive/**")
        b.watch(f"{m.PREFIX}/{run}/ready/**")
        b.token(m.alive_key(run, "world"))
        expected = set(range(1, self.n + 1)) - set(self.join_at)
        deadline = time.monotonic() + self.cfg.startup_timeout
        ok = self.pump(lambda: self.recorder_ready and expected <= (self.ready & self.alive), deadline)
        if self.stop_reason is not None and not self.recorder_ready:
            # stopped while starting up: the run still ends with its initial sample and the done
            # message, so the recorder (started with us) must be listening -- wait a little for it
            self.bus.pump(lambda: self.recorder_ready, time.monotonic() + min(STOP_GRACE, self.cfg.startup_timeout),
                          lambda: False, self.dispatch)
        if not ok and self.stop_reason is None:
            missing = sorted(expected - (self.ready & self.alive))
            self.event("missing_at_start", detail=f"started without robots {missing}"
                       + ("" if self.recorder_ready else " and without the recorder"))

    def pump(self, until: Callable[[], bool], deadline: float | None) -> bool:
        return self.bus.pump(until, deadline, lambda: self.stop_reason is not None, self.dispatch)

    def drain(self) -> None:
        while (item := self.bus.get(0)) is not None:
            self.dispatch(item)

    def dispatch(self, item: Item) -> None:
        if item.tag == "token":
            kind, role, robot, digest = m.parse_token(item.key)
            if role == "robot" and robot is not None and 1 <= robot <= self.n:
                if kind == "alive":
                    if item.alive:
                        self.alive.add(robot)
                    else:
                        if robot in self.alive:
                            self.event("agent_lost", robot, f"robot {robot}'s agent is gone (liveliness withdrawn)")
                        self.alive.discard(robot)
                        self.ready.discard(robot)
                elif kind == "ready":
                    if digest != self.cfg.digest:
                        self.event("digest_mismatch", robot, f"robot {robot}'s agent holds another scenario "
                                   f"({digest}); it is not admitted")
                    elif item.alive:
                        self.ready.add(robot)
                    else:
                        self.ready.discard(robot)
            elif role == "recorder" and kind == "ready" and digest == self.cfg.digest:
                self.recorder_ready = bool(item.alive)
            elif role == "launcher" and kind == "alive" and not item.alive and self.cfg.watch_launcher:
                self.stop_reason = "the launcher is gone"
            return
        if item.tag == "stop":
            try:
                msg = m.decode(item.payload, run=self.run, expect=m.StopMsg)
            except m.MalformedMessageError as exc:
                self._malformed(item.key, exc)
                return
            self.stop_reason = msg.reason or "stopped"
            return
        try:
            cmd = m.decode(item.payload, run=self.run, key=item.key, expect=m.CommandMsg)
        except m.MalformedMessageError as exc:
            self._malformed(item.key, exc)
            return
        i = cmd.robot - 1
        if not 0 <= i < self.n or cmd.k >= self.control_t.size:
            self._malformed(item.key, f"robot {cmd.robot}, instant {cmd.k}: not in this run")
            return
        if bool(self.wheels.has_profile[i]) and cmd.wheels is None:
            self._malformed(item.key, f"robot {cmd.robot} has a profile: its command must give wheel values")
            return
        self.counts["commands_received"] += 1
        self.commands_from[i] += 1
        if self.realtime:
            self.rt_cmds.append(cmd)
        else:
            self.cmd_inbox[cmd.robot] = cmd

    def _malformed(self, key: str, why: object) -> None:
        """Count a dropped message; keep the reasons of the first few for the summary."""
        self.counts["malformed"] += 1
        if len(self.notes) < 5:
            self.notes.append(f"{key}: {why}")

    # ---------------------------------------------------------------------------------- commands
    def _body_wheels(self, cmd: m.CommandMsg) -> tuple[np.ndarray, np.ndarray]:
        """A command's body values and wheel values; for a robot with a profile the body values are
        those its wheels make (the robot obeys its wheels)."""

        i = cmd.robot - 1
        body = np.array(cmd.body, dtype=float)
        if cmd.wheels is None:
            return body, np.zeros(2)
        w = np.array(cmd.wheels, dtype=float)
        r, L = self.wheels.r[i], self.wheels.L[i]
        f = body_velocity if self.system.law == "kinematic" else body_force
        a, c = f(w[0], w[1], r, L)
        return np.array([a, c], dtype=float), w

    def _stop_command(self) -> tuple[np.ndarray, np.ndarray]:
        """(body, wheels) (N, 2) of the watchdog's stop for every robot: rest, or braking (dynamic)."""
        n = self.n
        if self.system.law == "kinematic":
            wheel, body, _ = self.wheels.velocity_command(np.zeros(n), np.zeros(n), self.actuation.saturation, False)
            return body, wheel
        vel = self.plant.velocity()
        force = -self.true_mass * vel[:, 0] / self.h
        torque = -self.true_inertia * vel[:, 1] / self.h
        wheel, body, _ = self.wheels.force_command(force, torque, self.actuation.saturation)
        return body, wheel

    def _watchdog(self, t: float, reached: np.ndarray) -> None:
        """The robots' command watchdog at instant t: a robot whose last command to reach it (``reached``:
        this instant's) is older than ``command_timeout`` is stopped (kinematic: wheels at rest; dynamic:
        the brake), at every instant until a command reaches it again."""
        stale = ~reached & (t - self.last_cmd_t > self.command_timeout + _EPS)
        newly = stale & ~self.stopped_robots
        for i in np.flatnonzero(newly):
            self.counts["watchdog_stops"] += 1
            self.event("watchdog_stop", int(i) + 1, f"no command reached robot {i + 1} for "
                       f"{t - self.last_cmd_t[i]:.3g} s (> {self.command_timeout:g} s): stopped")
        self.stopped_robots |= stale
        self.stopped_robots &= ~reached
        if stale.any():
            body, wheel = self._stop_command()
            self.plant.apply(body, wheel, stale)

    # ---------------------------------------------------------------------------------- the step
    def _members(self, t: float) -> set[int]:
        for r, tj in self.join_at.items():
            if r not in self.join_asked and t >= tj - _EPS:
                self.join_asked.add(r)
                self.event("join_due", r, f"robot {r}'s agent is due to join at t = {tj:g} s")
                if not self.realtime:  # lockstep: wait for it here, so the join instant is deterministic
                    ok = self.pump(partial(self._is_up, r), time.monotonic() + self.cfg.startup_timeout)
                    if not ok and self.stop_reason is None:
                        self.event("join_failed", r, f"robot {r}'s agent did not come up within "
                                   f"{self.cfg.startup_timeout:g} s")
        current = {r for r in self.ready & self.alive if r not in self.join_at or r in self.join_asked}
        for r in sorted(current - self.members):
            self.event("agent_joined" if r in self.ever_member else "agent_up", r, f"robot {r}'s agent takes part")
        self.ever_member |= current
        self.members = current
        return current

    def _is_up(self, robot: int) -> bool:
        return robot in (self.ready & self.alive)

    def _all_commands(self, k: int, members: set[int]) -> bool:
        """Whether every member of the step has sent its command of instant k (or is gone)."""
        return all((r in self.cmd_inbox and self.cmd_inbox[r].k >= k) or r not in self.alive for r in members)

    def publish_poses(self, sensed: Sensed, members: set[int]) -> None:
        """Each robot's latest received pose -- none to anybody until a frame of every robot has arrived:
        the sampled loop's controller holds every robot at rest until then, and so do the agents."""
        mem = sorted(members)
        located = sensed.located
        k, measured, taken = sensed.k, sensed.measured, sensed.taken
        t = float(self.control_t[k])
        for i in range(self.n):
            self.bus.put(m.robot_key(self.run, i + 1, "pose"), m.PoseMsg(
                run=self.run, robot=i + 1, k=k, t=t, state=measured[i].tolist() if located else None,
                frame_time=float(taken[i]) if located else None, members=mem))

    # ------------------------------------------------------------------- the controller stages
    def poses_out(self, sensed: Sensed, commands: Commands) -> Commands:
        """Realtime stage: publish the poses of the instant; the commands come on their own time."""
        self.counts["instants"] += 1
        self.publish_poses(sensed, self._members(sensed.t))
        return commands

    def commands_in(self, sensed: Sensed, commands: Commands) -> Commands:
        """Lockstep stage (in place of the law): publish the poses of instant k, wait for every member's
        command of instant k (at most ``step_timeout``), and issue those that came (body and wheel
        values as the robots' wheels make them)."""
        self.counts["instants"] += 1
        k, n = sensed.k, self.n
        members = self._members(sensed.t)
        self.publish_poses(sensed, members)
        complete_step = self.pump(lambda: self._all_commands(k, members), time.monotonic() + self.cfg.step_timeout)
        if not complete_step and self.stop_reason is None:
            self.counts["wait_timeouts"] += 1
        body, wheel = np.zeros((n, 2)), np.zeros((n, 2))
        fresh, saturated = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
        for r, cmd in list(self.cmd_inbox.items()):
            if cmd.k != k:
                self.counts["late_commands"] += int(cmd.k < k)
                continue
            i = r - 1
            body[i], wheel[i] = self._body_wheels(cmd)
            fresh[i], saturated[i] = True, cmd.saturated
            self.last_k[i] = k
        self.cmd_inbox.clear()
        self.counts["missing_commands"] += len([r for r in members if not fresh[r - 1]])
        return Commands(body, wheel, fresh, saturated, commands.delivered)

    def watchdog(self, sensed: Sensed, commands: Commands) -> Commands:
        """The robots' firmware, after the link: a command that got through resets a robot's watchdog;
        a robot without one for longer than ``command_timeout`` is stopped now (:meth:`_watchdog`)."""
        reached = commands.delivered
        self.last_cmd_t[reached] = sensed.t
        self._watchdog(sensed.t, reached)
        return commands

    def stages(self) -> list[Stage]:
        """The controller chain of this clock (see the module docstring)."""
        if self.realtime:
            return [self.poses_out, self.watchdog]
        return [self.commands_in, self.timeline.link, self.watchdog]

    # ------------------------------------------------------------------------------ the pace
    def reach(self, t: float) -> None:
        """Bring the plant to event time ``t``: lockstep, exactly, then take what the bus has brought;
        realtime, when the wall clock gets there, applying commands as they arrive (plus the actuation
        latency, each lost with the link's probability)."""
        if not self.realtime:
            self._advance(t)
            self.drain()
            return
        assert self.t_wall0 is not None
        counts, link, latency = self.timeline.counts, self.timeline.link, self.actuation.latency
        while True:
            self.drain()
            now = time.monotonic() - self.t_wall0
            while self.rt_cmds:
                cmd = self.rt_cmds.popleft()
                i = cmd.robot - 1
                if cmd.k <= self.last_k[i]:
                    self.counts["late_commands"] += 1
                    continue
                self.last_k[i] = cmd.k
                arrive = max(now, self.t_plant)
                counts["commands"] += 1
                counts["commands_saturated"] += int(cmd.saturated)
                if link.lost():
                    counts["commands_lost"] += 1
                    continue
                self.last_cmd_t[i] = arrive
                self.stopped_robots[i] = False
                body, wheel = self._body_wheels(cmd)
                heapq.heappush(self.rt_due, (arrive + latency, self.rt_seq, i, body, wheel))
                self.rt_seq += 1
            if self.rt_due and self.rt_due[0][0] <= min(now, t):
                due, _, i, body, wheel = heapq.heappop(self.rt_due)
                self._advance(max(due, self.t_plant))
                mask = np.zeros(self.n, dtype=bool)
                mask[i] = True
                bb, ww = np.zeros((self.n, 2)), np.zeros((self.n, 2))
                bb[i], ww[i] = body, wheel
                self.plant.apply(bb, ww, mask)
                continue
            if now >= t or self.stop_reason is not None:
                break
            nxt = min(t, self.rt_due[0][0]) if self.rt_due else t
            item = self.bus.get(max(0.0, nxt - now))
            if item is not None:
                self.dispatch(item)
        self._advance(t)
        self.lateness.append(time.monotonic() - self.t_wall0 - t)

    def _advance(self, t: float) -> None:
        if t > self.t_plant:
            self.plant.advance(self.t_plant, t)
            self.t_plant = t

    def stopped(self) -> bool:
        return self.stop_reason is not None

    # ----------------------------------------------------------------------------- the output
    def sample(self, index: int, t: float, state: np.ndarray, velocity: np.ndarray, applied: np.ndarray) -> None:
        """Output sample ``index``: the true state to the recorder."""
        self.bus.put(m.world_key(self.run, "truth"), m.TruthMsg(
            run=self.run, index=index, t=t, state=state.tolist(),
            velocity=[tuple(v) for v in velocity.tolist()], applied=[tuple(a) for a in applied.tolist()]))

    def diverged(self, t: float, robot: int) -> None:
        self.event("diverged", robot, f"the state of robot {robot} is not finite at t = {t:g} s")

    def run_loop(self) -> tuple[bool, int]:
        """Run the timeline; returns (complete, number of output samples published)."""
        self.t_wall0 = time.monotonic()
        detail = f"{self.cfg.clock} clock, members {sorted(self._members(0.0))}"
        self.event("started", detail=detail)
        print(f"started: {detail}", flush=True)  # the log says where the run got to (a failure quotes it)
        return self.timeline.run(Chain(self.stages()), self, pace=self)

    def summary(self, complete: bool, samples: int) -> m.DoneMsg:
        counts: dict[str, object] = {**self.timeline.counts, **self.counts}
        wall = time.monotonic() - self.t_wall0 if self.t_wall0 is not None else 0.0
        counts.update(clock=self.cfg.clock, command_timeout=self.command_timeout, wall_s=wall,
                      members_at_end=sorted(self.members), stop_reason=self.stop_reason, malformed_notes=self.notes,
                      commands_per_robot=[int(c) for c in self.commands_from],
                      security=security_summary(self.bus))
        if self.lateness:
            lat = np.asarray(self.lateness)
            counts.update(max_lateness_s=float(lat.max()), mean_lateness_s=float(lat.mean()))
        return m.DoneMsg(run=self.run, complete=complete, t_end=self.t_now, samples=samples, counts=counts)


def main(argv: list[str] | None = None) -> int:
    """``python -m vsform.runtime.world CONFIG [--credentials FILE] [--connect EP]... [--listen EP]...``"""
    p = argparse.ArgumentParser(prog="python -m vsform.runtime.world", description="the plant and the camera")
    p.add_argument("config")
    p.add_argument("--credentials", default=None, help="the world's credentials file (an authenticated run)")
    p.add_argument("--connect", action="append", default=[])
    p.add_argument("--listen", action="append", default=[])
    a = p.parse_args(argv)

    cfg = read_config(a.config)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the launcher stops us with a stop message

    def on_term(signum: int, frame: FrameType | None) -> None:
        raise SystemExit(1)

    signal.signal(signal.SIGTERM, on_term)
    if not cfg.secure:
        print("warning: an insecure run (--insecure): unauthenticated links and messages", flush=True)
    try:
        bus = open_bus(cfg, m.WORLD, a.credentials, tuple(a.connect), tuple(a.listen))
    except VsformError as exc:
        print(f"error: {exc}", flush=True)
        return 2
    try:
        world = World(cfg, bus)
        world.start()
        complete, samples = world.run_loop()
        done = world.summary(complete, samples)
        bus.put(m.world_key(cfg.run, "done"), done)
        print(f"done at t = {done.t_end:g} s: {'complete' if complete else 'stopped'}, {samples} samples"
              + (f" ({world.stop_reason})" if world.stop_reason else ""), flush=True)
        time.sleep(0.1)  # let the last messages leave before the liveliness token goes
    finally:
        bus.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
