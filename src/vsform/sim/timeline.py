"""The sampled-data timeline: one event loop for the simulator's sampled loop and the runtime's world.

Everything that happens at a time in a sampled-data run -- perturbations, camera frames taken and
received, control instants, commands reaching the robots, output samples -- happens in
:meth:`Timeline.run`, in this order at one instant:

1. the plant is brought to the instant (:class:`Pace`; by default its exact solution between events:
   (10) under a held (v, omega), (29) under a held (F, tau), or MuJoCo's own steps);
2. pose jumps (perturbations);
3. camera frames taken (noise, drops) and frames received (after the sensing latency);
4. the control instant: the *controller stage chain* (see below) turns what was sensed into commands;
   the commands go into the command queue and reach the robots after the actuation latency;
5. commands applied (zero-order hold until the next one reaches the robot);
6. the output sample (so a sample shows the state just after a jump and the input held from then on).

The controller is a chain of :class:`Stage` s, each a function ``(sensed, commands) -> commands`` of the
:class:`Sensed` values of the instant and the :class:`Commands` built so far (the chain starts from
:meth:`Commands.none`). The simulator's chain is

    law (16)/(36) -> [filters, e.g. a safety filter] -> :class:`Actuate` (wheels) -> :class:`Link`

and the runtime's world's is ``commands from the bus -> Link -> the robots' watchdog``: the same timeline,
the law evaluated elsewhere. A filter is one more stage between the law and :class:`Actuate`: it reads
the sensed states and the law's body commands (``commands.body``) and returns changed ones.

Randomness (camera noise, dropped frames, lost commands) comes from three streams spawned from the
scenario's seed (:func:`streams`), so each is reproducible bit for bit and changing one (say the drop
rate) leaves the others' draws unchanged.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Protocol

import numpy as np

from vsform.config.realistic import Actuation, Sensing
from vsform.core.closed_loop import Evaluation, System
from vsform.core.formation import DesiredMotion
from vsform.sim.drive import WheelModel
from vsform.timebase import instants, output_grid, time_key

if TYPE_CHECKING:
    from vsform.config.scenario import Scenario


# ----------------------------------------------------------------------------------------------- plants
class PlantModel(Protocol):
    """What the timeline needs of a plant. States are (N, 3) kinematic (10) or (N, 5) dynamic (29)."""

    def state(self) -> np.ndarray: ...
    def velocity(self) -> np.ndarray: ...  # (N, 2) current (v, omega)
    def applied(self) -> np.ndarray: ...  # (N, 2) input held now: (v, omega) or (F, tau)
    def apply(self, body: np.ndarray, wheels: np.ndarray, mask: np.ndarray) -> None: ...
    def advance(self, t0: float, t1: float) -> None: ...
    def jump(self, robot: int, delta: tuple[float, float, float]) -> None: ...


# ------------------------------------------------------------------------------------ what flows in it
@dataclass(frozen=True)
class Sensed:
    """What the controller knows at control instant ``k``.

    Attributes
    ----------
    k : index of the control instant (``Timeline.control_t[k]``)
    t : the event time of the instant [s] (``time_key`` of ``control_t[k]``)
    measured : (N, 3) or (N, 5) each robot's latest *received* measured state (read-only: the
        timeline's own array)
    seen : (N,) bool, a frame of the robot has been received
    taken : (N,) time the latest received frame of each robot was taken [s] (0 before the first)
    """

    k: int
    t: float
    measured: np.ndarray
    seen: np.ndarray
    taken: np.ndarray

    @property
    def located(self) -> bool:
        """Whether a frame of every robot has arrived (the controller holds them all at rest until then)."""
        return bool(self.seen.all())


@dataclass(frozen=True)
class Commands:
    """The commands of one control instant, as they pass along the stage chain.

    Attributes
    ----------
    body : (N, 2) body inputs, (v, omega) [m/s, rad/s] for (10) or (F, tau) [N, N m] for (29): what
        the law asks for, then (after :class:`Actuate`) what the wheels make of it
    wheels : (N, 2) wheel speeds [rad/s] or torques [N m] (right, left); zeros for robots without a profile
    issued : (N,) bool, a command was issued for the robot at this instant
    saturated : (N,) bool, a wheel limit bound
    delivered : (N,) bool, the command crossed the actuation link (set by :class:`Link`); only
        delivered commands are applied
    """

    body: np.ndarray
    wheels: np.ndarray
    issued: np.ndarray
    saturated: np.ndarray
    delivered: np.ndarray

    @classmethod
    def none(cls, n: int) -> Commands:
        """Nothing issued for any of ``n`` robots: the start of the chain."""
        return cls(np.zeros((n, 2)), np.zeros((n, 2)), np.zeros(n, dtype=bool), np.zeros(n, dtype=bool),
                   np.zeros(n, dtype=bool))

    def issue(self, body: np.ndarray) -> Commands:
        """These body inputs (N, 2) issued to every robot (no wheel values yet, nothing saturated)."""
        n = body.shape[0]
        return replace(self, body=body, wheels=np.zeros((n, 2)), issued=np.ones(n, dtype=bool),
                       saturated=np.zeros(n, dtype=bool))


class Stage(Protocol):
    """One stage of the controller chain: the commands of instant ``sensed.k`` so far -> changed ones."""

    def __call__(self, sensed: Sensed, commands: Commands) -> Commands: ...


class Output(Protocol):
    """Where the output samples go: an array store (the simulator), the bus (the runtime's world)."""

    def sample(self, index: int, t: float, state: np.ndarray, velocity: np.ndarray, applied: np.ndarray) -> None:
        """Output sample ``index`` at ``t`` [s]: true state (N, k), actual (v, omega) (N, 2), input held (N, 2)."""

    def diverged(self, t: float, robot: int) -> None:
        """The state of ``robot`` (1-based) is not finite at ``t`` (after its sample): raise, or report."""


class Pace(Protocol):
    """How the timeline gets from one event time to the next, and whether it is to stop."""

    def reach(self, t: float) -> None:
        """Bring the plant (and whatever else moves) from the previous event time to ``t`` [s]."""

    def stopped(self) -> bool:
        """Whether the run is to end now (checked at every event time, never before the first sample)."""


class ExactPace:
    """The simulator's pace: the plant advanced between two event times by its own step (the exact
    solutions of (10)/(29) under a held input, or MuJoCo's fixed steps); never stopped."""

    def __init__(self, plant: PlantModel) -> None:
        self._plant = plant
        self._t = 0.0

    def reach(self, t: float) -> None:
        if t > self._t:
            self._plant.advance(self._t, t)
            self._t = t

    def stopped(self) -> bool:
        return False


# ------------------------------------------------------------------------------------------ the stages
class ControlLaw(Protocol):
    """A law the :class:`LawStage` runs: at control instant ``k`` (event time ``t``), from the measured
    states (N, k) and the desired motion there (n_t = 1), the
    :class:`~vsform.core.closed_loop.Evaluation` whose ``v``, ``omega`` (16) or ``force``, ``torque``
    (36) are the commands. The whole formation's law (:class:`vsform.sim.sampled.SystemLaw`), each
    robot's over the network (:class:`vsform.sim.network.CoupledOverNetwork`), or the leader-follower
    baseline (:class:`vsform.sim.baselines.LeaderFollowerOverNetwork`)."""

    def __call__(self, k: int, t: float, measured: np.ndarray, desired: DesiredMotion) -> Evaluation: ...

    def report(self) -> dict[str, object] | None:
        """What the law counted over the run (``Result.info['network']``), or None."""


class LawStage:
    """The law stage: the controller's law at every control instant, on the measured states.

    Until a frame of every robot has arrived the controller holds every robot at rest (zero body
    inputs: wheels at rest for (10), no force for (29)) and does not run the law.
    """

    def __init__(self, law: ControlLaw, desired: Callable[[int], DesiredMotion], law_kind: str) -> None:
        self.law, self._desired, self._dynamic = law, desired, law_kind == "dynamic"

    def __call__(self, sensed: Sensed, commands: Commands) -> Commands:
        n = sensed.measured.shape[0]
        if not sensed.located:
            return commands.issue(np.zeros((n, 2)))
        ev = self.law(sensed.k, sensed.t, sensed.measured, self._desired(sensed.k))
        if self._dynamic:
            assert ev.force is not None and ev.torque is not None
            return commands.issue(np.stack([ev.force[0], ev.torque[0]], axis=-1))
        return commands.issue(np.stack([ev.v_bar[0], ev.omega_bar[0]], axis=-1))  # (16): the law's (v, omega)


class Actuate:
    """The actuation stage: each robot's wheels (:meth:`~vsform.sim.drive.WheelModel.velocity_command`
    for (10), :meth:`~vsform.sim.drive.WheelModel.force_command` for (29)): wheel values, the body
    inputs they make, and where a limit bound. Robots without a profile pass their commands unchanged.
    """

    def __init__(self, wheels: WheelModel, actuation: Actuation, law: str) -> None:
        self._wheels, self._actuation, self._dynamic = wheels, actuation, law == "dynamic"

    def __call__(self, sensed: Sensed, commands: Commands) -> Commands:
        act, body = self._actuation, commands.body
        if self._dynamic:
            wheel, out, sat = self._wheels.force_command(body[:, 0], body[:, 1], act.saturation)
        else:
            wheel, out, sat = self._wheels.velocity_command(body[:, 0], body[:, 1], act.saturation, act.quantise)
        return replace(commands, body=out, wheels=wheel, saturated=sat)


class Link:
    """The actuation link: each issued command is lost with probability ``actuation.loss`` (the loss
    stream); ``delivered`` says which got through. Counts ``commands``, ``commands_lost`` and
    ``commands_saturated`` (of the issued ones) into the timeline's counts. Its latency is the
    timeline's command queue."""

    def __init__(self, rng: np.random.Generator, loss: float, counts: dict[str, int]) -> None:
        self._rng, self.loss, self._counts = rng, loss, counts

    def __call__(self, sensed: Sensed, commands: Commands) -> Commands:
        sent = self._rng.random(commands.issued.size) >= self.loss
        issued = commands.issued
        self._counts["commands"] += int(issued.sum())
        self._counts["commands_lost"] += int((issued & ~sent).sum())
        self._counts["commands_saturated"] += int((commands.saturated & issued).sum())
        return replace(commands, delivered=issued & sent)

    def lost(self) -> bool:
        """One draw of the loss stream for a single command (the realtime world, command by command)."""
        return bool(self._rng.random() < self.loss)


class Chain:
    """The controller: its stages applied in order, from :meth:`Commands.none`, at every control instant."""

    def __init__(self, stages: Sequence[Stage]) -> None:
        self.stages = tuple(stages)

    def __call__(self, sensed: Sensed) -> Commands:
        commands = Commands.none(sensed.measured.shape[0])
        for stage in self.stages:
            commands = stage(sensed, commands)
        return commands


def streams(seed: int) -> tuple[np.random.Generator, np.random.Generator, np.random.Generator]:
    """The sampled loop's random streams (camera noise, frame drops, command loss), spawned from ``seed``."""
    noise, drop, loss = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(3))
    return noise, drop, loss


