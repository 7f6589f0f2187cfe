"""The sampled-data closed loop: camera, controller, wheels and plant, on one timeline.

The law is the paper's, evaluated by :meth:`vsform.core.closed_loop.System.evaluate` on the *measured* poses
every ``sample_period`` seconds; its output is held (zero-order hold) until the next command arrives.
Between two events the plant's input is constant, so the ideal kinematic plant (10) is advanced by
its exact solution (:func:`advance_kinematic`), the ideal dynamic plant (29) by the exact velocity and
heading and a Gauss-Legendre quadrature of the position (:func:`advance_dynamic`), and the MuJoCo
plant by its own fixed time step -- no adaptive solver steps over a hold.

Events at one instant are processed in this order: pose jumps (perturbations), camera frames taken,
frames received, the control step, commands applied, the output sample (so an output sample shows the
state just after a jump and the input held from that instant on). Randomness (noise, dropped frames,
lost commands) comes from three streams spawned from the scenario's seed, so each is reproducible bit
for bit and changing one (say the drop rate) leaves the others' draws unchanged.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, fields, replace
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from vsform.build import build_system
from vsform.config.profiles import RobotProfile
from vsform.config.realistic import Actuation, Sensing
from vsform.core.closed_loop import Evaluation, System
from vsform.core.formation import DesiredMotion, Formation
from vsform.core.unicycle import advance_dynamic, advance_kinematic, dynamic_unicycle
from vsform.errors import SimulationError
from vsform.record import record
from vsform.result import Result
from vsform.sim.baselines import LeaderFollowerOverNetwork
from vsform.sim.drive import WheelModel
from vsform.sim.integrate import SolverOptions, integrate
from vsform.sim.network import CoupledOverNetwork
from vsform.sim.physics import MujocoPlant
from vsform.timebase import instants, output_grid, time_key

if TYPE_CHECKING:
    from vsform.config.scenario import Scenario
    from vsform.result import Result
    from vsform.sim.integrate import SolverOptions


def realistic_loop_needed(scenario: Scenario) -> bool:
    """True when a scenario needs this module: a ``sample_period``, or plant mass/inertia of its own."""
    if scenario.sample_period is not None:
        return True
    return scenario.plant.mass is not None or scenario.plant.inertia is not None


def robot_profiles(scenario: Scenario) -> list[RobotProfile | None]:
    """Each robot's profile: its own, else ``defaults.profile``, else None (ideal actuation)."""
    default = scenario.defaults.profile
    return [r.profile if r.profile is not None else default for r in scenario.robots]


@dataclass(frozen=True)
class MismatchedSystem(System):
    """The closed loop of :class:`System` with the dynamic plant (29) driven by true mass and inertia
    ``plant_mass``, ``plant_inertia`` (N,) while the law (36) uses the model values ``mass``, ``inertia``.
    """

    plant_mass: np.ndarray | None = None
    plant_inertia: np.ndarray | None = None

    @classmethod
    def of(cls, system: System, plant_mass: np.ndarray, plant_inertia: np.ndarray) -> MismatchedSystem:
        base = {f.name: getattr(system, f.name) for f in fields(System)}
        return cls(**base, plant_mass=plant_mass, plant_inertia=plant_inertia)

    def evaluate(self, t: np.ndarray, state: np.ndarray, desired: DesiredMotion | None = None) -> Evaluation:
        """The law (36) with the model m, J; the plant (29) with the true ones."""
        ev = super().evaluate(t, state, desired)
        if self.law != "dynamic":
            return ev
        deriv = dynamic_unicycle(state, ev.force, ev.torque, self.plant_mass, self.plant_inertia)  # type: ignore[arg-type]
        return Evaluation(ev.desired, ev.error, ev.error_rate, ev.v, ev.omega, ev.v_bar, ev.omega_bar,
                          ev.force, ev.torque, deriv)


def true_mass_inertia(scenario: Scenario, system: System) -> tuple[np.ndarray, np.ndarray]:
    """The plant's true (m, J) per robot: ``plant.mass``/``inertia``, else the law's model values
    (ideal plant) or the profiles' values (MuJoCo)."""
    n = system.n_robots
    out = []
    for key, model in (("mass", system.mass), ("inertia", system.inertia)):
        given = scenario.plant.per_robot(key, n)  # type: ignore[arg-type]
        if given is not None:
            out.append(np.asarray(given, dtype=float))
        elif scenario.plant.type == "mujoco":
            out.append(np.array([getattr(p, key) for p in robot_profiles(scenario)], dtype=float))
        else:
            out.append(np.asarray(model, dtype=float).copy())
    return out[0], out[1]


