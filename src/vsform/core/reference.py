"""Trajectories of the virtual centre (VC) with exact derivatives up to order 3.

Two kinds, as in the paper:

* :class:`PathReference` -- a closed-form path ``x_vc(t), y_vc(t)`` (e.g. Section 5, Eqs. (45)-(46)),
  heading from the no-side-slip constraint, ``theta_vc = atan2(dy_vc, dx_vc)``, continued in time;
* :class:`UnicycleReference` -- a VC that is itself a unicycle with inputs ``v_vc(t), omega_vc(t)``
  (Section 4, Eq. (44)).

Both return, from :meth:`Reference.sample`, the position and its derivatives of orders 0..3 and the
heading with its derivatives of orders 0..3. Derivatives are symbolic (sympy) or exact by the chain
rule; nothing is differentiated numerically.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np
import sympy as sp
from scipy.integrate import solve_ivp

from vsform.angle import AngleContinuation
from vsform.errors import ScenarioError, SimulationError
from vsform.expr import T, TimeFunction


@dataclass(frozen=True)
class ReferenceSample:
    """The VC's motion at times ``t``.

    Attributes
    ----------
    pos : ndarray, shape (4, n_t, 2)
        ``pos[k]`` is the k-th time derivative of (x_vc, y_vc) [m/s^k].
    theta : ndarray, shape (4, n_t)
        ``theta[k]`` is the k-th time derivative of theta_vc [rad/s^k] (theta[0] continuous in t).
    """

    pos: np.ndarray
    theta: np.ndarray


class Reference(ABC):
    """A virtual-centre trajectory defined for t >= 0."""

    @abstractmethod
    def sample(self, t: np.ndarray) -> ReferenceSample:
        """Evaluate the VC's motion at the 1-D times ``t`` [s]."""

    def describe(self) -> str:
        return type(self).__name__


class PathReference(Reference):
    """Closed-form VC path ``x_vc(t), y_vc(t)``, as in Eqs. (45)-(46).

    Parameters
    ----------
    x, y : str or float or sympy.Expr
        Expressions in ``t`` (safe parser, see :mod:`vsform.expr`) [m].
    where : str
        Origin of the expressions, for error messages.

    Notes
    -----
    theta_vc = atan2(dy, dx) (continuous in t); its rate is the curvature formula of (13),
    omega_vc = (ddy dx - ddx dy) / (dx^2 + dy^2), differentiated symbolically twice more.
    """

    def __init__(self, x: str | float | sp.Expr, y: str | float | sp.Expr, where: str = "reference") -> None:
        self.x = TimeFunction(x, order=3, where=f"{where}.x")
        self.y = TimeFunction(y, order=3, where=f"{where}.y")
        dx, ddx = self.x.derivatives[1], self.x.derivatives[2]
        dy, ddy = self.y.derivatives[1], self.y.derivatives[2]
        omega = sp.simplify((ddy * dx - ddx * dy) / (dx**2 + dy**2))
        self.omega = TimeFunction(omega, order=2)
        self._continuation = AngleContinuation(
            self._wrapped_heading, step=0.01, label="the heading of the virtual centre"
        )

    def _wrapped_heading(self, t: np.ndarray) -> np.ndarray:
        return np.arctan2(self.y(t)[1], self.x(t)[1])

    def sample(self, t: np.ndarray) -> ReferenceSample:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        xs, ys = self.x(t), self.y(t)
        pos = np.stack([xs, ys], axis=-1)
        speed2 = xs[1] ** 2 + ys[1] ** 2
        if np.any(speed2 == 0.0):
            k = int(np.argmax(speed2 == 0.0))
            raise SimulationError(
                f"the virtual centre stops at t = {t[k]:g} s: its heading atan2(dy, dx) is undefined there",
                time=float(t[k]),
            )
        theta0 = self._continuation(t, np.arctan2(ys[1], xs[1]))
        theta = np.concatenate([theta0[None], self.omega(t)], axis=0)
        return ReferenceSample(pos=pos, theta=theta)

    def continuation_table(self, t_max: float) -> tuple[np.ndarray, np.ndarray]:
        """The table (grid, unwrapped theta_vc) that continues the heading in time, covering [0, t_max]."""
        return self._continuation.table(float(t_max))

    def describe(self) -> str:
        return f"path x(t) = {self.x.expr}, y(t) = {self.y.expr}"