# ------------------------------------------------------------------------------------------ the timeline
class Timeline:
    """The event loop of a sampled-data run (see the module docstring).

    Parameters
    ----------
    scenario : a scenario with a ``sample_period``
    system : its :class:`~vsform.core.closed_loop.System`
    plant : the plant the timeline drives
    queued_commands : whether commands issued at control instants go through the command queue (the
        actuation latency; the arrival times are event times). False for a controller whose commands
        arrive on their own time (the runtime's realtime clock).

    Raises
    ------
    ValueError
        If the scenario has no ``sample_period``.

    Attributes
    ----------
    control_t : (n_c,) control instants k h [s] (:func:`vsform.timebase.instants`)
    frame_t : (n_f,) camera frames [s] (every ``sensing.period``, default h)
    grid : (n_t,) output grid [s]
    times : every event time (:func:`vsform.timebase.time_key` values), in order
    link : the actuation link stage (:class:`Link`) on this run's loss stream
    counts : ``frames``, ``frames_dropped``, ``commands``, ``commands_lost``, ``commands_saturated``
    now : the event time being processed [s]
    """

    def __init__(self, scenario: Scenario, system: System, plant: PlantModel, *, queued_commands: bool = True) -> None:
        self.n, self.state_size = system.n_robots, system.state_size
        self.plant = plant
        self.duration = scenario.duration
        self.sensing = scenario.sensing if scenario.sensing is not None else Sensing.model_validate({})
        self.actuation = scenario.actuation if scenario.actuation is not None else Actuation.model_validate({})
        if scenario.sample_period is None:
            raise ValueError("the sampled-data timeline needs a sample_period")
        h = float(scenario.sample_period)
        self.rng_noise, self.rng_drop, rng_loss = streams(scenario.seed)
        self.noise_scale = np.array([self.sensing.position_std, self.sensing.position_std, self.sensing.heading_std])
        self.control_t = instants(h, self.duration)
        self.frame_t = instants(self.sensing.period if self.sensing.period is not None else h, self.duration)
        self.grid = output_grid(self.duration, scenario.output_step)
        self.jumps = list(system.jumps)
        self.queued_commands = queued_commands
        candidates = [self.control_t, self.frame_t, self.grid, [j.time for j in self.jumps], [0.0, self.duration],
                      self.frame_t + self.sensing.latency]
        if queued_commands:
            candidates.append(self.control_t + self.actuation.latency)
        times = np.unique(time_key(np.concatenate([np.asarray(c, dtype=float) for c in candidates])))
        self.times = times[times <= time_key(self.duration)]
        self.counts: dict[str, int] = {"frames": 0, "frames_dropped": 0, "commands": 0, "commands_lost": 0,
                                       "commands_saturated": 0}
        self.link = Link(rng_loss, self.actuation.loss, self.counts)
        self.now = 0.0

    def _where(self, t: np.ndarray) -> np.ndarray:
        """Index of each time among the event times; ``times.size`` (never) for one that is not there."""
        n_ev = self.times.size
        keys = time_key(t)
        idx = np.searchsorted(self.times, keys)
        return np.where((idx < n_ev) & (self.times[np.minimum(idx, n_ev - 1)] == keys), idx, n_ev)

    def run(
        self,
        controller: Callable[[Sensed], Commands],
        output: Output,
        pace: Pace | None = None,
        progress: Callable[[float, float], None] | None = None,
    ) -> tuple[bool, int]:
        """Run the timeline from t = 0 to the duration.

        Parameters
        ----------
        controller : the stage chain (:class:`Chain`), called at every control instant
        output : receives the output samples
        pace : default :class:`ExactPace` (the simulator); the runtime's world waits for the bus or the clock
        progress : called as ``progress(t, duration)`` about 100 times

        Returns
        -------
        complete, samples : whether the run reached its duration (not stopped, not diverged), and the
            number of output samples produced.
        """
        n, plant, sens = self.n, self.plant, self.sensing
        pace = pace if pace is not None else ExactPace(plant)
        times, n_ev = self.times, self.times.size
        control_ev, frame_ev, grid_ev = self._where(self.control_t), self._where(self.frame_t), self._where(self.grid)
        frame_arrival_ev = self._where(self.frame_t + sens.latency)
        command_arrival_ev = self._where(self.control_t + self.actuation.latency)
        jump_ev = self._where(np.array([j.time for j in self.jumps], dtype=float))
        measured = np.zeros((n, self.state_size))
        taken = np.zeros(n)
        seen = np.zeros(n, dtype=bool)
        frames: deque[tuple[int, np.ndarray, np.ndarray, float]] = deque()
        queue: deque[tuple[int, Commands]] = deque()
        counts = self.counts
        jp = fp = cp = op = 0
        report_every = max(1, n_ev // 100)
        for b in range(n_ev):
            t = float(times[b])
            pace.reach(t)
            if op > 0 and pace.stopped():  # stopped: but never before the initial sample
                return False, op
            self.now = t
            while jp < len(self.jumps) and jump_ev[jp] == b:
                plant.jump(self.jumps[jp].robot, self.jumps[jp].delta)
                jp += 1
            while fp < self.frame_t.size and frame_ev[fp] == b:
                meas = plant.state()
                meas[:, :3] += self.rng_noise.standard_normal((n, 3)) * self.noise_scale
                ok = self.rng_drop.random(n) >= sens.drop
                counts["frames"] += n
                counts["frames_dropped"] += int(n - ok.sum())
                frames.append((int(frame_arrival_ev[fp]), meas, ok, float(self.frame_t[fp])))
                fp += 1
            while frames and frames[0][0] == b:
                _, meas, ok, t_taken = frames.popleft()
                measured[ok] = meas[ok]
                taken[ok] = t_taken
                seen |= ok
            if cp < self.control_t.size and control_ev[cp] == b:
                commands = controller(Sensed(cp, t, measured, seen, taken))
                if self.queued_commands:
                    queue.append((int(command_arrival_ev[cp]), commands))
                cp += 1
            while queue and queue[0][0] == b:
                _, c = queue.popleft()
                plant.apply(c.body, c.wheels, c.delivered)
            if op < self.grid.size and grid_ev[op] == b:
                s = plant.state()
                output.sample(op, float(self.grid[op]), s, plant.velocity(), plant.applied())
                op += 1
                if not np.all(np.isfinite(s)):
                    output.diverged(t, int(np.argwhere(~np.all(np.isfinite(s), axis=-1))[0][0]) + 1)
                    return False, op
            if op > 0 and pace.stopped():
                return False, op
            if progress is not None and b % report_every == 0:
                progress(t, self.duration)
        if progress is not None:
            progress(self.duration, self.duration)
        return True, op
