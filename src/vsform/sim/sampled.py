"""The sampled-data closed loop: camera, controller, wheels and plant, on the one timeline.

The law is the paper's, evaluated on the *measured* poses every ``sample_period`` seconds; its output
is held (zero-order hold) until the next command arrives. Between two events the plant's input is
constant, so the ideal kinematic plant (10) is advanced by its exact solution (:func:`advance_kinematic`),
the ideal dynamic plant (29) by the exact velocity and heading and a Gauss-Legendre quadrature of the
position (:func:`advance_dynamic`), and the MuJoCo plant by its own fixed time step -- no adaptive
solver steps over a hold.

The events (perturbations, camera frames, control instants, the command queue, output samples) and
their order at one instant are those of :class:`vsform.sim.timeline.Timeline`, which the runtime's
world (:mod:`vsform.runtime.world`) runs too. This module supplies what is the simulator's own: the
plants, the law (:class:`SystemLaw` for the whole formation, or the networked laws of
:mod:`vsform.sim.network` and :mod:`vsform.sim.baselines`), the controller chain
law -> [filters] -> :class:`~vsform.sim.timeline.Actuate` -> :class:`~vsform.sim.timeline.Link`
(:func:`controller`), and the packing of the output samples into a :class:`~vsform.result.Result`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields, replace

import numpy as np
from scipy.integrate import solve_ivp

from vsform.build import build_system
from vsform.config.profiles import RobotProfile
from vsform.config.scenario import Scenario
from vsform.core.closed_loop import Evaluation, System
from vsform.core.extension import Plant
from vsform.core.formation import DesiredMotion, Formation
from vsform.core.unicycle import advance_dynamic, advance_kinematic, dynamic_unicycle
from vsform.errors import SimulationError
from vsform.record import record
from vsform.result import Result
from vsform.sim.baselines import LeaderFollowerOverNetwork
from vsform.sim.drive import WheelModel
from vsform.sim.integrate import SolverOptions, integrate
from vsform.sim.network import CoupledOverNetwork, uses_network
from vsform.sim.physics import MujocoPlant
from vsform.sim.safety import safety_filter
from vsform.sim.timeline import Actuate, Chain, ControlLaw, LawStage, PlantModel, Stage, Timeline
from vsform.timebase import output_grid

__all__ = [
    "ControlStep", "DesiredTable", "IdealDynamicPlant", "IdealKinematicPlant", "MismatchedSystem", "PlantModel",
    "Recording", "SystemLaw", "control_step", "controller", "make_plant", "networked_control", "pack_result",
    "realistic_loop_needed", "robot_profiles", "simulate_realistic", "simulate_sampled", "true_mass_inertia",
]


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
    """The plant's true (m, J) of (29) per robot: ``plant.mass``/``inertia``, else the law's model values
    (ideal plant) or the profiles' values (MuJoCo, where every robot has a profile)."""
    n = system.n_robots
    mujoco = scenario.plant.type == "mujoco"
    profiles = [p for p in robot_profiles(scenario) if p is not None]
    given_m, given_j = scenario.plant.per_robot("mass", n), scenario.plant.per_robot("inertia", n)
    if given_m is not None:
        mass = np.asarray(given_m, dtype=float)
    elif mujoco:
        mass = np.array([p.mass for p in profiles], dtype=float)
    else:
        mass = np.asarray(system.mass, dtype=float).copy()
    if given_j is not None:
        inertia = np.asarray(given_j, dtype=float)
    elif mujoco:
        inertia = np.array([p.inertia for p in profiles], dtype=float)
    else:
        inertia = np.asarray(system.inertia, dtype=float).copy()
    return mass, inertia


# ----------------------------------------------------------------------------------------------- plants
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