# ----------------------------------------------------------------------------------------------- plants
class PlantModel(Protocol):
    """What the loop needs of a plant. States are (N, 3) kinematic or (N, 5) dynamic."""

    def state(self) -> np.ndarray: ...
    def velocity(self) -> np.ndarray: ...  # (N, 2) current (v, omega)
    def applied(self) -> np.ndarray: ...  # (N, 2) input held now: (v, omega) or (F, tau)
    def apply(self, body: np.ndarray, wheels: np.ndarray, mask: np.ndarray) -> None: ...
    def advance(self, t0: float, t1: float) -> None: ...
    def jump(self, robot: int, delta: tuple[float, float, float]) -> None: ...


class IdealKinematicPlant:
    """The kinematic unicycle (10) driven by the held (v, omega)."""

    def __init__(self, initial: np.ndarray) -> None:
        self._x = np.array(initial, dtype=float)
        self._u = np.zeros((self._x.shape[0], 2))

    def state(self) -> np.ndarray:
        return self._x.copy()

    def velocity(self) -> np.ndarray:
        return self._u.copy()

    def applied(self) -> np.ndarray:
        return self._u.copy()

    def apply(self, body: np.ndarray, wheels: np.ndarray, mask: np.ndarray) -> None:
        self._u[mask] = body[mask]

    def advance(self, t0: float, t1: float) -> None:
        self._x = advance_kinematic(self._x, self._u[:, 0], self._u[:, 1], t1 - t0)

    def jump(self, robot: int, delta: tuple[float, float, float]) -> None:
        self._x[robot, :3] += np.asarray(delta)


class IdealDynamicPlant(IdealKinematicPlant):
    """The dynamic unicycle (29) with true mass and inertia, driven by the held (F, tau).

    With wheels (``wheels``: a :class:`~vsform.sim.drive.WheelModel` whose robots have a
    ``max_wheel_speed``), a wheel at its speed limit gets no torque that would push it beyond (a motor
    cannot outrun its top speed): under constant (F, tau) each wheel's speed is linear in time, so
    :meth:`advance` splits the interval where a wheel reaches its limit and holds that wheel there, the
    other keeping its acceleration. ``speed_limited`` counts those events (robot-wheels reaching a limit).
    """

    def __init__(self, initial: np.ndarray, mass: np.ndarray, inertia: np.ndarray,
                 wheels: WheelModel | None = None) -> None:
        super().__init__(initial)
        self._m = np.asarray(mass, dtype=float)
        self._j = np.asarray(inertia, dtype=float)
        n = self._x.shape[0]
        if wheels is not None and bool(np.any(wheels.has_profile & np.isfinite(wheels.speed_limit))):
            self._r, self._L = wheels.r, wheels.L
            self._limit = np.where(wheels.has_profile, wheels.speed_limit, np.inf)
        else:
            self._r, self._L, self._limit = np.ones(n), np.ones(n), np.full(n, np.inf)
        self.speed_limited = 0

    def velocity(self) -> np.ndarray:
        return self._x[:, 3:5].copy()

    def advance(self, t0: float, t1: float) -> None:
        force, torque = self._u[:, 0], self._u[:, 1]
        if not np.isfinite(self._limit).any():
            self._x = advance_dynamic(self._x, force, torque, self._m, self._j, t1 - t0)
            return
        r, half_l, lim = self._r, 0.5 * self._L, self._limit[:, None]
        body_acc = np.stack([force / self._m, torque / self._j], axis=-1)  # (a, alpha)
        wheel_acc = np.stack([(body_acc[:, 0] + half_l * body_acc[:, 1]) / r,
                              (body_acc[:, 0] - half_l * body_acc[:, 1]) / r], axis=-1)  # (right, left)
        left = t1 - t0
        for _ in range(4 * self._x.shape[0] + 2):  # each wheel reaches its limit at most once per interval
            v, w = self._x[:, 3], self._x[:, 4]
            speed = np.stack([(v + half_l * w) / r, (v - half_l * w) / r], axis=-1)
            acc = np.where((np.abs(speed) >= lim * (1 - 1e-12)) & (speed * wheel_acc > 0), 0.0, wheel_acc)
            with np.errstate(divide="ignore", invalid="ignore"):
                t_hit = np.where(acc != 0.0, (np.sign(acc) * lim - speed) / acc, np.inf)
            t_hit = np.where(t_hit > 1e-15, t_hit, np.inf)
            dt = min(left, float(t_hit.min()))
            a = 0.5 * r * (acc[:, 0] + acc[:, 1])
            alpha = r * (acc[:, 0] - acc[:, 1]) / self._L
            self._x = advance_dynamic(self._x, a * self._m, alpha * self._j, self._m, self._j, dt)
            left -= dt
            hit = t_hit <= dt * (1 + 1e-12)
            if hit.any():  # land exactly on the limit (no overshoot from rounding)
                self.speed_limited += int(hit.sum())
                v, w = self._x[:, 3], self._x[:, 4]
                speed = np.stack([(v + half_l * w) / r, (v - half_l * w) / r], axis=-1)
                speed = np.where(hit, np.sign(speed) * lim, speed)
                self._x[:, 3] = 0.5 * r * (speed[:, 0] + speed[:, 1])
                self._x[:, 4] = r * (speed[:, 0] - speed[:, 1]) / self._L
            if left <= 1e-15:
                return