_GAUSS_LEGENDRE = np.polynomial.legendre.leggauss(16)
_NUMPY_FUNCTIONS = (sp.sin, sp.cos, sp.tan, sp.asin, sp.acos, sp.atan, sp.atan2, sp.sinh, sp.cosh, sp.tanh,
                    sp.exp, sp.log, sp.Abs)


class UnicycleReference(Reference):
    """VC defined as a unicycle, Eq. (44): dx = v cos(theta), dy = v sin(theta), dtheta = omega.

    Parameters
    ----------
    v, omega : str or float or sympy.Expr
        Forward speed v_vc(t) [m/s] and turn rate omega_vc(t) [rad/s], expressions in ``t``.
    start : (float, float, float)
        Pose (x, y, theta) of the VC at t = 0 [m, m, rad].

    Notes
    -----
    theta_vc, x_vc, y_vc are integrals of the inputs. When sympy integrates omega_vc in closed form,
    x_vc and y_vc are quadratures of v cos(theta_vc), v sin(theta_vc): Gauss-Legendre (16 nodes) on
    panels whose width is halved until two half-panels agree with the whole to 1e-14 relative,
    cumulated on demand. Otherwise all three are computed once, on demand, by an 8th-order
    Runge-Kutta solution (rtol 1e-13) with dense output. All derivatives are exact functions of
    theta_vc and the inputs:
    ddx = dv cos - v omega sin, dddx = ddv cos - 2 dv omega sin - v domega sin - v omega^2 cos,
    and the same with cos -> sin, sin -> -cos for y (equations.md, Section "Virtual structure").
    """

    def __init__(
        self,
        v: str | float | sp.Expr,
        omega: str | float | sp.Expr,
        start: tuple[float, float, float] = (0.0, 0.0, 0.0),
        where: str = "reference",
    ) -> None:
        self.v = TimeFunction(v, order=2, where=f"{where}.v")
        self.omega = TimeFunction(omega, order=2, where=f"{where}.omega")
        if len(start) != 3 or not all(np.isfinite(start)):
            raise ScenarioError(f"{where}.start: expected 3 finite numbers (x, y, theta); got {start!r}")
        self.start = tuple(float(s) for s in start)
        self._theta_closed = self._integrate_symbolic(self.omega.expr)
        self._segments: list = []
        self._t_end = 0.0
        self._state_end = np.array(self.start)
        self._panel = 0.5  # quadrature panel width [s] (closed-form theta_vc only)
        self._cumulative = np.array([self.start[:2]])  # (x_vc, y_vc) at the panel edges 0, H, 2H, ...

    @staticmethod
    def _integrate_symbolic(expr: sp.Expr) -> TimeFunction | None:
        """theta_vc(t) - theta0 in closed form when sympy finds it quickly (polynomials, sin, cos, exp)."""
        if not expr.free_symbols:
            return TimeFunction(expr * T, order=0)
        if expr.atoms(sp.Function) - expr.atoms(sp.sin, sp.cos, sp.exp):
            return None
        s = sp.Symbol("s", real=True)
        integral = sp.integrate(expr.subs(T, s), (s, 0, T))
        if integral.has(sp.Integral) or integral.has(sp.Piecewise):
            return None
        # Only functions that numpy (and the compiled register program) evaluate: an integral with a
        # special function (erf from exp(-t**2), fresnel from sin(t**2), ...) is left to the ODE.
        if integral.atoms(sp.Function) - integral.atoms(*_NUMPY_FUNCTIONS):
            return None
        return TimeFunction(integral, order=0)

    def _rhs(self, t: float, z: np.ndarray) -> np.ndarray:
        v = self.v(t)[0]
        return np.array([v * np.cos(z[2]), v * np.sin(z[2]), self.omega(t)[0]])

    def _extend(self, t_max: float) -> None:
        t_new = max(t_max * 1.25, self._t_end + 10.0)
        sol = solve_ivp(
            self._rhs, (self._t_end, t_new), self._state_end, method="DOP853",
            rtol=1e-13, atol=1e-12, dense_output=True,
        )
        if not sol.success:
            raise SimulationError(f"integrating the virtual centre failed: {sol.message}", time=self._t_end)
        self._segments.append((self._t_end, t_new, sol.sol))
        self._t_end = t_new
        self._state_end = sol.y[:, -1]

    def _velocity_integral(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Integrals of (v cos theta_vc, v sin theta_vc) over [a_k, b_k]: Gauss-Legendre, 16 nodes; (n, 2)."""
        nodes, weights = _GAUSS_LEGENDRE
        half, mid = 0.5 * (b - a), 0.5 * (b + a)
        s = (mid[:, None] + half[:, None] * nodes[None, :]).ravel()
        th = self.start[2] + self._theta_closed(s)[0]  # type: ignore[misc]
        v = self.v(s)[0]
        vx = (v * np.cos(th)).reshape(-1, nodes.size) @ weights
        vy = (v * np.sin(th)).reshape(-1, nodes.size) @ weights
        return np.stack([half * vx, half * vy], axis=-1)

    def _extend_quadrature(self, t_max: float) -> None:
        n_have = len(self._cumulative) - 1
        n_want = int(np.ceil(max(t_max * 1.25, self._panel * n_have + 10.0) / self._panel))
        edges = self._panel * np.arange(n_have, n_want + 1)
        a, b = edges[:-1], edges[1:]
        whole = self._velocity_integral(a, b)
        m = 0.5 * (a + b)
        halves = self._velocity_integral(a, m) + self._velocity_integral(m, b)
        scale = 1.0 + np.abs(halves).max(initial=0.0)
        if np.abs(whole - halves).max(initial=0.0) > 1e-14 * scale and self._panel > 1e-4:
            self._panel *= 0.5
            self._cumulative = np.array([self.start[:2]])
            self._extend_quadrature(t_max)
            return
        self._cumulative = np.concatenate([self._cumulative, self._cumulative[-1] + np.cumsum(halves, axis=0)])

    def quadrature_table(self, t_max: float) -> tuple[float, np.ndarray] | None:
        """The panel width H and (x_vc, y_vc) at the panel edges 0, H, 2H, ... covering [0, t_max] (the
        quadrature of the Notes; a compiled closed loop completes it the same way), or None without a
        closed-form theta_vc."""
        if self._theta_closed is None:
            return None
        self._integrated(np.array([float(t_max)]))
        return self._panel, self._cumulative

    def _integrated(self, t: np.ndarray) -> np.ndarray:
        if np.any(t < 0):
            raise SimulationError("the virtual centre is defined for t >= 0 only", time=float(np.min(t)))
        if self._theta_closed is not None:
            if t.size and np.max(t) > self._panel * (len(self._cumulative) - 1):
                self._extend_quadrature(float(np.max(t)))
            k = np.minimum(np.floor(t / self._panel).astype(np.int64), len(self._cumulative) - 2)
            start = self._panel * k
            out = np.empty((3, t.size))
            out[:2] = (self._cumulative[k] + self._velocity_integral(start, t)).T
            out[2] = self.start[2] + self._theta_closed(t)[0]
            return out
        if t.size and (not self._segments or np.max(t) > self._t_end):
            self._extend(float(np.max(t)))
        out = np.empty((3, t.size))
        starts = np.array([s[0] for s in self._segments])
        which = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(self._segments) - 1)
        for k in np.unique(which):
            mask = which == k
            out[:, mask] = self._segments[k][2](t[mask])
        return out

    def sample(self, t: np.ndarray) -> ReferenceSample:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        z = self._integrated(t)
        th = self.start[2] + self._theta_closed(t)[0] if self._theta_closed is not None else z[2]
        v, dv, ddv = self.v(t)
        w, dw, ddw = self.omega(t)
        c, s = np.cos(th), np.sin(th)
        pos = np.empty((4, t.size, 2))
        pos[0, :, 0], pos[0, :, 1] = z[0], z[1]
        pos[1, :, 0], pos[1, :, 1] = v * c, v * s
        pos[2, :, 0] = dv * c - v * w * s
        pos[2, :, 1] = dv * s + v * w * c
        pos[3, :, 0] = ddv * c - 2 * dv * w * s - v * dw * s - v * w**2 * c
        pos[3, :, 1] = ddv * s + 2 * dv * w * c + v * dw * c - v * w**2 * s
        theta = np.stack([th, w, dw, ddw])
        return ReferenceSample(pos=pos, theta=theta)

    def describe(self) -> str:
        return f"unicycle v(t) = {self.v.expr}, omega(t) = {self.omega.expr}, start {self.start}"