class OwnPlant:
    """A user's :class:`~vsform.core.extension.Plant` driven by the held inputs: its exact ``step`` over each
    hold when it has one, else its :meth:`derivative` integrated by DOP853 at rtol 1e-10, atol 1e-12."""

    def __init__(self, plant: Plant, initial: np.ndarray, name: str) -> None:
        self._p, self._name = plant, name
        self._x = np.array(initial, dtype=float)
        self._u = np.zeros((self._x.shape[0], 2))
        self._has_velocity = not (plant.input == "velocity" and plant.state_size == 3)

    def state(self) -> np.ndarray:
        return self._x.copy()

    def velocity(self) -> np.ndarray:
        return np.asarray(self._p.velocity(self._x), dtype=float).copy() if self._has_velocity else self._u.copy()

    def applied(self) -> np.ndarray:
        return self._u.copy()

    def apply(self, body: np.ndarray, wheels: np.ndarray, mask: np.ndarray) -> None:
        self._u[mask] = body[mask]

    def advance(self, t0: float, t1: float) -> None:
        if t1 <= t0:
            return
        step = getattr(self._p, "step", None)
        if callable(step):
            self._x = np.asarray(step(self._x, self._u.copy(), t1 - t0), dtype=float).reshape(self._x.shape)
            return
        shape, u = self._x.shape, self._u.copy()
        sol = solve_ivp(lambda t, y: np.asarray(self._p.derivative(np.array([t]), y.reshape(shape), u)).ravel(),
                        (t0, t1), self._x.ravel(), method="DOP853", rtol=1e-10, atol=1e-12)
        if sol.status != 0:
            raise SimulationError(f"the plant {self._name!r} could not be integrated over [{t0:g}, {t1:g}] s: "
                                  f"{sol.message}", time=t0)
        self._x = sol.y[:, -1].reshape(shape)

    def jump(self, robot: int, delta: tuple[float, float, float]) -> None:
        self._x[robot, :3] += np.asarray(delta)


def make_plant(scenario: Scenario, system: System) -> PlantModel:
    """The plant of a scenario: ideal (10)/(29) (the dynamic one with the profiles' wheel speed limits)
    or MuJoCo (:mod:`vsform.sim.physics`)."""
    if system.plant is not None:  # a plant of the user's own (vsform.core.extension)
        return OwnPlant(system.plant, system.initial_state, system.plant_key)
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


# -------------------------------------------------------------------------------------------- the law
ControlStep = ControlLaw
"""Old name of :class:`vsform.sim.timeline.ControlLaw` (the law the sampled loop runs at its instants)."""


class SystemLaw:
    """The law (16) or (36) of the whole formation on the measured states of all robots at once
    (:meth:`vsform.core.closed_loop.System.evaluate`): the controller of the paper's Section 5, a PC
    that sees every robot."""

    def __init__(self, system: System) -> None:
        self._system = system

    def __call__(self, k: int, t: float, measured: np.ndarray, desired: DesiredMotion) -> Evaluation:
        return self._system.evaluate(np.array([t]), measured[None], desired)

    def report(self) -> dict[str, object] | None:
        return None


def networked_control(scenario: Scenario, system: System, control_t: np.ndarray) -> ControlLaw:
    """The law of a scenario with a ``network`` or a ``leader_follower`` baseline: the leader-follower
    law over the links leader -> follower, else the coupled law (16)/(36) of each robot over its
    channels. (Its 0.1 path, ``vsform.network.networked_control``, is kept for one release.)"""
    if scenario.leader_follower is not None:
        return LeaderFollowerOverNetwork(scenario, system, control_t)
    return CoupledOverNetwork(scenario, system, control_t)


def control_step(scenario: Scenario, system: System, control_t: np.ndarray) -> ControlLaw:
    """The law the sampled loop runs at its control instants ``control_t``.

    A scenario with a ``leader_follower`` baseline gets :class:`vsform.sim.baselines.LeaderFollowerOverNetwork`,
    one with a ``network`` :class:`vsform.sim.network.CoupledOverNetwork` (each robot evaluates the law
    from its own measured state and the messages its neighbours' channels delivered); otherwise
    :class:`SystemLaw` on the measured states of all robots.
    """
    if uses_network(scenario):
        return networked_control(scenario, system, control_t)
    return SystemLaw(system)


