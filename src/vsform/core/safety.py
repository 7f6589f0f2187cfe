"""Barrier certificates for unicycles: the constraints a safety filter puts on the law's commands.

The barrier-certificate safety filter (Wang, Ames and Egerstedt, "Safety barrier certificates for
collisions-free multirobot systems", IEEE T-RO 33(3), 2017; the Robotarium's
``create_uni_barrier_certificate_with_boundary`` is the same idea for its GRITS-bots) keeps every robot
outside the others' safety discs, outside static obstacles and inside an arena, by changing the law's
commands as little as possible. This module holds its mathematics as arrays: the near-identity map of
each unicycle to a point ahead of it, the barrier functions with their exact first and second
derivatives, and the linear constraints ``A u >= b`` on the commands that make each barrier's safe set
forward invariant. Solving the quadratic programme is :mod:`vsform.sim.safety`'s.

Near-identity projection. The unicycle (10) is not controllable in the direction of its wheel axle;
the point ``p_i = (x_i + l cos theta_i, y_i + l sin theta_i)`` a distance ``l`` (``projection``) ahead
of it is fully actuated::

    dp_i/dt = J(theta_i) (v_i, omega_i),   J(theta) = [[cos theta, -l sin theta], [sin theta, l cos theta]]

(``J`` is invertible for ``l > 0``), and its acceleration under (29) is
``d2p_i/dt2 = J(theta_i) (dv_i/dt, domega_i/dt) + R(theta_i) (-l omega_i^2, v_i omega_i)``.
A robot's centre is within ``l`` of its point, so keeping the points ``distance + 2 l`` apart keeps the
centres ``distance`` apart, and a point ``clearance + l`` from an obstacle keeps the centre ``clearance``
from it: the projection makes the guarantee conservative by ``l``, never wrong.

Barrier functions. Every constraint is written in one form: a *signed distance* ``s(p)`` (the distance
between two points; to a circle's rim; to a convex polygon, negative inside; to an arena wall, positive
inside) with its gradient ``g = ds/dp`` and Hessian ``H = d2s/dp2``, and the barrier

    h = s |s| - m^2   (safe iff s >= m),   dh/dp = 2 |s| g,   d2h/dp2 = 2 sgn(s) g g' + 2 |s| H,

so that between two robots ``h = ||p_i - p_j||^2 - m^2``, the Robotarium's. All barriers are in m^2 and
share one gain.

Constraints. Kinematic law (10): the commands are (v, omega); the barrier's safe set {h >= 0} is
forward invariant when ``dh/dt >= -alpha(h)`` (Ames et al. 2017) with the class-K function
``alpha(h) = gamma h`` (``linear``) or ``gamma h^3`` (``cubic``, the Robotarium's), a constraint linear in
the commands. Dynamic law (29): the inputs (F, tau) act on the accelerations, two derivatives below h
(relative degree 2), so the filter constrains the accelerations (a, alpha) = (F/m, tau/J) through the
exponential / high-order barrier ``psi = dh/dt + alpha(h)`` (Nguyen and Sreenath 2016; Xiao and Belta
2019): ``dpsi/dt >= -beta psi``, i.e.

    d2h/dt2 + alpha'(h) dh/dt + beta (dh/dt + alpha(h)) >= 0,

linear in (a, alpha). Both {h >= 0} and {psi >= 0} are then forward invariant; robots at rest with h > 0
start inside both (psi = alpha(h) > 0). The velocity limits are bounds on the variables: (v, omega)
themselves for (10); for (29), the accelerations that keep |v + a h| <= v_max over a hold of h
(exact under the zero-order hold, where v is linear in time), see :func:`speed_bounds`.

Sharing a pairwise constraint. Jointly (one quadratic programme for all), the pair's row involves both
robots. Split (Wang-Ames-Egerstedt 2017, Section IV), robot i enforces ``dh/dp_i . dp_i/dt >= -alpha/2``
with its own commands only and robot j the other half: their sum is the joint constraint, so the split
is sound (more conservative) and each robot can solve its own programme from what it senses.

Commands are ordered robot by robot: ``u = (v_1, omega_1, v_2, omega_2, ...)`` (kinematic) or
``(a_1, alpha_1, ...)`` (dynamic). Nothing here reads a schema.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

ClassK = Literal["linear", "cubic"]
Share = Literal["joint", "split"]

KIND_PAIR, KIND_OBSTACLE, KIND_ARENA = 0, 1, 2
"""Constraint kinds (``Constraints.kind``): between two robots, to an obstacle, to an arena wall."""


# ------------------------------------------------------------------------------------------ geometry
@dataclass(frozen=True)
class Circle:
    """A circular obstacle: centre (2,) [m] and radius [m]."""

    centre: np.ndarray
    radius: float


@dataclass(frozen=True)
class Polygon:
    """A convex polygonal obstacle: vertices (V, 2) [m], counter-clockwise (:func:`convex_polygon`)."""

    vertices: np.ndarray


@dataclass(frozen=True)
class Arena:
    """A rectangular arena the robots stay inside: [x_min, x_max] x [y_min, y_max] [m]."""

    x_min: float
    x_max: float
    y_min: float
    y_max: float


Obstacle = Circle | Polygon


def convex_polygon(vertices: np.ndarray) -> Polygon:
    """A :class:`Polygon` of vertices (V, 2) in either order, made counter-clockwise (positive area)."""
    v = np.asarray(vertices, dtype=float)
    area = 0.5 * float(np.sum(v[:, 0] * np.roll(v[:, 1], -1) - np.roll(v[:, 0], -1) * v[:, 1]))
    return Polygon(v if area > 0 else v[::-1].copy())


def is_convex(vertices: np.ndarray) -> bool:
    """Whether vertices (V >= 3, 2) in order are a strictly convex polygon (no three on a line, simple)."""
    v = np.asarray(vertices, dtype=float)
    d = np.roll(v, -1, axis=0) - v
    cross = d[:, 0] * np.roll(d[:, 1], -1) - d[:, 1] * np.roll(d[:, 0], -1)
    if not (np.all(cross > 0) or np.all(cross < 0)):
        return False
    turn = np.arctan2(cross, np.sum(d * np.roll(d, -1, axis=0), axis=1))
    return bool(abs(abs(turn.sum()) - 2 * np.pi) < 1e-9)  # turns once: not a star


@dataclass(frozen=True)
class Barrier:
    """The filter's parameters (the ``safety:`` keys, translated).

    Attributes
    ----------
    distance : safety distance between robot centres [m]
    projection : l, distance of the projected point ahead of the robot [m], > 0
    gain : gamma of alpha(h) [1/s (linear) or 1/(s m^4) (cubic)]
    class_k : ``linear`` (alpha = gamma h) or ``cubic`` (alpha = gamma h^3)
    clearance : least distance from a robot's centre to an obstacle or an arena wall [m]
    velocity_gain : beta of the dynamic law's second barrier [1/s]
    max_speed, max_turn_rate : limits |v| [m/s], |omega| [rad/s] of the filtered command (inf: none)
    """

    distance: float
    projection: float
    gain: float
    class_k: ClassK = "linear"
    clearance: float = 0.0
    velocity_gain: float = 1.0
    max_speed: float = np.inf
    max_turn_rate: float = np.inf

    @property
    def pair_margin(self) -> float:
        """Least distance between two projected points that keeps the centres ``distance`` apart [m]."""
        return self.distance + 2.0 * self.projection

    @property
    def obstacle_margin(self) -> float:
        """Least distance of a projected point to an obstacle or wall that keeps the centre ``clearance`` off [m]."""
        return self.clearance + self.projection

    @property
    def point_speed(self) -> float:
        """Largest speed of a projected point under the limits, sqrt(v_max^2 + l^2 omega_max^2) [m/s]."""
        return float(np.hypot(self.max_speed, self.projection * self.max_turn_rate))

    @property
    def weights(self) -> np.ndarray:
        """(2,) the quadratic programme's weights of (v, omega): the projected point's metric (1, l^2)."""
        return np.array([1.0, self.projection ** 2])


# ---------------------------------------------------------------------------------- the projection
def projected_points(pose: np.ndarray, projection: float) -> np.ndarray:
    """Points a distance l ahead of the robots: p = (x + l cos theta, y + l sin theta).

    Parameters
    ----------
    pose : (N, 3+) poses (x, y, theta, ...) [m, m, rad]
    projection : l [m]

    Returns
    -------
    (N, 2) [m]
    """
    th = pose[:, 2]
    return np.stack([pose[:, 0] + projection * np.cos(th), pose[:, 1] + projection * np.sin(th)], axis=-1)


def point_map(theta: np.ndarray, projection: float) -> np.ndarray:
    """J(theta) of dp/dt = J (v, omega) (and of the acceleration's input part): (N, 2, 2)."""
    c, s = np.cos(theta), np.sin(theta)
    out = np.empty((theta.size, 2, 2))
    out[:, 0, 0], out[:, 0, 1], out[:, 1, 0], out[:, 1, 1] = c, -projection * s, s, projection * c
    return out


def point_velocity(theta: np.ndarray, v: np.ndarray, omega: np.ndarray, projection: float) -> np.ndarray:
    """dp/dt = J(theta) (v, omega) of the projected points: (N, 2) [m/s]."""
    c, s = np.cos(theta), np.sin(theta)
    return np.stack([v * c - projection * omega * s, v * s + projection * omega * c], axis=-1)


def point_drift(theta: np.ndarray, v: np.ndarray, omega: np.ndarray, projection: float) -> np.ndarray:
    """The input-free part of d2p/dt2 under (29): R(theta) (-l omega^2, v omega), (N, 2) [m/s^2]."""
    c, s = np.cos(theta), np.sin(theta)
    a, b = -projection * omega ** 2, v * omega
    return np.stack([c * a - s * b, s * a + c * b], axis=-1)


# --------------------------------------------------------------------------------- signed distances
@dataclass(frozen=True)
class Distance:
    """A signed distance s (M,) [m] with its gradient g (M, 2) and Hessian H (M, 2, 2) in the point."""

    s: np.ndarray
    g: np.ndarray
    hess: np.ndarray


def _radial(delta: np.ndarray, offset: np.ndarray) -> Distance:
    """s = ||delta|| - offset with g = delta / ||delta||, H = (I - g g') / ||delta|| (delta != 0)."""
    rho = np.sqrt(delta[:, 0] ** 2 + delta[:, 1] ** 2)
    rho_safe = np.where(rho > 0, rho, 1.0)
    g = delta / rho_safe[:, None]
    if not np.all(rho > 0):  # coincident points: any direction will do
        g[rho == 0] = (1.0, 0.0)
    hess = (np.eye(2) - g[:, :, None] * g[:, None, :]) / rho_safe[:, None, None]
    return Distance(rho - offset, g, hess)


def pair_distance(points: np.ndarray, pairs: np.ndarray) -> Distance:
    """Distance between projected points i and j of each pair (P, 2), in delta = p_i - p_j."""
    return _radial(points[pairs[:, 0]] - points[pairs[:, 1]], np.zeros(pairs.shape[0]))


def circle_distance(points: np.ndarray, circle: Circle) -> Distance:
    """Signed distance of each point (N, 2) to a circle's rim (negative inside)."""
    n = points.shape[0]
    return _radial(points - circle.centre, np.full(n, circle.radius))


def polygon_distance(points: np.ndarray, polygon: Polygon) -> Distance:
    """Signed distance of each point (N, 2) to a convex polygon (negative inside).

    Outside, the distance to the nearest point of the boundary: to an edge (gradient its outward normal,
    Hessian 0) or a vertex (radial from it). Inside, minus the distance to the nearest edge's line.
    The distance is C^1 outside; inside, its gradient switches where two edges are equally near.
    """
    v = polygon.vertices
    a, b = v, np.roll(v, -1, axis=0)
    e = b - a
    length2 = np.sum(e * e, axis=1)
    normal = np.stack([e[:, 1], -e[:, 0]], axis=-1) / np.sqrt(length2)[:, None]  # outward (counter-clockwise)
    rel = points[:, None, :] - a[None]  # (N, V, 2)
    side = np.einsum("nvk,vk->nv", rel, normal)  # signed distance to each edge's line
    inside = np.all(side <= 0, axis=1)
    lam = np.clip(np.einsum("nvk,vk->nv", rel, e) / length2, 0.0, 1.0)
    nearest = a[None] + lam[..., None] * e[None]  # nearest point of each edge
    d2 = np.sum((points[:, None, :] - nearest) ** 2, axis=-1)
    k = np.argmin(d2, axis=1)
    n = points.shape[0]
    rows = np.arange(n)
    out_q = nearest[rows, k]
    on_edge = (lam[rows, k] > 0) & (lam[rows, k] < 1)
    radial = _radial(points - out_q, np.zeros(n))
    g = np.where(on_edge[:, None], normal[k], radial.g)
    hess = np.where(on_edge[:, None, None], 0.0, radial.hess)
    s = np.sqrt(d2[rows, k])
    k_in = np.argmax(side, axis=1)
    s = np.where(inside, side[rows, k_in], s)
    g = np.where(inside[:, None], normal[k_in], g)
    hess = np.where(inside[:, None, None], 0.0, hess)
    return Distance(s, g, hess)


def obstacle_distance(points: np.ndarray, obstacle: Obstacle) -> Distance:
    """:func:`circle_distance` or :func:`polygon_distance`."""
    if isinstance(obstacle, Circle):
        return circle_distance(points, obstacle)
    return polygon_distance(points, obstacle)


def wall_distance(points: np.ndarray, arena: Arena) -> Distance:
    """Signed distance of each point (N, 2) to each arena wall, positive inside: (4N,) ordered
    (x_min, x_max, y_min, y_max) for robot 1, then robot 2, ..."""
    x, y = points[:, 0], points[:, 1]
    s = np.stack([x - arena.x_min, arena.x_max - x, y - arena.y_min, arena.y_max - y], axis=-1).reshape(-1)
    g = np.tile(np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]]), (points.shape[0], 1))
    return Distance(s, g, np.zeros((s.size, 2, 2)))


