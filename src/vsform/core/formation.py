"""The virtual structure: formation shape p_i(t) and the desired motion of every robot, Eqs. (12)-(13).

A robot's place p_i(t) = (p_xi, p_yi) is given in the VC's body frame. Its desired position is
Eq. (12), r_di = r_vc + R(theta_vc) p_i, and its desired heading, speed and turn rate follow from the
no-side-slip constraint, Eq. (13). The dynamic law needs v_di and omega_di differentiated once more, so
positions are differentiated to order 3, all exactly.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TypeAlias

import numpy as np
import sympy as sp

from vsform.angle import AngleContinuation
from vsform.core import arith
from vsform.core.reference import Reference
from vsform.errors import ScenarioError, SimulationError
from vsform.expr import TimeFunction, number_value

Expr: TypeAlias = str | float | sp.Expr


class Shape:
    """Formation shape: the places p_i(t) of N robots in the VC body frame [m].

    Parameters
    ----------
    places : sequence of (px, py), or an (N, 2) array of numbers
        One pair per robot; each coordinate a number or an expression in ``t``.
    where : str
        Origin, for error messages (field ``robots[i].place``).

    Notes
    -----
    A coordinate given as a plain number is stored as that number (:func:`vsform.expr.number_value`:
    the float its expression would give, bit for bit) with exact zero rates; only text and sympy
    expressions become a :class:`~vsform.expr.TimeFunction`. So a formation of constant places costs
    O(N) numbers, not N expressions; :attr:`funcs` builds the expressions of every coordinate on first
    use, for the callers that compile them.
    """

    def __init__(self, places: Sequence[tuple[Expr, Expr]] | np.ndarray, where: str = "robots") -> None:
        if len(places) == 0:
            raise ScenarioError(f"{where}: expected at least one robot; got none")
        self.n_robots = len(places)
        self._where = where
        self._const = np.zeros((4, self.n_robots, 2))  # [k]: the k-th derivative of the constant coordinates
        self._given: Sequence[tuple[Expr, Expr]] | np.ndarray = places
        self._varying: list[tuple[int, int, TimeFunction]] = []  # (robot, coordinate, function of t)
        if isinstance(places, np.ndarray):
            xy = np.asarray(places, dtype=float)
            if xy.shape != (self.n_robots, 2):
                raise ScenarioError(f"{where}: expected an (N, 2) array of places; got shape {xy.shape}")
            bad = np.argwhere(~np.isfinite(xy))
            if bad.size:
                i, c = bad[0]
                raise ScenarioError(f"{where}[{i + 1}].place[{c + 1}]: expected a finite number; got {xy[i, c]!r}")
            self._const[0] = xy + 0.0  # -0.0 -> 0.0, as number_value
            self._given = self._const[0]
        else:
            for i, pair in enumerate(places):
                for c, value in enumerate(pair):
                    label = f"{where}[{i + 1}].place[{c + 1}]"
                    num = number_value(value, label)
                    if num is not None:
                        self._const[0, i, c] = num
                        continue
                    f = TimeFunction(value, order=3, where=label)
                    if f.is_constant:
                        self._const[:, i, c] = f(0.0)
                    else:
                        self._varying.append((i, c, f))
        self.is_constant = not self._varying

    @functools.cached_property
    def funcs(self) -> list[tuple[TimeFunction, TimeFunction]]:
        """Each robot's (p_x, p_y) as functions of t (built on first use: O(N) sympy objects)."""
        varying = {(i, c): f for i, c, f in self._varying}
        given = self._given

        def func(i: int, c: int) -> TimeFunction:
            f = varying.get((i, c))
            if f is not None:
                return f
            value = float(given[i, c]) if isinstance(given, np.ndarray) else given[i][c]
            return TimeFunction(value, order=3, where=f"{self._where}[{i + 1}].place[{c + 1}]")

        return [(func(i, 0), func(i, 1)) for i in range(self.n_robots)]

    def key(self) -> tuple:
        """What makes two shapes' places p_i(t) equal: the constant coordinates' values and the other
        coordinates' expressions (cheap at any N, unlike comparing :attr:`funcs`)."""
        return (self.n_robots, self._const.tobytes(), tuple((i, c, str(f.expr)) for i, c, f in self._varying))

    def __call__(self, t: np.ndarray) -> np.ndarray:
        """Places and their derivatives: shape (4, n_t, N, 2); [k] is the k-th time derivative."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        if self.is_constant:
            return np.broadcast_to(self._const[:, None], (4, t.size, self.n_robots, 2))
        out = np.empty((4, t.size, self.n_robots, 2))
        out[...] = self._const[:, None]
        for i, c, f in self._varying:
            out[:, :, i, c] = f(t)
        return out


@dataclass(frozen=True)
class DesiredMotion:
    """Desired motion of every robot at times t, Eqs. (12)-(13). Arrays are (n_t, N) unless noted.

    Attributes
    ----------
    t : (n_t,) times [s]
    pos : (4, n_t, N, 2) desired position r_di and its derivatives of orders 1..3
    theta : desired heading theta_di [rad], continuous in t
    v : desired speed v_di [m/s], Eq. (13)
    omega : desired turn rate omega_di [rad/s], Eq. (13)
    dv : dv_di/dt [m/s^2]
    domega : domega_di/dt [rad/s^2]
    place : (n_t, N, 2) the places p_i(t) [m]
    """

    t: np.ndarray
    pos: np.ndarray
    theta: np.ndarray
    v: np.ndarray
    omega: np.ndarray
    dv: np.ndarray
    domega: np.ndarray
    place: np.ndarray

    @property
    def x(self) -> np.ndarray:
        return self.pos[0, ..., 0]

    @property
    def y(self) -> np.ndarray:
        return self.pos[0, ..., 1]


HEADING_STEP = 0.01
"""Grid step of the desired headings' continuation table [s] (refined where a heading turns fast)."""