def controller(scenario: Scenario, system: System, timeline: Timeline, law: ControlLaw,
               filters: Sequence[Stage] = ()) -> Chain:
    """The simulator's controller chain: ``law`` (on the desired motion (12)-(13) at the instants),
    then ``filters`` (e.g. a safety filter, acting on the law's body inputs), then the robots' wheels
    (:class:`~vsform.sim.timeline.Actuate`) and the actuation link (:class:`~vsform.sim.timeline.Link`)."""
    desired = DesiredTable(system.formation, timeline.control_t)
    wheels = WheelModel.from_profiles(robot_profiles(scenario))
    return Chain([LawStage(law, desired.at, system.law), *filters,
                  Actuate(wheels, timeline.actuation, system.law), timeline.link])


class Recording:
    """The simulator's output: the samples stored in arrays (n_t, N, k); a non-finite state raises."""

    def __init__(self, n_t: int, n: int, k: int) -> None:
        self.state = np.empty((n_t, n, k))
        self.velocity = np.empty((n_t, n, 2))
        self.applied = np.empty((n_t, n, 2))

    def sample(self, index: int, t: float, state: np.ndarray, velocity: np.ndarray, applied: np.ndarray) -> None:
        self.state[index], self.velocity[index], self.applied[index] = state, velocity, applied

    def diverged(self, t: float, robot: int) -> None:
        raise SimulationError(f"the simulation diverged: the state of robot {robot} is not finite at "
                              f"t = {t:g} s", time=t, robot=robot)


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
    # the compiled closed loop (vsform.engine) integrates the matched model; the plant here is not
    options = replace(options, compiled=False)
    grid = output_grid(scenario.duration, scenario.output_step)
    states, stats = integrate(msys, grid, scenario.duration, options, progress)
    info = {"loop": "continuous", "plant": "ideal", "plant_mass": mass.tolist(), "plant_inertia": inertia.tolist(),
            "solver": stats, "options": options.__dict__}
    return record(msys, grid, states, scenario.to_dict(), info)


def simulate_sampled(
    scenario: Scenario, *, progress: Callable[[float, float], None] | None = None, filters: Sequence[Stage] = ()
) -> Result:
    """The sampled-data closed loop: camera frames, the law (16)/(36) every ``sample_period``, zero-order
    hold, wheel limits and quantisation, link latency and loss, on the ideal plant (10)/(29) or MuJoCo,
    on the :class:`~vsform.sim.timeline.Timeline`.

    Parameters
    ----------
    scenario : a scenario with a ``sample_period``
    progress : called as ``progress(t, duration)`` about 100 times
    filters : stages between the law and the wheels (:func:`controller`); the scenario's ``safety``
        filter (:mod:`vsform.sim.safety`) comes after them

    Returns
    -------
    Result
        On the output grid: the *true* poses and errors (14); ``velocity`` the robots' actual (v, omega)
        (held input of (10); velocity state of (29) or of the MuJoCo body); ``force`` the (F, tau)
        actually applied (dynamic law). ``info`` counts frames, drops, commands, losses, saturations.

    Raises
    ------
    SimulationError
        If the state becomes non-finite or a desired speed vanishes.
    """
    system = build_system(scenario)
    plant = make_plant(scenario, system)
    timeline = Timeline(scenario, system, plant)
    law = control_step(scenario, system, timeline.control_t)
    out = Recording(timeline.grid.size, system.n_robots, system.state_size)
    safety = safety_filter(scenario, system, timeline.control_t)  # the last filter: nothing after it undoes it
    stages = [*filters, safety] if safety is not None else filters
    timeline.run(controller(scenario, system, timeline, law, stages), out, progress=progress)
    info: dict[str, object] = {"loop": "sampled", "plant": scenario.plant.type,
                               "sample_period": float(scenario.sample_period),  # type: ignore[arg-type]
                               **timeline.counts}
    if isinstance(plant, IdealDynamicPlant):
        info["wheel_speed_limited"] = plant.speed_limited
    report = law.report()
    if report is not None:  # the network's counts (vsform.sim.network)
        info["network"] = report
    if safety is not None:  # what the safety filter did (vsform.sim.safety)
        info["safety"] = safety.report()
    return pack_result(system, timeline.grid, out.state, out.velocity, out.applied, scenario.to_dict(), info)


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