# ------------------------------------------------------------------------------------------ barriers
@dataclass(frozen=True)
class BarrierValue:
    """h = s|s| - m^2 (M,) [m^2], dh/dp (M, 2) [m], d2h/dp2 (M, 2, 2) [-]."""

    h: np.ndarray
    grad: np.ndarray
    hess: np.ndarray


def barrier_of(d: Distance, margin: np.ndarray | float) -> BarrierValue:
    """The barrier h = s|s| - m^2 of a signed distance, with its exact gradient and Hessian."""
    s, g = d.s, d.g
    h = s * np.abs(s) - np.asarray(margin) ** 2
    grad = 2.0 * np.abs(s)[:, None] * g
    hess = 2.0 * np.sign(s)[:, None, None] * g[:, :, None] * g[:, None, :] + 2.0 * np.abs(s)[:, None, None] * d.hess
    return BarrierValue(h, grad, hess)


def class_k(h: np.ndarray, gain: float, form: ClassK) -> np.ndarray:
    """alpha(h) = gamma h (linear) or gamma h^3 (cubic)."""
    return gain * h if form == "linear" else gain * h ** 3


def class_k_slope(h: np.ndarray, gain: float, form: ClassK) -> np.ndarray:
    """alpha'(h) = gamma (linear) or 3 gamma h^2 (cubic)."""
    return np.full_like(h, gain) if form == "linear" else 3.0 * gain * h ** 2


