"""The extension points: a control law, a plant, a virtual-centre reference and a run metric of your own.

Each is a small protocol (a base class to subclass, or any object with the same attributes); a scenario
names a registered one by its key (:mod:`vsform.registry`; docs/extending.md has a worked example of
each). What every path does with them:

- :class:`Law` replaces the paper's (16) (``kind = "kinematic"``: it returns (v, omega)) or (36)
  (``kind = "dynamic"``: it returns (F, tau)). It sees what a robot of the paper sees -- its own error
  (14) and rates, the coupled sums of (18)-(20), each neighbour's error and coupling gains, the desired
  motion (12)-(13), its gains, mass and inertia, the measured velocities -- for all robots at once in the
  simulator (arrays (..., N, ...)) and for one robot in a ``vsform launch`` agent (N = 1). It must be
  elementwise over the robot axis with the neighbours' values as the only coupling: that is what makes
  it a distributed law that an agent can run.
- :class:`Plant` replaces the unicycle (10) or (29): its state starts with the pose (x, y, theta), it
  takes (v, omega) (``input = "velocity"``) or (F, tau) (``input = "force"``), and says its velocities.
- A reference is a :class:`vsform.core.reference.Reference`: :meth:`sample` returns the virtual centre's
  position and heading with their derivatives of orders 0..3, exact.
- :class:`Metric` is one number per run, computed from a :class:`~vsform.result.Result` by the one
  function every output uses (summary.json, the report, sweep tables).

The paper's own law and plant are available in this form (:class:`PaperLaw`, :class:`UnicyclePlant`), so
that the protocol itself is tested against the built-in path: (16) through :class:`Law` gives the same
trajectory as (16).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, ClassVar, Literal

import numpy as np

from vsform.core import arith
from vsform.core.formation import DesiredMotion
from vsform.core.law import DynamicGains, TrackingGains
from vsform.core.unicycle import dynamic_unicycle, kinematic_unicycle
from vsform.errors import SimulationError, short_repr

LawKind = Literal["kinematic", "dynamic"]


@dataclass(frozen=True)
class Neighbours:
    """Who each of the N robots hears, padded to the largest degree D.

    Attributes
    ----------
    index : (N, D) int
        The neighbours' rows in the arrays of the same :class:`LawContext` (the simulator: robot
        numbers, 0-based; an agent: 0..D-1 of its neighbours' arrays); -1 where a robot has fewer than D.
    gains : (N, D, 3)
        The coupling gains (ct^x_ij, ct^y_ij, ct^theta_ij) of (18)-(20); 0 at padding.
    """

    index: np.ndarray
    gains: np.ndarray

    @property
    def mask(self) -> np.ndarray:
        """(N, D) True where a neighbour is."""
        return self.index >= 0

    @classmethod
    def of(cls, rows: np.ndarray, cols: np.ndarray, gains: np.ndarray, n: int) -> Neighbours:
        """From directed edges (robot ``rows[e]`` hears ``cols[e]`` with gains ``gains[e]`` (3,))."""
        rows, cols = np.asarray(rows, dtype=np.int64), np.asarray(cols, dtype=np.int64)
        order = np.lexsort((cols, rows))
        rows, cols, gains = rows[order], cols[order], np.asarray(gains, dtype=float).reshape(-1, 3)[order]
        degree = np.bincount(rows, minlength=n) if len(rows) else np.zeros(n, dtype=np.int64)
        d = int(degree.max()) if n else 0
        index = np.full((n, d), -1, dtype=np.int64)
        g = np.zeros((n, d, 3))
        start = np.concatenate([[0], np.cumsum(degree)[:-1]]).astype(np.int64)
        slot = np.arange(len(rows)) - start[rows]
        index[rows, slot] = cols
        g[rows, slot] = gains
        return cls(index, g)

    def gather(self, values: np.ndarray) -> np.ndarray:
        """(..., N, 3) per-robot values -> (..., N, D, 3), the neighbours' values (0 at padding)."""
        out = values[..., np.where(self.mask, self.index, 0), :]
        return np.where(self.mask[..., None], out, 0.0)