def _first_stretch(step: float, t0: float = 0.0) -> np.ndarray:
    """The grid of the first stretch an :class:`~vsform.angle.AngleContinuation` tabulates on creation
    (from ``t0 + step`` past ``t0 + 100 step``, with its 25 % margin and 16 steps more)."""
    t1 = t0 + 100.0 * step
    target = t1 + 0.25 * (t1 - t0) + 16 * step
    return t0 + step * np.arange(1, int(np.ceil((target - t0) / step)) + 2)


class Formation:
    """A virtual structure: a VC trajectory and a shape. Computes the desired motion (12)-(13).

    Parameters
    ----------
    reference : Reference
        The VC trajectory.
    shape : Shape
        The robots' places p_i(t).
    min_speed : float
        A desired speed v_di below this [m/s] is reported as singular (Eq. (13) divides by it).
    """

    def __init__(self, reference: Reference, shape: Shape, min_speed: float = 1e-9) -> None:
        self.reference = reference
        self.shape = shape
        self.n_robots = shape.n_robots
        self.min_speed = min_speed
        self._heading: AngleContinuation | None = None
        # The heading table (one column per robot) is built on first use: the condition check never needs
        # it. Its first stretch used to be tabulated here, and with it the virtual centre was first sampled
        # here; a centre integrated on demand (UnicycleReference) keeps the pieces of its first integration,
        # so it is sampled here as that stretch sampled it: every number stays what it was.
        self.reference.sample(np.zeros(1))
        self.reference.sample(_first_stretch(HEADING_STEP))

    @property
    def _continuation(self) -> AngleContinuation:
        """The table continuing theta_di - theta_vc in time (built on first use; O(N) per grid point)."""
        if self._heading is None:
            self._heading = AngleContinuation(self._relative_heading, step=HEADING_STEP,
                                              label="the desired heading theta_d")
        return self._heading

    def _body_velocity(self, t: np.ndarray) -> tuple:
        ref = self.reference.sample(t)
        p = self.shape(t)
        th = ref.theta
        # The VC's velocity in its own frame, R^T dr_vc/dt; robot i's adds q1 (arith.heading_vector).
        dr = ref.pos[1]
        u_vc = np.stack(arith.body_frame(dr[:, 0], dr[:, 1], np.cos(th[0]), np.sin(th[0])), axis=-1)
        return ref, p, u_vc

    def _relative_heading(self, t: np.ndarray) -> np.ndarray:
        """theta_di - theta_vc, wrapped (n_t, N): atan2 of the heading vector of Eqs. (12)-(13)."""
        ref, p, u_vc = self._body_velocity(t)
        th = ref.theta
        w, dw, ddw = th[1][:, None], th[2][:, None], th[3][:, None]
        q1x, q1y, _, _, _, _ = arith.rotated_place_rates(
            w, dw, ddw, p[0, ..., 0], p[0, ..., 1], p[1, ..., 0], p[1, ..., 1], p[2, ..., 0], p[2, ..., 1],
            p[3, ..., 0], p[3, ..., 1], False)
        hx, hy = arith.heading_vector(u_vc[:, 0, None], u_vc[:, 1, None], q1x, q1y)
        return np.arctan2(hy, hx)

    def _positions(self, t: np.ndarray) -> tuple:
        """The VC's sample, the places and Eq. (12) differentiated (arith.desired_motion's ten outputs)."""
        ref, p, u_vc = self._body_velocity(t)
        th = ref.theta
        r = ref.pos[:, :, None, :]  # (4, n_t, 1, 2): r_vc and its derivatives, against places (4, n_t, N, 2)
        return ref, p, arith.desired_motion(
            r[0, ..., 0], r[0, ..., 1], r[1, ..., 0], r[1, ..., 1],
            r[2, ..., 0], r[2, ..., 1], r[3, ..., 0], r[3, ..., 1],
            th[1][:, None], th[2][:, None], th[3][:, None], np.cos(th[0])[:, None], np.sin(th[0])[:, None],
            u_vc[:, 0, None], u_vc[:, 1, None],
            p[0, ..., 0], p[0, ..., 1], p[1, ..., 0], p[1, ..., 1],
            p[2, ..., 0], p[2, ..., 1], p[3, ..., 0], p[3, ..., 1], True,
        )

    def start_pose(self) -> np.ndarray:
        """(N, 3) the desired poses (x_di, y_di, theta_di) at t = 0, Eqs. (12)-(13): what :meth:`desired`
        gives at t = 0 (there the heading is atan2's own branch), without the heading table."""
        ref, _, out = self._positions(np.zeros(1))
        x_d, y_d, hx, hy = (np.broadcast_to(a, (1, self.n_robots))[0] for a in (out[0], out[1], out[8], out[9]))
        return np.stack([x_d, y_d, ref.theta[0][0] + np.arctan2(hy, hx)], axis=1)

    def continuation_table(self, t_max: float) -> tuple[np.ndarray, np.ndarray]:
        """The table (grid (n_g,), unwrapped relative headings (n_g, N)) that continues theta_di in time,
        extended to cover [0, t_max]; a compiled closed loop reads the same table (it only picks 2 pi k)."""
        return self._continuation.table(float(t_max))

    def desired(self, t: np.ndarray | float) -> DesiredMotion:
        """Desired motion of every robot at the times ``t``, Eqs. (12)-(13) and their rates.

        Raises
        ------
        SimulationError
            Where a desired speed v_di vanishes (Eq. (13) is singular): names the time and the robot.
        """
        t = np.atleast_1d(np.asarray(t, dtype=float))
        ref, p, (x_d, y_d, dx, dy, ddx, ddy, dddx, dddy, hx, hy) = self._positions(t)
        th = ref.theta
        pos = np.empty((4, t.size, self.n_robots, 2))
        for k, (qx, qy) in enumerate(((x_d, y_d), (dx, dy), (ddx, ddy), (dddx, dddy))):
            pos[k, ..., 0] = qx
            pos[k, ..., 1] = qy
        finite = np.all(np.isfinite(pos[:3]), axis=(0, 3))  # (n_t, N): place, velocity, acceleration
        if not finite.all():
            k, i = np.argwhere(~finite)[0]
            raise SimulationError(
                f"the desired motion (12) of robot {i + 1} is not finite at t = {t[k]:g} s: the virtual "
                f"centre's motion ({self.reference.describe()}) or the place p_{i + 1}(t) blows up there",
                time=float(t[k]), robot=int(i) + 1,
            )
        with np.errstate(divide="ignore", invalid="ignore"):  # where v_di = 0: reported just below
            v, omega, dv, domega = arith.desired_velocity(dx, dy, ddx, ddy, dddx, dddy, True)
        if np.any(~(v >= self.min_speed)):
            k, i = np.argwhere(~(v >= self.min_speed))[0]
            what = "not finite" if not np.isfinite(v[k, i]) else f"{v[k, i]:.3g} m/s"
            raise SimulationError(
                f"the desired speed v_d of robot {i + 1} is {what} at t = {t[k]:g} s: "
                "Eq. (13) is singular there (the theorems assume v_d != 0)",
                time=float(t[k]), robot=int(i) + 1,
            )
        theta = th[0][:, None] + self._continuation(t, np.arctan2(hy, hx))
        return DesiredMotion(
            t=t, pos=pos, theta=theta, v=v, omega=omega, dv=dv, domega=domega, place=np.array(p[0])
        )