# ---------------------------------------------------------------------------------------- constraints
@dataclass(frozen=True)
class Constraints:
    """Linear constraints on the robots' commands, each row on at most two robots:
    ``sum_c coef[m, c] . u[robots[m, c]] >= b[m]`` over the robots c = 0, 1 of row m that are not -1.

    Attributes
    ----------
    coef : (M, 2, 2) each row's coefficients of the (two) commands of each of its (two) robots
    robots : (M, 2) the robots (0-based) of each row; -1 where a row has none (an obstacle's second)
    b : (M,) right-hand sides
    kind : (M,) KIND_PAIR / KIND_OBSTACLE / KIND_ARENA
    h : (M,) the barrier's value (h < 0: already unsafe)
    """

    coef: np.ndarray
    robots: np.ndarray
    b: np.ndarray
    kind: np.ndarray
    h: np.ndarray

    @classmethod
    def empty(cls) -> Constraints:
        return cls(np.zeros((0, 2, 2)), np.zeros((0, 2), dtype=np.int64), np.zeros(0), np.zeros(0, dtype=np.int64),
                   np.zeros(0))

    @staticmethod
    def stack(parts: list[Constraints]) -> Constraints:
        parts = [p for p in parts if p.b.size]
        if len(parts) == 1:
            return parts[0]
        if not parts:
            return Constraints.empty()
        return Constraints(*(np.concatenate([getattr(p, f) for p in parts]) for f in
                             ("coef", "robots", "b", "kind", "h")))

    @property
    def size(self) -> int:
        return int(self.b.size)

    def values(self, u: np.ndarray) -> np.ndarray:
        """(M,) the left-hand sides at commands u (N, 2)."""
        r = np.maximum(self.robots, 0)
        out = np.sum(self.coef[:, 0] * u[r[:, 0]], axis=1)
        second = self.robots[:, 1] >= 0
        if second.any():
            out = out + np.where(second, np.sum(self.coef[:, 1] * u[r[:, 1]], axis=1), 0.0)
        return out

    def holds(self, u: np.ndarray) -> bool:
        """Whether every row holds at commands u (N, 2)."""
        return bool(np.all(self.values(u) >= self.b))

    def dense(self, columns: np.ndarray, n_var: int) -> np.ndarray:
        """(M, n_var) the rows as a matrix; robot r's commands at columns 2 c, 2 c + 1 with c = columns[r]
        (-1: not variables -- a row's part on such a robot must be zero)."""
        a = np.zeros((self.size, n_var))
        rows = np.arange(self.size)
        for c in (0, 1):
            rb = self.robots[:, c]
            ok = rb >= 0
            col = columns[rb[ok]]
            keep = col >= 0
            a[rows[ok][keep, None], 2 * col[keep, None] + np.arange(2)] = self.coef[ok, c][keep]
        return a


