"""The closed loop of all robots, as numbers: the formation, the gains, the graph and the closed loop.

:class:`System` holds everything the laws need, built once from a :class:`~vsform.config.scenario.Scenario`.
:meth:`System.evaluate` is the closed loop of all robots -- desired motion (12)-(13), errors (14),
rates (15)/(33), the law (16) or (36), the model (10) or (29) -- vectorised over robots and over time,
so the ODE right-hand side and the recorded outputs are computed by the same code.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from vsform.core.extension import Law, LawContext, Neighbours, PaperLaw, Plant, checked_outputs, law_name
from vsform.core.formation import DesiredMotion, Formation
from vsform.core.graph import Graph
from vsform.core.law import (
    DynamicGains,
    GainMatrices,
    TrackingGains,
    coupled_sum_local,
    coupled_sums,
    formation_law,
)
from vsform.core.tracking import tracking_error, tracking_error_rate
from vsform.core.unicycle import dynamic_unicycle, kinematic_unicycle


@dataclass(frozen=True)
class PoseJump:
    """A perturbation: at ``time`` robot ``robot`` (0-based) jumps by (dx, dy, dtheta)."""

    time: float
    robot: int
    delta: tuple[float, float, float]


@dataclass(frozen=True)
class Evaluation:
    """The closed loop evaluated at times t for states (n_t, N, k). Arrays are (n_t, N[, ...])."""

    desired: DesiredMotion
    error: np.ndarray  # (n_t, N, 3) (xe, ye, thetae), Eq. (14)
    error_rate: np.ndarray  # (n_t, N, 3), Eq. (15)/(33)
    v: np.ndarray  # actual speed (the input of (10), the state of (29))
    omega: np.ndarray
    v_bar: np.ndarray  # nominal velocities (16)/(30)
    omega_bar: np.ndarray
    force: np.ndarray | None  # F, tau of Eq. (36) (dynamic law only)
    torque: np.ndarray | None
    derivative: np.ndarray  # (n_t, N, k) time derivative of the state


@dataclass(frozen=True)
class System:
    """Everything the closed loop needs, as arrays. Build it from a scenario with :func:`vsform.build.build_system`."""

    formation: Formation
    graph: Graph
    gains: TrackingGains
    dynamic_gains: DynamicGains
    matrices: GainMatrices
    law: str  # "kinematic" or "dynamic"
    mass: np.ndarray
    inertia: np.ndarray
    initial_state: np.ndarray  # (N, 3) kinematic or (N, 5) dynamic
    jumps: tuple[PoseJump, ...]
    names: tuple[str, ...]
    control: Law | None = None  # a law of the user's own in place of (16)/(36) (vsform.core.extension)
    plant: Plant | None = None  # a plant of the user's own in place of (10)/(29)
    control_key: str = ""  # the registered keys (for messages and reports)
    plant_key: str = ""

    @property
    def n_robots(self) -> int:
        return self.formation.n_robots

    @property
    def state_size(self) -> int:
        if self.plant is not None:
            return int(self.plant.state_size)
        return 3 if self.law == "kinematic" else 5

    @property
    def is_paper(self) -> bool:
        """True when this is the paper's closed loop exactly: law (16)/(36) on the unicycle (10)/(29), with
        :meth:`evaluate` not overridden -- what the compiled engines implement and Theorems 3.1/3.2 are about."""
        return self.control is None and self.plant is None and type(self).evaluate is System.evaluate

    def custom_parts(self) -> list[str]:
        """What is not the paper's: 'law X', 'plant Y', 'evaluate of Z' (empty for the paper's closed loop)."""
        out = []
        if self.control is not None:
            out.append(f"law {law_name(self.control, self.control_key)!r}")
        if self.plant is not None:
            out.append(f"plant {getattr(self.plant, 'name', '') or self.plant_key or type(self.plant).__name__!r}")
        if type(self).evaluate is not System.evaluate:
            out.append(f"the closed loop of {type(self).__name__}")
        return out

    @cached_property
    def neighbours(self) -> Neighbours:
        """Each robot's neighbours and coupling gains, both directions of every edge (:class:`Neighbours`)."""
        g = self.graph
        e = g.edges
        ct = np.stack([g.ct_x, g.ct_y, g.ct_theta], axis=-1)
        rows = np.concatenate([e[:, 0], e[:, 1]]) if len(e) else np.zeros(0, dtype=np.int64)
        cols = np.concatenate([e[:, 1], e[:, 0]]) if len(e) else np.zeros(0, dtype=np.int64)
        return Neighbours.of(rows, cols, np.concatenate([ct, ct]) if len(e) else np.zeros((0, 3)), self.n_robots)

    def velocities(self, state: np.ndarray) -> np.ndarray | None:
        """(..., N, 2) the measured (v, omega) in ``state``: the plant's, the state of (29), or None for (10)."""
        if self.plant is not None:
            return None if self.plant.input == "velocity" and self.plant.state_size == 3 else self.plant.velocity(state)
        return state[..., 3:5] if self.law == "dynamic" else None

    def context(self, t: np.ndarray, state: np.ndarray, d: DesiredMotion, err: np.ndarray, sums: np.ndarray,
                velocity: np.ndarray | None, rate: np.ndarray | None, rate_sums: np.ndarray | None) -> LawContext:
        """What a user's law reads (:class:`~vsform.core.extension.LawContext`), for all robots."""
        return LawContext(
            t=np.asarray(t, dtype=float), pose=state[..., :3], velocity=velocity, desired=d, error=err, sums=sums,
            error_rate=rate, rate_sums=rate_sums, neighbours=self.neighbours, gains=self.gains,
            dynamic_gains=self.dynamic_gains, mass=self.mass, inertia=self.inertia,
            robots=np.arange(self.n_robots))

    def evaluate(self, t: np.ndarray, state: np.ndarray, desired: DesiredMotion | None = None) -> Evaluation:
        """The closed loop at times ``t`` (n_t,) for states ``state`` (n_t, N, k).

        Kinematic: errors (14), law (16), model (10). Dynamic: errors (14), nominal velocities (30),
        velocity errors (31), error rates (33), exact dv_bar/dt and domega_bar/dt, law (36), model (29).
        ``desired``: ``self.formation.desired(t)`` if already computed (the sampled loop computes it
        for all its sampling instants at once).
        """
        d = self.formation.desired(t) if desired is None else desired
        err = tracking_error(state[..., :3], d.x, d.y, d.theta)
        sums = coupled_sums(self.matrices, err)
        if self.control is not None or self.plant is not None:
            return self._evaluate_own(t, state, d, err, sums)
        if self.law == "kinematic":
            v, omega, _, _ = formation_law(d.v, d.omega, sums)
            rate = tracking_error_rate(err, v, omega, d.v, d.omega)
            deriv = kinematic_unicycle(state, v, omega)
            return Evaluation(d, err, rate, v, omega, v, omega, None, None, deriv)
        v, omega = state[..., 3], state[..., 4]
        rate = tracking_error_rate(err, v, omega, d.v, d.omega)
        v_bar, omega_bar, force, torque = formation_law(
            d.v, d.omega, sums, dv_d=d.dv, domega_d=d.domega, rate_sums=coupled_sums(self.matrices, rate),
            xe=err[..., 0], v=v, omega=omega, gains=self.dynamic_gains, mass=self.mass, inertia=self.inertia,
        )
        assert force is not None and torque is not None
        deriv = dynamic_unicycle(state, force, torque, self.mass, self.inertia)
        return Evaluation(d, err, rate, v, omega, v_bar, omega_bar, force, torque, deriv)

    def _evaluate_own(self, t: np.ndarray, state: np.ndarray, d: DesiredMotion, err: np.ndarray,
                      sums: np.ndarray) -> Evaluation:
        """The closed loop with a user's law and/or plant: the same errors (14), coupled sums (18)-(20) and
        rates (15)/(33); the law's outputs drive the plant's :meth:`~vsform.core.extension.Plant.derivative`."""
        vel = self.velocities(state)
        rate = rate_sums = None
        if vel is not None:
            rate = tracking_error_rate(err, vel[..., 0], vel[..., 1], d.v, d.omega)
            rate_sums = coupled_sums(self.matrices, rate)
        out = self.run_law(self.context(t, state, d, err, sums, vel, rate, rate_sums))
        first, second, v_bar, omega_bar = out
        inputs = np.stack([first, second], axis=-1)
        if self.plant is not None:
            deriv = self.plant.derivative(np.asarray(t, dtype=float), state, inputs)
        elif self.law == "kinematic":
            deriv = kinematic_unicycle(state, first, second)
        else:
            deriv = dynamic_unicycle(state, first, second, self.mass, self.inertia)
        if self.law == "kinematic":
            v, omega = (first, second) if vel is None else (vel[..., 0], vel[..., 1])
            if rate is None:
                rate = tracking_error_rate(err, v, omega, d.v, d.omega)
            return Evaluation(d, err, rate, v, omega, first, second, None, None, deriv)
        assert vel is not None and rate is not None
        return Evaluation(d, err, rate, vel[..., 0], vel[..., 1], v_bar, omega_bar, first, second, deriv)

    def run_law(self, ctx: LawContext) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The law's outputs on ``ctx`` as (u1, u2, v_bar, omega_bar): (v, omega, v, omega) kinematic,
        (F, tau, v_bar, omega_bar) dynamic (NaN where the law does not say v_bar, omega_bar)."""
        law = self.control if self.control is not None else PaperLaw(self.law)  # type: ignore[arg-type]
        return checked_outputs(law, ctx, self.law, self.control_key)

    def robot_law(self, i: int, t: float, state: np.ndarray, d: DesiredMotion, err: np.ndarray,
                  rate: np.ndarray | None, ct: np.ndarray, errors_j: np.ndarray, rates_j: np.ndarray | None,
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Robot ``i``'s law alone, from what it holds: its measured ``state`` (k,), its error (14) ``err``
        (3,) and rate (33) ``rate`` (dynamic), the gains ``ct`` (M, 3) of the links it uses and the errors
        ``errors_j`` (M, 3) (and rates ``rates_j``) its neighbours sent on them; ``d`` the desired motion of
        robot ``i`` alone (n_t = 1, N = 1). The network model and each runtime agent call it.

        Returns (u1, u2, v_bar, omega_bar), each (1, 1): (v, omega, v, omega) kinematic, (F, tau, v_bar,
        omega_bar) dynamic -- the paper's (16)/(36) with the local coupled sums
        (:func:`~vsform.core.law.coupled_sum_local`), or the user's law on a one-robot :class:`LawContext`.
        """
        c = np.array([self.gains.c_x[i], self.gains.c_y[i], self.gains.c_theta[i]])
        sums = coupled_sum_local(c, ct, err, errors_j)[None, None, :]
        dynamic = self.law == "dynamic"
        rate_sums = coupled_sum_local(c, ct, rate, rates_j)[None, None, :] if dynamic else None
        one = slice(i, i + 1)
        mass, inertia = self.mass[one], self.inertia[one]
        dg = self.dynamic_gains
        gains1 = DynamicGains(dg.c_vx[one], dg.c_vv[one], dg.c_omega[one])
        s = np.asarray(state, dtype=float)
        if self.control is None:
            if not dynamic:
                v_bar, omega_bar, _, _ = formation_law(d.v, d.omega, sums)
                return v_bar, omega_bar, v_bar, omega_bar
            v_bar, omega_bar, force, torque = formation_law(
                d.v, d.omega, sums, dv_d=d.dv, domega_d=d.domega, rate_sums=rate_sums,
                xe=np.array([[err[0]]]), v=s[3:4][None], omega=s[4:5][None], gains=gains1, mass=mass,
                inertia=inertia)
            assert force is not None and torque is not None
            return force, torque, v_bar, omega_bar
        m = len(ct)
        vel = self.velocities(s[None, None, :])
        ctx = LawContext(
            t=np.array([t]), pose=s[None, None, :3], velocity=vel, desired=d, error=np.asarray(err)[None, None],
            sums=sums, error_rate=None if rate is None else np.asarray(rate)[None, None], rate_sums=rate_sums,
            neighbours=Neighbours(np.arange(m)[None], np.asarray(ct, dtype=float).reshape(1, m, 3)),
            gains=TrackingGains(self.gains.c_x[one], self.gains.c_y[one], self.gains.c_theta[one]),
            dynamic_gains=gains1, mass=mass, inertia=inertia, robots=np.array([i]),
            given_neighbour_error=np.asarray(errors_j, dtype=float).reshape(1, 1, m, 3),
            given_neighbour_error_rate=None if rates_j is None else
            np.asarray(rates_j, dtype=float).reshape(1, 1, m, 3))
        return checked_outputs(self.control, ctx, self.law, self.control_key)


def robot_desired(d: DesiredMotion, i: int) -> DesiredMotion:
    """Robot ``i``'s column of a desired motion (N = 1), what its own controller computes."""
    one = slice(i, i + 1)
    return DesiredMotion(d.t, d.pos[:, :, one], d.theta[:, one], d.v[:, one], d.omega[:, one], d.dv[:, one],
                         d.domega[:, one], d.place[:, one])