@dataclass(frozen=True)
class LawContext:
    """What a robot's law may read, for N robots at n_t instants. Arrays are (n_t, N, ...).

    Attributes
    ----------
    t : (n_t,) times [s]
    pose : (n_t, N, 3) measured poses (x, y, theta)
    velocity : (n_t, N, 2) measured (v, omega) -- the dynamic model's state (29), or a plant's own; for
        the kinematic unicycle (10), which has no velocity state, None
    desired : the desired motion (12)-(13) (:class:`~vsform.core.formation.DesiredMotion`; (n_t, N))
    error : (n_t, N, 3) (xe, ye, thetae), Eq. (14), thetae continuous (never wrapped)
    sums : (n_t, N, 3) coupled sums c_i e_i + sum_j ct_ij (e_i - e_j), the rows of (18)-(20) times the errors
    error_rate, rate_sums : (n_t, N, 3) the error rates (33) at the measured velocities and their coupled
        sums; only where ``velocity`` is known, else None
    neighbours : :class:`Neighbours`
    neighbour_error : (n_t, N, D, 3) each neighbour's error (0 at padding)
    neighbour_error_rate : (n_t, N, D, 3) or None, likewise
    gains, dynamic_gains : per robot (N,) (Tables 1 and 2)
    mass, inertia : (N,) the law's model values m_i, J_i
    robots : (N,) the robots' numbers (0-based) in the formation
    """

    t: np.ndarray
    pose: np.ndarray
    velocity: np.ndarray | None
    desired: DesiredMotion
    error: np.ndarray
    sums: np.ndarray
    error_rate: np.ndarray | None
    rate_sums: np.ndarray | None
    neighbours: Neighbours
    gains: TrackingGains
    dynamic_gains: DynamicGains
    mass: np.ndarray
    inertia: np.ndarray
    robots: np.ndarray
    given_neighbour_error: np.ndarray | None = field(default=None, repr=False)
    given_neighbour_error_rate: np.ndarray | None = field(default=None, repr=False)

    @cached_property
    def neighbour_error(self) -> np.ndarray:
        if self.given_neighbour_error is not None:
            return self.given_neighbour_error
        return self.neighbours.gather(self.error)

    @cached_property
    def neighbour_error_rate(self) -> np.ndarray | None:
        if self.given_neighbour_error_rate is not None:
            return self.given_neighbour_error_rate
        return None if self.error_rate is None else self.neighbours.gather(self.error_rate)


class Law:
    """A formation control law of your own, in place of (16) or (36).

    Subclass it, set :attr:`kind` and implement :meth:`__call__`; register the class under a key
    (:func:`vsform.register` or an entry point in ``vsform.laws``) and name the key in a scenario::

        law: kinematic
        controller: {type: vd-cos, parameters: {omega_max: 2.0}}

    The scenario's ``parameters`` are the keyword arguments of ``__init__`` (checked against its
    signature and annotations, errors naming the field).
    """

    kind: ClassVar[LawKind] = "kinematic"
    """'kinematic': returns (v, omega) for the unicycle (10); 'dynamic': returns (F, tau) for (29)."""
    name: str = ""
    """How reports name it (default: the registered key)."""
    pointwise: ClassVar[Any] = None
    """Optional, kinematic laws: the law for one robot as plain scalar arithmetic, the form of
    :func:`vsform.core.arith.formation_velocities` -- a static method
    ``pointwise(p, v_d, omega_d, sx, sy, st, xe, ye, the) -> (v, omega)`` with ``p`` the float array of
    :meth:`pointwise_parameters`, (sx, sy, st) the robot's coupled sums and (xe, ye, the) its error (14).
    With it (and numba) :func:`vsform.simulate` compiles the law into its closed loop instead of running
    :meth:`__call__` on the reference path; the solver then estimates the Jacobian itself (the exact one
    is (16)'s). It must compute what :meth:`__call__` computes: the tests of the example check both."""

    def pointwise_parameters(self) -> Any:
        """The parameters :attr:`pointwise` reads, as a sequence of floats (default: none)."""
        return ()

    def __call__(self, ctx: LawContext) -> tuple[np.ndarray, ...]:
        """The inputs of every robot of ``ctx``: (v, omega) [m/s, rad/s], each (n_t, N) -- or, dynamic,
        (F, tau) [N, N m], optionally followed by the velocities it steers to (v_bar, omega_bar), which
        the result records as the velocity errors (31) (NaN when not given)."""
        raise NotImplementedError(f"{type(self).__name__}.__call__: a Law must compute the robots' inputs")