@dataclass(frozen=True)
class Motion:
    """What the constraints need of the robots: projected points, J(theta), and (dynamic law) the
    points' velocities and input-free accelerations.

    Attributes
    ----------
    points : (N, 2) projected points [m]
    jac : (N, 2, 2) J(theta)
    velocity : (N, 2) dp/dt [m/s] (dynamic law; zeros for the kinematic)
    drift : (N, 2) input-free part of d2p/dt2 [m/s^2] (dynamic law)
    speed : (N, 2) (v, omega) (dynamic law)
    dynamic : whether the commands are accelerations (29) rather than velocities (10)
    """

    points: np.ndarray
    jac: np.ndarray
    velocity: np.ndarray
    drift: np.ndarray
    speed: np.ndarray
    dynamic: bool

    @classmethod
    def of(cls, state: np.ndarray, projection: float, dynamic: bool) -> Motion:
        """From states (N, 3) (kinematic) or (N, 5) (dynamic: x, y, theta, v, omega)."""
        th = state[:, 2]
        n = state.shape[0]
        if dynamic:
            v, w = state[:, 3], state[:, 4]
            vel, drift, speed = (point_velocity(th, v, w, projection), point_drift(th, v, w, projection),
                                 state[:, 3:5].copy())
        else:
            vel = drift = speed = np.zeros((n, 2))
        return cls(projected_points(state, projection), point_map(th, projection), vel, drift, speed, dynamic)


