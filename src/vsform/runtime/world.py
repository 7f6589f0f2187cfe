"""The plant process: the robots and the camera, on the timeline of the sampled loop.

The world is :func:`vsform.sim.sampled.simulate_sampled` with its controller taken out and put on
the bus. It builds the same plant (:func:`~vsform.sim.sampled.make_plant`: the ideal models (10)/(29)
advanced exactly between events, or MuJoCo), the same camera (frames every ``sensing.period`` with
seeded noise, drops and latency, from the same random streams) and the same actuation link (command
latency and loss), and processes the events of one instant in the same order: pose jumps, frames
taken, frames received, the control instant, commands applied, the output sample. At a control
instant it publishes each robot's latest received pose (:class:`~vsform.runtime.messages.PoseMsg`) and
takes the robots' wheel commands (:class:`~vsform.runtime.messages.CommandMsg`) instead of computing them:

- ``lockstep``: it waits for the command of instant k from every *member* of the step (the agents that
  are up and ready; one that dies is dropped as soon as Zenoh withdraws its liveliness token), so the
  run is deterministic and equals the sampled loop;
- ``realtime``: the instants follow the wall clock; a command is applied when it arrives (plus the
  actuation latency), whatever the instant.

Watchdog (the robots' firmware): a robot whose last command to reach it is older than
``command_timeout`` is stopped -- kinematic law: wheels at rest; dynamic law: braked to rest within one
sample (F = -m v / h, tau = -J omega / h with the plant's true m, J) -- at every instant until a command
reaches it again. The
true state on the output grid goes to the recorder (:class:`~vsform.runtime.messages.TruthMsg`).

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
from typing import Any

import numpy as np

from vsform.build import build_system
from vsform.config.load import scenario_from_dict
from vsform.config.realistic import Actuation, Sensing
from vsform.runtime import messages as m
from vsform.runtime.bus import Bus
from vsform.runtime.config import RuntimeConfig, read_config
from vsform.sim.drive import WheelModel, body_force, body_velocity
from vsform.sim.sampled import make_plant, robot_profiles, true_mass_inertia
from vsform.timebase import instants, output_grid, time_key

_EPS = 1e-9
STOP_GRACE = 10.0
"""Seconds the world, stopped while starting up, waits for the recorder before it ends the run."""


class World:
    """The world process of one run (see the module docstring)."""

    def __init__(self, cfg: RuntimeConfig, bus: Any) -> None:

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
        self.sensing = sc.sensing if sc.sensing is not None else Sensing.model_validate({})
        self.actuation = sc.actuation if sc.actuation is not None else Actuation.model_validate({})
        self.wheels = WheelModel.from_profiles(robot_profiles(sc))
        self.plant = make_plant(sc, system)
        self.true_mass, self.true_inertia = true_mass_inertia(sc, system)
        self.rng_noise, self.rng_drop, self.rng_loss = (
            np.random.default_rng(s) for s in np.random.SeedSequence(sc.seed).spawn(3))
        self.noise_scale = np.array([self.sensing.position_std, self.sensing.position_std, self.sensing.heading_std])
        self.command_timeout = cfg.command_timeout if cfg.command_timeout is not None else 5.0 * h
        self.control_t = instants(h, sc.duration)
        self.frame_t = instants(self.sensing.period if self.sensing.period is not None else h, sc.duration)
        self.grid = output_grid(sc.duration, sc.output_step)
        self.jumps = list(system.jumps)
        self.realtime = cfg.clock == "realtime"
        cands = [self.control_t, self.frame_t, self.grid, [j.time for j in self.jumps], [0.0, sc.duration],
                 self.frame_t + self.sensing.latency]
        if not self.realtime:  # realtime commands arrive when they arrive
            cands.append(self.control_t + self.actuation.latency)
        bps = np.unique(time_key(np.concatenate([np.asarray(c, dtype=float) for c in cands])))
        self.bps = bps[bps <= time_key(sc.duration)]
        # state
        self.alive: set[int] = set()
        self.ready: set[int] = set()
        self.recorder_ready = False
        self.stop_reason: str | None = None
        self.cmd_inbox: dict[int, m.CommandMsg] = {}  # lockstep: the commands of the current instant
        self.rt_cmds: deque[m.CommandMsg] = deque()  # realtime: commands as they arrive
        self.last_k = np.full(n, -1, dtype=np.int64)
        self.last_cmd_t = np.zeros(n)  # the watchdog counts from the start of the run
        self.stopped = np.zeros(n, dtype=bool)
        self.ever_member: set[int] = set()
        self.members: set[int] = set()
        self.t_now = 0.0
        self.join_at = {r: t for r, t in cfg.faults.join.items() if 1 <= r <= n}
        self.join_asked: set[int] = set()
        self.counts: dict[str, Any] = {k: 0 for k in (
            "frames", "frames_dropped", "commands", "commands_lost", "commands_saturated", "commands_received",
            "malformed", "late_commands", "missing_commands", "watchdog_stops", "wait_timeouts", "instants")}
        self.lateness: list[float] = []
        self.notes: list[str] = []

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

    def pump(self, until: Any, deadline: float | None) -> bool:
        return self.bus.pump(until, deadline, lambda: self.stop_reason is not None, self.dispatch)

    def drain(self) -> None:
        while (item := self.bus.get(0)) is not None:
            self.dispatch(item)

    def dispatch(self, item: Any) -> None:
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
        if self.realtime:
            self.rt_cmds.append(cmd)
        else:
            self.cmd_inbox[cmd.robot] = cmd

    def _malformed(self, key: str, why: Any) -> None:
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
        newly = stale & ~self.stopped
        for i in np.flatnonzero(newly):
            self.counts["watchdog_stops"] += 1
            self.event("watchdog_stop", int(i) + 1, f"no command reached robot {i + 1} for "
                       f"{t - self.last_cmd_t[i]:.3g} s (> {self.command_timeout:g} s): stopped")
        self.stopped |= stale
        self.stopped &= ~reached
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
                    ok = self.pump(lambda r=r: r in (self.ready & self.alive),
                                   time.monotonic() + self.cfg.startup_timeout)
                    if not ok and self.stop_reason is None:
                        self.event("join_failed", r, f"robot {r}'s agent did not come up within "
                                   f"{self.cfg.startup_timeout:g} s")
        current = {r for r in self.ready & self.alive if r not in self.join_at or r in self.join_asked}
        for r in sorted(current - self.members):
            self.event("agent_joined" if r in self.ever_member else "agent_up", r, f"robot {r}'s agent takes part")
        self.ever_member |= current
        self.members = current
        return current

    def _all_commands(self, k: int, members: set[int]) -> bool:
        """Whether every member of the step has sent its command of instant k (or is gone)."""
        return all((r in self.cmd_inbox and self.cmd_inbox[r].k >= k) or r not in self.alive for r in members)

    def publish_poses(self, k: int, t: float, measured: np.ndarray, seen: np.ndarray, taken: np.ndarray,
                      members: set[int]) -> None:
        """Each robot's latest received pose -- none to anybody until a frame of every robot has arrived:
        the sampled loop's controller holds every robot at rest until then, and so do the agents."""
        mem = sorted(members)
        located = bool(seen.all())
        for i in range(self.n):
            self.bus.put(m.robot_key(self.run, i + 1, "pose"), m.PoseMsg(
                run=self.run, robot=i + 1, k=k, t=t, state=measured[i].tolist() if located else None,
                frame_time=float(taken[i]) if located else None, members=mem))

    def run_loop(self) -> tuple[bool, int]:
        """Run the timeline; returns (complete, number of output samples published)."""
        n, plant, sens, act = self.n, self.plant, self.sensing, self.actuation
        k_state = self.system.state_size
        bps, n_bp = self.bps, self.bps.size

        def where(times: np.ndarray) -> np.ndarray:
            keys = time_key(times)
            idx = np.searchsorted(bps, keys)
            return np.where((idx < n_bp) & (bps[np.minimum(idx, n_bp - 1)] == keys), idx, n_bp)

        control_bp, frame_bp, grid_bp = where(self.control_t), where(self.frame_t), where(self.grid)
        frame_arrival_bp = where(self.frame_t + sens.latency)
        command_arrival_bp = where(self.control_t + act.latency)
        jump_bp = where(np.array([j.time for j in self.jumps], dtype=float))
        measured = np.zeros((n, k_state))
        taken = np.zeros(n)
        seen = np.zeros(n, dtype=bool)
        frames: deque[tuple[int, np.ndarray, np.ndarray, float]] = deque()
        commands: deque[tuple[int, np.ndarray, np.ndarray, np.ndarray]] = deque()
        rt_due: list[tuple[float, int, int, np.ndarray, np.ndarray]] = []  # realtime: (t, seq, robot, body, wheels)
        seq = 0
        jp = fp = cp = op = 0
        t_plant = 0.0
        t_wall0 = self.t_wall0 = time.monotonic()
        complete = True
        self.event("started", detail=f"{self.cfg.clock} clock, members {sorted(self._members(0.0))}")
        for b in range(n_bp):
            t = float(bps[b])
            if self.realtime:
                # wait for the wall clock, applying commands as they arrive (plus the actuation latency)
                while True:
                    self.drain()
                    now = time.monotonic() - t_wall0
                    while self.rt_cmds:
                        cmd = self.rt_cmds.popleft()
                        i = cmd.robot - 1
                        if cmd.k <= self.last_k[i]:
                            self.counts["late_commands"] += 1
                            continue
                        self.last_k[i] = cmd.k
                        arrive = max(now, t_plant)
                        self.counts["commands"] += 1
                        self.counts["commands_saturated"] += int(cmd.saturated)
                        if self.rng_loss.random() < act.loss:
                            self.counts["commands_lost"] += 1
                            continue
                        self.last_cmd_t[i] = arrive
                        self.stopped[i] = False
                        body, wheel = self._body_wheels(cmd)
                        heapq.heappush(rt_due, (arrive + act.latency, seq, i, body, wheel))
                        seq += 1
                    if rt_due and rt_due[0][0] <= min(now, t):
                        due, _, i, body, wheel = heapq.heappop(rt_due)
                        due = max(due, t_plant)
                        plant.advance(t_plant, due)
                        t_plant = due
                        mask = np.zeros(n, dtype=bool)
                        mask[i] = True
                        bb, ww = np.zeros((n, 2)), np.zeros((n, 2))
                        bb[i], ww[i] = body, wheel
                        plant.apply(bb, ww, mask)
                        continue
                    if now >= t or self.stop_reason is not None:
                        break
                    nxt = min(t, rt_due[0][0]) if rt_due else t
                    item = self.bus.get(max(0.0, nxt - now))
                    if item is not None:
                        self.dispatch(item)
                if t > t_plant:
                    plant.advance(t_plant, t)
                    t_plant = t
                self.lateness.append(time.monotonic() - t_wall0 - t)
            else:
                self.drain()
            if self.stop_reason is not None and op > 0:  # stopped: but never before the initial sample
                complete = False
                break
            self.t_now = t
            while jp < len(self.jumps) and jump_bp[jp] == b:
                plant.jump(self.jumps[jp].robot, self.jumps[jp].delta)
                jp += 1
            while fp < self.frame_t.size and frame_bp[fp] == b:
                meas = plant.state()
                meas[:, :3] += self.rng_noise.standard_normal((n, 3)) * self.noise_scale
                ok = self.rng_drop.random(n) >= sens.drop
                self.counts["frames"] += n
                self.counts["frames_dropped"] += int(n - ok.sum())
                frames.append((int(frame_arrival_bp[fp]), meas, ok, float(self.frame_t[fp])))
                fp += 1
            while frames and frames[0][0] == b:
                _, meas, ok, t_taken = frames.popleft()
                measured[ok] = meas[ok]
                taken[ok] = t_taken
                seen |= ok
            if cp < self.control_t.size and control_bp[cp] == b:
                self.counts["instants"] += 1
                members = self._members(t)
                self.publish_poses(cp, float(self.control_t[cp]), measured, seen, taken, members)
                body = np.zeros((n, 2))
                wheel = np.zeros((n, 2))
                fresh = np.zeros(n, dtype=bool)
                if not self.realtime:
                    k = cp
                    complete_step = self.pump(lambda k=k, members=members: self._all_commands(k, members),
                                              time.monotonic() + self.cfg.step_timeout)
                    if not complete_step and self.stop_reason is None:
                        self.counts["wait_timeouts"] += 1
                    for r, cmd in list(self.cmd_inbox.items()):
                        if cmd.k != k:
                            self.counts["late_commands"] += int(cmd.k < k)
                            del self.cmd_inbox[r]
                            continue
                        i = r - 1
                        body[i], wheel[i] = self._body_wheels(cmd)
                        fresh[i] = True
                        self.last_k[i] = k
                        self.counts["commands_saturated"] += int(cmd.saturated)
                    self.cmd_inbox.clear()
                    self.counts["missing_commands"] += len([r for r in members if not fresh[r - 1]])
                    sent = self.rng_loss.random(n) >= act.loss  # the link, as the sampled loop draws it
                    reached = fresh & sent
                    self.last_cmd_t[reached] = t
                    self.counts["commands"] += int(fresh.sum())
                    self.counts["commands_lost"] += int((fresh & ~sent).sum())
                    self._watchdog(t, reached)
                    commands.append((int(command_arrival_bp[cp]), wheel, body, reached))
                else:
                    self._watchdog(t, np.zeros(n, dtype=bool))
                cp += 1
            while commands and commands[0][0] == b:
                _, wheel_cmd, body_cmd, sent = commands.popleft()
                plant.apply(body_cmd, wheel_cmd, sent)
            if op < self.grid.size and grid_bp[op] == b:
                s = plant.state()
                self.bus.put(m.world_key(self.run, "truth"), m.TruthMsg(
                    run=self.run, index=op, t=float(self.grid[op]), state=s.tolist(),
                    velocity=[tuple(v) for v in plant.velocity().tolist()],
                    applied=[tuple(a) for a in plant.applied().tolist()]))
                op += 1
                if not np.all(np.isfinite(s)):
                    bad = int(np.argwhere(~np.all(np.isfinite(s), axis=-1))[0][0])
                    self.event("diverged", bad + 1, f"the state of robot {bad + 1} is not finite at t = {t:g} s")
                    complete = False
                    break
            if self.stop_reason is not None and op > 0:
                complete = False
                break
            if not self.realtime and b + 1 < n_bp:
                plant.advance(t, float(bps[b + 1]))
        return complete, op

    def summary(self, complete: bool, samples: int) -> m.DoneMsg:
        counts = dict(self.counts)
        counts.update(clock=self.cfg.clock, command_timeout=self.command_timeout,
                      wall_s=time.monotonic() - getattr(self, "t_wall0", time.monotonic()),
                      members_at_end=sorted(self.members), stop_reason=self.stop_reason, malformed_notes=self.notes)
        if self.lateness:
            lat = np.asarray(self.lateness)
            counts.update(max_lateness_s=float(lat.max()), mean_lateness_s=float(lat.mean()))
        return m.DoneMsg(run=self.run, complete=complete, t_end=self.t_now, samples=samples, counts=counts)


def main(argv: list[str] | None = None) -> int:
    """``python -m vsform.runtime.world CONFIG [--connect EP]... [--listen EP]...``"""
    p = argparse.ArgumentParser(prog="python -m vsform.runtime.world", description="the plant and the camera")
    p.add_argument("config")
    p.add_argument("--connect", action="append", default=[])
    p.add_argument("--listen", action="append", default=[])
    a = p.parse_args(argv)

    cfg = read_config(a.config)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the launcher stops us with a stop message

    def on_term(signum: int, frame: Any) -> None:
        raise SystemExit(1)

    signal.signal(signal.SIGTERM, on_term)
    bus = Bus(cfg.bus(tuple(a.connect), tuple(a.listen)))
    try:
        world = World(cfg, bus)
        world.start()
        complete, samples = world.run_loop()
        bus.put(m.world_key(cfg.run, "done"), world.summary(complete, samples))
        time.sleep(0.1)  # let the last messages leave before the liveliness token goes
    finally:
        bus.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