class PaperLaw(Law):
    """The paper's law as a :class:`Law`: (16) (``kind='kinematic'``) or (30), (33), (36) (``'dynamic'``).

    Not registered (the scenario's ``law`` without ``controller`` runs it, compiled): it is the check
    that the protocol passes a law exactly what the built-in path does.
    """

    def __init__(self, kind: LawKind = "kinematic") -> None:
        self.kind = kind  # type: ignore[misc]
        self.name = f"the paper's law ({'16' if kind == 'kinematic' else '36'})"

    def __call__(self, ctx: LawContext) -> tuple[np.ndarray, ...]:
        d, s = ctx.desired, ctx.sums
        if self.kind == "kinematic":
            return arith.formation_velocities(d.v, d.omega, s[..., 0], s[..., 1], s[..., 2])
        assert ctx.velocity is not None and ctx.rate_sums is not None
        r, g = ctx.rate_sums, ctx.dynamic_gains
        v_bar, omega_bar, force, torque = arith.dynamic_formation_law(
            d.v, d.omega, d.dv, d.domega, s[..., 0], s[..., 1], s[..., 2], r[..., 0], r[..., 1], r[..., 2],
            ctx.error[..., 0], ctx.velocity[..., 0], ctx.velocity[..., 1], g.c_vx, g.c_vv, g.c_omega,
            ctx.mass, ctx.inertia)
        return force, torque, v_bar, omega_bar


class Plant:
    """A robot model of your own, in place of the unicycle (10) or (29).

    Its state (k numbers per robot) starts with the pose (x, y, theta); the rest is its own (velocities,
    actuator states, ...). Subclass it and set :attr:`input` and :attr:`state_size`; register it under a
    key (:func:`vsform.register` / entry points in ``vsform.plants``) and name it as ``plant.type``
    (parameters in ``plant.parameters``).
    """

    input: ClassVar[Literal["velocity", "force"]] = "velocity"
    """'velocity': driven by (v, omega), with the kinematic law; 'force': by (F, tau), with the dynamic law."""
    state_size: int = 3
    name: str = ""

    def initial_state(self, pose: np.ndarray, velocity: np.ndarray) -> np.ndarray:
        """(N, k) from the robots' initial poses (N, 3) and velocities (N, 2) (``robots[].velocity``)."""
        raise NotImplementedError(f"{type(self).__name__}.initial_state")

    def derivative(self, t: np.ndarray, state: np.ndarray, inputs: np.ndarray) -> np.ndarray:
        """d(state)/dt, (..., N, k), for the states (..., N, k) and inputs (..., N, 2) at times t."""
        raise NotImplementedError(f"{type(self).__name__}.derivative")

    def velocity(self, state: np.ndarray) -> np.ndarray:
        """(..., N, 2) the robots' (v, omega) in ``state``: what their odometry measures."""
        raise NotImplementedError(f"{type(self).__name__}.velocity")

    step: Any = None
    """Optional ``step(state (N, k), inputs (N, 2), dt) -> state``: the exact motion over ``dt`` with the
    inputs held (the sampled-data loop uses it; without one it integrates :meth:`derivative` with an
    adaptive solver at rtol 1e-10 over each hold)."""