def _rhs(bv: BarrierValue, vel: np.ndarray, drift: np.ndarray, p: Barrier, dynamic: bool) -> np.ndarray:
    """The part of a constraint row that does not multiply the commands, moved right: ``b`` of ``A u >= b``.

    Kinematic: -alpha(h). Dynamic: -(dpdot' H dpdot + grad . drift + alpha'(h) hdot + beta (hdot + alpha(h))),
    with dpdot, drift the (relative) point velocity and drift the barrier sees.
    """
    alpha = class_k(bv.h, p.gain, p.class_k)
    if not dynamic:
        return -alpha
    hdot = np.sum(bv.grad * vel, axis=1)
    curv = np.einsum("ma,mab,mb->m", vel, bv.hess, vel)
    return -(curv + np.sum(bv.grad * drift, axis=1) + class_k_slope(bv.h, p.gain, p.class_k) * hdot
             + p.velocity_gain * (hdot + alpha))


def _times_jac(grad: np.ndarray, jac: np.ndarray) -> np.ndarray:
    """grad' J for each row: (M, 2) from grad (M, 2) and J (M, 2, 2)."""
    return grad[:, 0, None] * jac[:, 0, :] + grad[:, 1, None] * jac[:, 1, :]


def pair_constraints(motion: Motion, p: Barrier, pairs: np.ndarray, share: Share,
                     margin: np.ndarray | None = None, owners: np.ndarray | None = None) -> Constraints:
    """Constraints between the robots of each pair (P, 2) of h = ||p_i - p_j||^2 - m^2 >= 0.

    Parameters
    ----------
    motion : the robots' :class:`Motion`
    p : the parameters (m = ``p.pair_margin`` unless ``margin`` (P,) is given: e.g. inflated by the age
        of a neighbour's pose)
    pairs : (P, 2) robots (i, j), 0-based
    share : ``joint``: one row per pair on both robots' commands; ``split``: robot i's half on its own
        commands and robot j's half on its own
    owners : split only: (N,) bool, the robots whose halves are wanted (default all; a decentralised
        robot wants its own only)
    """
    if pairs.shape[0] == 0:
        return Constraints.empty()
    i, j = pairs[:, 0], pairs[:, 1]
    m = np.full(pairs.shape[0], p.pair_margin) if margin is None else margin
    bv = barrier_of(pair_distance(motion.points, pairs), m)
    b = _rhs(bv, motion.velocity[i] - motion.velocity[j], motion.drift[i] - motion.drift[j], p, motion.dynamic)
    gi = _times_jac(bv.grad, motion.jac[i])  # d hdot / d u_i
    gj = -_times_jac(bv.grad, motion.jac[j])
    kind = np.full(i.size, KIND_PAIR)
    if share == "joint":
        return Constraints(np.stack([gi, gj], axis=1), pairs.copy(), b, kind, bv.h)
    own = np.ones(motion.points.shape[0], dtype=bool) if owners is None else owners
    none = np.full(i.size, -1)
    zero = np.zeros_like(gi)
    parts = [Constraints(np.stack([g, zero], axis=1)[own[me]], np.stack([me, none], axis=-1)[own[me]],
                         0.5 * b[own[me]], kind[own[me]], bv.h[own[me]])
             for g, me in ((gi, i), (gj, j))]
    return Constraints.stack(parts)


