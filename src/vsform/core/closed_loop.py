"""The closed loop of all robots, as numbers: the formation, the gains, the graph and the closed loop.

:class:`System` holds everything the laws need, built once from a :class:`~vsform.config.scenario.Scenario`.
:meth:`System.evaluate` is the closed loop of all robots -- desired motion (12)-(13), errors (14),
rates (15)/(33), the law (16) or (36), the model (10) or (29) -- vectorised over robots and over time,
so the ODE right-hand side and the recorded outputs are computed by the same code.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vsform.core.formation import DesiredMotion, Formation
from vsform.core.graph import Graph
from vsform.core.law import (
    DynamicGains,
    GainMatrices,
    TrackingGains,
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

    @property
    def n_robots(self) -> int:
        return self.formation.n_robots

    @property
    def state_size(self) -> int:
        return 3 if self.law == "kinematic" else 5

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