class UnicyclePlant(Plant):
    """The paper's unicycle as a :class:`Plant`: (10) (``input='velocity'``) or (29) (``'force'``)."""

    def __init__(self, input: Literal["velocity", "force"] = "velocity", mass: Any = 1.0, inertia: Any = 1.0) -> None:
        self.input = input  # type: ignore[misc]
        self.state_size = 3 if input == "velocity" else 5
        self.mass, self.inertia = np.asarray(mass, dtype=float), np.asarray(inertia, dtype=float)
        self.name = "unicycle (10)" if input == "velocity" else "unicycle (29)"

    def initial_state(self, pose: np.ndarray, velocity: np.ndarray) -> np.ndarray:
        return pose.copy() if self.input == "velocity" else np.concatenate([pose, velocity], axis=-1)

    def derivative(self, t: np.ndarray, state: np.ndarray, inputs: np.ndarray) -> np.ndarray:
        """(10) or (29), by the core's own functions (:mod:`vsform.core.unicycle`)."""
        if self.input == "velocity":
            return kinematic_unicycle(state, inputs[..., 0], inputs[..., 1])
        return dynamic_unicycle(state, inputs[..., 0], inputs[..., 1], self.mass, self.inertia)

    def velocity(self, state: np.ndarray) -> np.ndarray:
        if self.input == "velocity":
            raise NotImplementedError("the kinematic unicycle (10) has no velocity state")
        return state[..., 3:5]


class Metric:
    """One number per run, of your own, shown by summary.json, the report and sweep tables.

    Register it (:func:`vsform.register` / entry points in ``vsform.metrics``) and list its key in a
    scenario's ``metrics`` (or a sweep's); it is computed once per run by
    :func:`vsform.views.metrics.user_metrics`.
    """

    unit: str = ""
    description: str = ""

    def __call__(self, result: Any) -> float:
        """The number, from a :class:`vsform.result.Result`."""
        raise NotImplementedError(f"{type(self).__name__}.__call__: a Metric must return a number")


def checked_outputs(law: Law, ctx: LawContext, kind: str, key: str = ""
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Call ``law`` on ``ctx`` and return (u1, u2, v_bar, omega_bar), each of the robots' shape (n_t, N):
    kinematic (v, omega, v, omega); dynamic (F, tau, v_bar, omega_bar), NaN where the law gives only (F, tau).

    Raises
    ------
    SimulationError
        Naming the law, when it returns anything else (not 2 or 4 arrays of the robots' shape).
    """
    out = law(ctx)
    shape = ctx.error.shape[:-1]
    who = law_name(law, key)
    n = len(out) if isinstance(out, (tuple, list)) else -1
    if n not in ((2,) if kind == "kinematic" else (2, 4)):
        want = "(v, omega)" if kind == "kinematic" else "(F, tau) or (F, tau, v_bar, omega_bar)"
        raise SimulationError(f"the {kind} law {who!r} must return {want}; got {short_repr(out)}")
    try:
        parts = [np.broadcast_to(np.asarray(x, dtype=float), shape) for x in out]
    except (ValueError, TypeError) as exc:
        raise SimulationError(f"the law {who!r} returned arrays that are not one value per robot {shape}: "
                              f"{exc}") from None
    if kind == "kinematic":
        return parts[0], parts[1], parts[0], parts[1]
    if n == 2:
        nan = np.full(shape, np.nan)
        return parts[0], parts[1], nan, nan
    return parts[0], parts[1], parts[2], parts[3]


def law_name(law: Law, key: str = "") -> str:
    """How messages and reports name a law: its ``name``, else the key, else its class."""
    return getattr(law, "name", "") or key or type(law).__name__