def _single_rows(motion: Motion, p: Barrier, robots: np.ndarray, d: Distance, margin: float,
                 kind: int) -> Constraints:
    bv = barrier_of(d, margin)
    b = _rhs(bv, motion.velocity[robots], motion.drift[robots], p, motion.dynamic)
    g = _times_jac(bv.grad, motion.jac[robots])
    coef = np.zeros((robots.size, 2, 2))
    coef[:, 0] = g
    return Constraints(coef, np.stack([robots, np.full(robots.size, -1)], -1), b, np.full(robots.size, kind), bv.h)


def static_constraints(motion: Motion, p: Barrier, robots: np.ndarray, obstacles: tuple[Obstacle, ...],
                       arena: Arena | None) -> Constraints:
    """Each of ``robots``' constraints to every obstacle (h = s|s| - (clearance + l)^2 on the signed
    distance to it) and to every arena wall."""
    if not obstacles and arena is None:
        return Constraints.empty()
    pts = motion.points[robots]
    parts = [_single_rows(motion, p, robots, obstacle_distance(pts, ob), p.obstacle_margin, KIND_OBSTACLE)
             for ob in obstacles]
    if arena is not None:
        parts.append(_single_rows(motion, p, np.repeat(robots, 4), wall_distance(pts, arena), p.obstacle_margin,
                                  KIND_ARENA))
    return Constraints.stack(parts)


def speed_bounds(p: Barrier, speed: np.ndarray, period: float | None) -> tuple[np.ndarray, np.ndarray]:
    """Bounds (K, 2), (K, 2) on the variables of K robots that keep the speed limits.

    Kinematic law (``period`` None): |v| <= max_speed, |omega| <= max_turn_rate. Dynamic law: the
    accelerations (a, alpha) held for ``period`` h from (v, omega) = ``speed`` (K, 2) end inside the
    limits, (-v_max - v)/h <= a <= (v_max - v)/h (and the same for omega); under the zero-order hold v is
    linear in time, so the limit then holds throughout the hold (and a robot beyond it is brought back).
    """
    lim = np.array([p.max_speed, p.max_turn_rate])
    if period is None:
        return np.broadcast_to(-lim, speed.shape).copy(), np.broadcast_to(lim, speed.shape).copy()
    with np.errstate(invalid="ignore"):
        lo = np.where(np.isfinite(lim), (-lim - speed) / period, -np.inf)
        hi = np.where(np.isfinite(lim), (lim - speed) / period, np.inf)
    return lo, hi