def make_plant(scenario: Scenario, system: System) -> PlantModel:
    """The plant of a scenario: ideal (10)/(29) (the dynamic one with the profiles' wheel speed limits)
    or MuJoCo (:mod:`vsform.sim.physics`)."""
    mass, inertia = true_mass_inertia(scenario, system)
    if scenario.plant.type == "mujoco":

        profiles = [p for p in robot_profiles(scenario) if p is not None]
        return MujocoPlant(profiles, system.initial_state, scenario.plant, system.law, mass, inertia)
    if system.law == "dynamic":
        wheels = WheelModel.from_profiles(robot_profiles(scenario))
        return IdealDynamicPlant(system.initial_state, mass, inertia, wheels)
    return IdealKinematicPlant(system.initial_state)


# ------------------------------------------------------------------------------------------- the loop
class DesiredTable:
    """The desired motion (12)-(13) at known sampling instants, computed in vectorised chunks.

    ``at(k)`` is the :class:`~vsform.core.formation.DesiredMotion` at ``times[k]`` alone (n_t = 1), the
    same numbers as ``formation.desired(times[k:k + 1])``.
    """

    def __init__(self, formation: Formation, times: np.ndarray, chunk: int = 2048) -> None:
        self._formation = formation
        self._times = np.asarray(times, dtype=float)
        self._chunk = chunk
        self._start = -1
        self._block: DesiredMotion | None = None

    def at(self, k: int) -> DesiredMotion:
        start = (k // self._chunk) * self._chunk
        if start != self._start:
            self._block = self._formation.desired(self._times[start:start + self._chunk])
            self._start = start
        d = self._block
        j = slice(k - start, k - start + 1)
        assert d is not None
        return DesiredMotion(t=d.t[j], pos=d.pos[:, j], theta=d.theta[j], v=d.v[j], omega=d.omega[j],
                             dv=d.dv[j], domega=d.domega[j], place=d.place[j])


ControlStep = Callable[[int, float, np.ndarray, DesiredMotion], Evaluation]
"""The law at control instant ``k`` (time ``t``) from the measured states (N, k) and the desired motion
there (n_t = 1): an :class:`~vsform.core.closed_loop.Evaluation` whose ``v``, ``omega`` (kinematic) or ``force``,
``torque`` (dynamic) are the commands."""


def control_step(scenario: Scenario, system: System, control_t: np.ndarray) -> ControlStep:
    """The law the sampled loop runs at its control instants ``control_t``.

    Hook for :mod:`vsform.sim.network`: a scenario with a ``network`` (or a ``leader_follower`` baseline)
    gets :class:`vsform.sim.network.CoupledOverNetwork` (or the leader-follower law), in which each robot evaluates the law from its own
    measured state and the messages its neighbours' channels delivered; otherwise
    :meth:`System.evaluate` on the measured states of all robots.
    """

    if scenario.leader_follower is not None:  # the leader-follower law over the links leader -> follower
        return LeaderFollowerOverNetwork(scenario, system, control_t)
    if scenario.network is not None:
        return CoupledOverNetwork(scenario, system, control_t)
    return lambda k, t, measured, desired: system.evaluate(np.array([t]), measured[None], desired)


def simulate_realistic(
    scenario: Scenario,
    *,
    options: SolverOptions | None = None,
    progress: Callable[[float, float], None] | None = None,
) -> Result:
    """Simulate a scenario with the realistic keys (see :func:`realistic_loop_needed`).

    With a ``sample_period``: the sampled-data loop of :func:`simulate_sampled`. Without one (only
    ``plant.mass``/``inertia`` differing from the law's values): the continuous closed loop with the
    mismatched dynamic plant, by the core integrator (``options`` as in :func:`vsform.sim.integrate.simulate`).
    """
    if scenario.sample_period is not None:
        return simulate_sampled(scenario, progress=progress)

    system = build_system(scenario)
    mass, inertia = true_mass_inertia(scenario, system)
    msys = MismatchedSystem.of(system, mass, inertia)
    if options is None:
        ig = scenario.integrator
        options = SolverOptions(ig.method, ig.rtol, ig.atol, ig.max_step)
    if "compiled" in {f.name for f in fields(options)}:
        # the compiled closed loop (vsform.engine) integrates the matched model; the plant here is not
        options = replace(options, compiled=False)
    grid = output_grid(scenario.duration, scenario.output_step)
    states, stats = integrate(msys, grid, scenario.duration, options, progress)
    info = {"loop": "continuous", "plant": "ideal", "plant_mass": mass.tolist(), "plant_inertia": inertia.tolist(),
            "solver": stats, "options": options.__dict__}
    return record(msys, grid, states, scenario.to_dict(), info)


def simulate_sampled(
    scenario: Scenario, *, progress: Callable[[float, float], None] | None = None
) -> Result:
    """The sampled-data closed loop: camera frames, the law every ``sample_period``, zero-order hold,
    wheel limits and quantisation, link latency and loss, on the ideal or the MuJoCo plant.

    Returns
    -------
    Result
        On the output grid: the *true* poses and errors; ``velocity`` the robots' actual (v, omega)
        (held input of (10); velocity state of (29) or of the MuJoCo body); ``force`` the (F, tau)
        actually applied (dynamic law). ``info`` counts frames, drops, commands, losses, saturations.

    Raises
    ------
    SimulationError
        If the state becomes non-finite or a desired speed vanishes.
    """

    system = build_system(scenario)
    n, k = system.n_robots, system.state_size
    h = float(scenario.sample_period)  # type: ignore[arg-type]
    duration = scenario.duration
    sensing = scenario.sensing if scenario.sensing is not None else Sensing.model_validate({})
    actuation = scenario.actuation if scenario.actuation is not None else Actuation.model_validate({})
    wheels = WheelModel.from_profiles(robot_profiles(scenario))
    plant = make_plant(scenario, system)
    rng_noise, rng_drop, rng_loss = (np.random.default_rng(s) for s in np.random.SeedSequence(scenario.seed).spawn(3))
    noise_scale = np.array([sensing.position_std, sensing.position_std, sensing.heading_std])

    control_t = instants(h, duration)
    frame_t = instants(sensing.period if sensing.period is not None else h, duration)
    grid = output_grid(duration, scenario.output_step)
    jumps = list(system.jumps)
    candidates = [control_t, frame_t, grid, [j.time for j in jumps], [0.0, duration],
                  frame_t + sensing.latency, control_t + actuation.latency]
    bps = np.unique(time_key(np.concatenate([np.asarray(c, dtype=float) for c in candidates])))
    bps = bps[bps <= time_key(duration)]
    n_bp = bps.size

    def where(times: np.ndarray) -> np.ndarray:
        keys = time_key(times)
        idx = np.searchsorted(bps, keys)
        return np.where((idx < n_bp) & (bps[np.minimum(idx, n_bp - 1)] == keys), idx, n_bp)  # n_bp: never

    control_bp, frame_bp, grid_bp = where(control_t), where(frame_t), where(grid)
    frame_arrival_bp = where(frame_t + sensing.latency)
    command_arrival_bp = where(control_t + actuation.latency)
    jump_bp = where(np.array([j.time for j in jumps], dtype=float))
    desired = DesiredTable(system.formation, control_t)
    control = control_step(scenario, system, control_t)

    measured = np.zeros((n, k))
    seen = np.zeros(n, dtype=bool)
    frames: deque[tuple[int, np.ndarray, np.ndarray]] = deque()
    commands: deque[tuple[int, np.ndarray, np.ndarray, np.ndarray]] = deque()
    out_state = np.empty((grid.size, n, k))
    out_vel = np.empty((grid.size, n, 2))
    out_input = np.empty((grid.size, n, 2))
    counts = {"frames": 0, "frames_dropped": 0, "commands": 0, "commands_lost": 0, "commands_saturated": 0}
    jp = fp = cp = op = 0
    report_every = max(1, n_bp // 100)
    for b in range(n_bp):
        t = float(bps[b])
        while jp < len(jumps) and jump_bp[jp] == b:
            plant.jump(jumps[jp].robot, jumps[jp].delta)
            jp += 1
        while fp < frame_t.size and frame_bp[fp] == b:
            meas = plant.state()
            meas[:, :3] += rng_noise.standard_normal((n, 3)) * noise_scale
            ok = rng_drop.random(n) >= sensing.drop
            counts["frames"] += n
            counts["frames_dropped"] += int(n - ok.sum())
            frames.append((int(frame_arrival_bp[fp]), meas, ok))
            fp += 1
        while frames and frames[0][0] == b:
            _, meas, ok = frames.popleft()
            measured[ok] = meas[ok]
            seen |= ok
        if cp < control_t.size and control_bp[cp] == b:
            if seen.all():
                ev = control(cp, t, measured, desired.at(cp))
                if system.law == "kinematic":
                    wheel_cmd, body_cmd, sat = wheels.velocity_command(
                        ev.v[0], ev.omega[0], actuation.saturation, actuation.quantise)
                else:
                    wheel_cmd, body_cmd, sat = wheels.force_command(
                        ev.force[0], ev.torque[0], actuation.saturation)  # type: ignore[index]
            else:  # the controller waits for a pose of every robot: wheels at rest / no force
                wheel_cmd, body_cmd, sat = np.zeros((n, 2)), np.zeros((n, 2)), np.zeros(n, dtype=bool)
            sent = rng_loss.random(n) >= actuation.loss
            counts["commands"] += n
            counts["commands_lost"] += int(n - sent.sum())
            counts["commands_saturated"] += int(sat.sum())
            commands.append((int(command_arrival_bp[cp]), wheel_cmd, body_cmd, sent))
            cp += 1
        while commands and commands[0][0] == b:
            _, wheel_cmd, body_cmd, sent = commands.popleft()
            plant.apply(body_cmd, wheel_cmd, sent)
        if op < grid.size and grid_bp[op] == b:
            s = plant.state()
            if not np.all(np.isfinite(s)):
                bad = int(np.argwhere(~np.all(np.isfinite(s), axis=-1))[0][0])
                raise SimulationError(f"the simulation diverged: the state of robot {bad + 1} is not finite at "
                                      f"t = {t:g} s", time=t, robot=bad + 1)
            out_state[op], out_vel[op], out_input[op] = s, plant.velocity(), plant.applied()
            op += 1
        if progress is not None and b % report_every == 0:
            progress(t, duration)
        if b + 1 < n_bp:
            plant.advance(t, float(bps[b + 1]))
    if progress is not None:
        progress(duration, duration)
    info = {"loop": "sampled", "plant": scenario.plant.type, "sample_period": h, **counts}
    if isinstance(plant, IdealDynamicPlant):
        info["wheel_speed_limited"] = plant.speed_limited
    if hasattr(control, "report"):  # the network's counts (vsform.sim.network)
        info["network"] = control.report()
    return pack_result(system, grid, out_state, out_vel, out_input, scenario.to_dict(), info)


def pack_result(
    system: System, t: np.ndarray, states: np.ndarray, velocity: np.ndarray, inputs: np.ndarray,
    scenario: dict, info: dict,
) -> Result:
    """A :class:`~vsform.result.Result` of a sampled run: errors (14) and desired motion from the true
    states; velocities and (dynamic) forces as actually applied."""

    ev = system.evaluate(t, states)
    d = ev.desired
    dynamic = system.law == "dynamic"
    return Result(
        t=t, pose=states[..., :3].copy(), velocity=velocity,
        desired=np.stack([d.x, d.y, d.theta], axis=-1), desired_velocity=np.stack([d.v, d.omega], axis=-1),
        error=ev.error, place=np.ascontiguousarray(d.place),
        force=inputs.copy() if dynamic else None,
        velocity_error=(velocity - np.stack([ev.v_bar, ev.omega_bar], axis=-1)) if dynamic else None,
        names=system.names, law=system.law, scenario=scenario, info=info,
    )