def all_pairs(n: int) -> np.ndarray:
    """(n(n-1)/2, 2) every pair (i, j), i < j."""
    i, j = np.triu_indices(n, k=1)
    return np.stack([i, j], axis=-1)


def safety_distances(pose: np.ndarray, obstacles: tuple[Obstacle, ...]) -> tuple[np.ndarray, np.ndarray]:
    """Distances of a run, on arrays: between robot centres and from each centre to each obstacle.

    Parameters
    ----------
    pose : (n_t, N, 2+) positions [m]
    obstacles : the static obstacles

    Returns
    -------
    pairs (n_t, P) distance between the centres of each pair of :func:`all_pairs` [m];
    obstacle (n_t, N, n_obstacles) signed distance of each centre to each obstacle (negative inside) [m].
    """
    n_t, n = pose.shape[:2]
    pr = all_pairs(n)
    xy = pose[..., :2]
    d = np.linalg.norm(xy[:, pr[:, 0]] - xy[:, pr[:, 1]], axis=-1)
    flat = xy.reshape(-1, 2)
    ob = np.stack([obstacle_distance(flat, o).s.reshape(n_t, n) for o in obstacles], axis=-1) if obstacles else \
        np.zeros((n_t, n, 0))
    return d, ob


def episodes(flag: np.ndarray) -> int:
    """Number of runs of True along the first axis of ``flag`` (n_t, ...), counted per column."""
    f = np.asarray(flag, dtype=bool).reshape(flag.shape[0], -1)
    starts = f[0].sum() + np.sum(f[1:] & ~f[:-1])
    return int(starts)


@dataclass(frozen=True)
class SafetyMetrics:
    """How close a run came, on its output samples.

    Attributes
    ----------
    min_distance : least distance between two robot centres [m] (inf with one robot), at ``min_distance_time``
        between robots ``min_distance_pair`` (1-based)
    min_obstacle_distance : least signed distance of a centre to an obstacle [m] (inf without obstacles)
    min_wall_distance : least distance of a centre to an arena wall, negative outside [m] (inf without arena)
    violation_samples : output samples at which a pair was closer than ``distance`` or a centre nearer
        an obstacle or wall than ``clearance``
    violations : episodes of violation (a pair, an obstacle or a wall below its limit over consecutive
        samples counts once)
    """

    min_distance: float
    min_distance_time: float
    min_distance_pair: tuple[int, int]
    min_obstacle_distance: float
    min_wall_distance: float
    violation_samples: int
    violations: int


def safety_metrics(t: np.ndarray, pose: np.ndarray, obstacles: tuple[Obstacle, ...], arena: Arena | None,
                   distance: float | None, clearance: float | None) -> SafetyMetrics:
    """:class:`SafetyMetrics` of a run: times (n_t,), poses (n_t, N, 3); ``distance`` / ``clearance`` the
    limits that count as violations (None: pairs / obstacles and walls are not counted)."""
    d, ob = safety_distances(pose, obstacles)
    n_t = t.size
    if d.shape[1]:
        k, p = np.unravel_index(int(np.argmin(d)), d.shape)
        pr = all_pairs(pose.shape[1])[p]
        md, mt, mp = float(d[k, p]), float(t[k]), (int(pr[0]) + 1, int(pr[1]) + 1)
    else:
        md, mt, mp = float("inf"), float("nan"), (0, 0)
    if arena is not None:
        xy = pose[..., :2]
        walls = np.stack([xy[..., 0] - arena.x_min, arena.x_max - xy[..., 0], xy[..., 1] - arena.y_min,
                          arena.y_max - xy[..., 1]], axis=-1)
    else:
        walls = np.zeros((n_t, pose.shape[1], 0))
    flags = []
    if distance is not None:
        flags.append((d < distance).reshape(n_t, -1))
    if clearance is not None:
        flags += [(ob < clearance).reshape(n_t, -1), (walls < clearance).reshape(n_t, -1)]
    bad = np.hstack(flags) if flags else np.zeros((n_t, 0), dtype=bool)
    return SafetyMetrics(md, mt, mp, float(ob.min()) if ob.size else float("inf"),
                         float(walls.min()) if walls.size else float("inf"), int(bad.any(axis=1).sum()),
                         episodes(bad) if bad.size else 0)
