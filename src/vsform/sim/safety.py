"""The barrier-certificate safety filter as a stage of the controller chain, and its quadratic programme.

At every control instant the filter replaces the law's commands u_nom by the nearest commands (in the
metric of the projected points' velocities, weights (1, l^2) on (v, omega)) that satisfy every barrier
constraint ``A u >= b`` of :mod:`vsform.core.safety` -- the minimally invasive change (Wang, Ames and
Egerstedt 2017; the Robotarium's ``create_uni_barrier_certificate_with_boundary`` does the same for its
robots, in single-integrator coordinates):

    minimise  1/2 sum_i (v_i - v_nom,i)^2 + l^2 (omega_i - omega_nom,i)^2   subject to   A u >= b,
              |v_i| <= max_speed, |omega_i| <= max_turn_rate.

For the dynamic law (29) the variables are the accelerations (a, alpha) = (F/m, tau/J) of the law's
(F, tau) of (36), in the same metric, and the constraints are the second-order barriers of
:mod:`vsform.core.safety` on the robots' actual velocities (see docs/safety.md for why this is the sound
choice rather than filtering the nominal velocities (30) before (36)).

When every constraint already holds at u_nom (and u_nom is within the limits), the filter returns
u_nom itself, bit for bit: no solver is called. Otherwise the programme goes to a real QP solver
through ``qpsolvers`` (default DAQP, a dual active-set solver for small dense programmes; measured in
docs/safety.md), warm-started from the previous solution. If the solver finds no solution (the
constraints cannot all hold: robots already closer than allowed, boxed in, or speed limits too tight),
the fallback programme adds one slack per barrier row, weighted by ``slack_weight``: it always has a
solution; the instants and the largest slack are reported, never an exception.

Modes. ``centralized``: one programme for all robots, each pairwise constraint on both robots'
commands (``joint``). ``decentralized``: each robot solves its own two-variable programme with the
robots it senses (within ``sensing_radius``), taking half of each pairwise constraint (``split``),
with every obstacle and wall constraint in full. What a robot knows of the others: without a network,
the camera's latest frames (``Sensed.measured``); with ``network``, the latest pose each neighbour
*broadcast* (its measured state at its send instant), through the simulated channel of the link
neighbour -> robot (:func:`vsform.sim.network.deliver` over every ordered pair: for graph neighbours the
very realisation of their coupling messages, since the pose rides in the same message; for the others,
the network's default channel). A pose ``age`` seconds old is inflated: the margin to that robot grows
by ``point_speed x age`` with ``point_speed = sqrt(max_speed^2 + (l max_turn_rate)^2)``, the largest
distance its projected point can have moved since (the camera's own latency counts as age too).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from vsform.config.scenario import Scenario
from vsform.core.closed_loop import System
from vsform.core.graph import Links
from vsform.core.safety import (
    Arena,
    Barrier,
    Circle,
    Constraints,
    Motion,
    Obstacle,
    Share,
    all_pairs,
    convex_polygon,
    pair_constraints,
    safety_metrics,
    speed_bounds,
    static_constraints,
)
from vsform.result import Result
from vsform.sim.network import Deliveries, deliver
from vsform.sim.timeline import Commands, Sensed

__all__ = ["PoseChannels", "QPOutcome", "SafetyFilter", "SafetySetup", "continuous_as_sampled", "filter_robot",
           "geometry", "safety_filter", "safety_setup", "safety_summary", "solve_filter_qp"]

FEASIBILITY_TOL = 1e-7
"""A solver's answer is taken when it violates no row by more than this (relative to the row's scale)."""
_BIG = 1e20  # an infinite bound, for solvers that want finite ones
STALL_S = 1.0
"""A robot held almost still by the filter (its projected point's speed below a tenth of the law's) for at
least this long [s] is reported as a stall (``Result.info['safety']['stalls']``)."""
MAX_STALLS = 50


# ------------------------------------------------------------------------------------------ set-up
@dataclass(frozen=True)
class SafetySetup:
    """The filter of a scenario: its parameters, the obstacles and arena, and the robots' m, J.

    Attributes
    ----------
    barrier : the barrier parameters (:class:`vsform.core.safety.Barrier`)
    obstacles, arena : the static geometry
    mode : ``centralized`` | ``decentralized``
    sensing_radius : decentralized: the radius a robot senses within [m] (inf: all)
    solver : the qpsolvers name
    slack_weight : weight of the fallback's slack
    dynamic : the law is (36): commands (F, tau), variables the accelerations
    mass, inertia : (N,) the law's model m, J (to turn (F, tau) into accelerations and back)
    inflation : point speed bound [m/s] by which the margin grows per second of a pose's age (0 without limits)
    period : the control period h [s] (the dynamic law's speed bounds are over one hold)
    """

    barrier: Barrier
    obstacles: tuple[Obstacle, ...]
    arena: Arena | None
    mode: str
    sensing_radius: float
    solver: str
    slack_weight: float
    dynamic: bool
    mass: np.ndarray
    inertia: np.ndarray
    inflation: float
    period: float

    def bounds(self, speed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Bounds (K, 2) of K robots' variables at velocities ``speed`` (K, 2) (:func:`speed_bounds`)."""
        return speed_bounds(self.barrier, speed, self.period if self.dynamic else None)


def geometry(sc: Scenario) -> tuple[tuple[Obstacle, ...], Arena | None]:
    """The obstacles and arena of a scenario, as :mod:`vsform.core.safety` objects."""
    obstacles: list[Obstacle] = []
    for ob in sc.obstacles:
        if ob.type == "circle":
            obstacles.append(Circle(np.asarray(ob.centre, dtype=float), float(ob.radius)))
        else:
            obstacles.append(convex_polygon(np.asarray(ob.vertices, dtype=float)))
    arena = None if sc.arena is None else Arena(*map(float, sc.arena.x), *map(float, sc.arena.y))
    return tuple(obstacles), arena


def safety_setup(sc: Scenario, system: System) -> SafetySetup | None:
    """The filter of scenario ``sc`` (None without ``safety``)."""
    s = sc.safety
    if s is None:
        return None
    vmax = s.max_speed if s.max_speed is not None else math.inf
    wmax = s.max_turn_rate if s.max_turn_rate is not None else math.inf
    barrier = Barrier(distance=s.distance, projection=s.projection_distance, gain=s.gain, class_k=s.class_k,
                      clearance=s.clearance_distance, velocity_gain=s.velocity_gain, max_speed=vmax,
                      max_turn_rate=wmax)
    inflation = barrier.point_speed if math.isfinite(barrier.point_speed) else 0.0
    obstacles, arena = geometry(sc)
    radius = s.sensing_radius if s.sensing_radius is not None else math.inf
    period = sc.sample_period if sc.sample_period is not None else (
        s.control_period if s.control_period is not None else sc.output_step / 10.0)
    return SafetySetup(barrier, obstacles, arena, s.mode, radius, s.solver, s.slack_weight, system.law == "dynamic",
                       np.asarray(system.mass, dtype=float), np.asarray(system.inertia, dtype=float), inflation,
                       float(period))


def continuous_as_sampled(sc: Scenario) -> Scenario:
    """A run without ``sample_period`` but with ``safety``, as the sampled-data run it is: the law and the
    filter at every ``safety.control_period`` (default output_step / 10), held in between (the closed
    loop with a QP in it is only piecewise smooth, so it is integrated piecewise, exactly, on the ideal
    plant). The scenario returned states it: ``sample_period`` set, ``control_period`` cleared."""
    assert sc.safety is not None
    period = sc.safety.control_period if sc.safety.control_period is not None else sc.output_step / 10.0
    data = sc.to_dict()
    data["sample_period"] = period
    data["safety"] = {**data["safety"], "control_period": None}
    return Scenario.model_validate(data)


# ---------------------------------------------------------------------------------------- the QP
@dataclass(frozen=True)
class QPOutcome:
    """One programme's answer.

    Attributes
    ----------
    u : the filtered commands
    active : whether they differ from the nominal ones (a solver was called)
    slack : the largest slack of the fallback (0 when the constraints held)
    failed : the solver found no solution and the fallback was used
    """

    u: np.ndarray
    active: bool
    slack: float
    failed: bool


def _finite(b: np.ndarray) -> np.ndarray:
    return np.clip(b, -_BIG, _BIG)


def _qp(p_diag: np.ndarray, q: np.ndarray, g: np.ndarray, h: np.ndarray, lb: np.ndarray, ub: np.ndarray,
        solver: str, initvals: np.ndarray | None) -> np.ndarray | None:
    # qpsolvers is the optional extra [safety]: imported only when a filter runs
    import qpsolvers

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # solvers that ignore initvals say so; the dense-to-sparse note
        try:
            x = qpsolvers.solve_qp(np.diag(p_diag), q, g if g.size else None, h if h.size else None,
                                   lb=_finite(lb), ub=_finite(ub), solver=solver, initvals=initvals)
        except Exception:  # a solver's own failure (e.g. quadprog's "constraints inconsistent") is no answer
            return None
    if x is None or not np.all(np.isfinite(x)):
        return None
    return np.asarray(x, dtype=float)


def solve_filter_qp(u_nom: np.ndarray, weight: np.ndarray, a: np.ndarray, b: np.ndarray, lower: np.ndarray,
                    upper: np.ndarray, solver: str, slack_weight: float,
                    warm: np.ndarray | None = None) -> QPOutcome:
    """The filter's programme: min 1/2 sum w (u - u_nom)^2 s.t. A u >= b, lower <= u <= upper.

    Parameters
    ----------
    u_nom : (n,) the law's commands
    weight : (n,) positive weights
    a, b : (M, n), (M,) the rows ``A u >= b``
    lower, upper : (n,) bounds (+-inf: none)
    solver : a qpsolvers solver name
    slack_weight : weight of the slacks of the fallback programme
    warm : the previous solution, to warm-start the solver

    Returns
    -------
    QPOutcome; u is ``u_nom`` itself when it already satisfies everything.
    """
    if np.all(a @ u_nom >= b) and np.all(u_nom >= lower) and np.all(u_nom <= upper):
        return QPOutcome(u_nom, False, 0.0, False)
    scale = np.maximum(1.0, np.abs(b) + np.abs(a) @ np.abs(u_nom))
    x = _qp(weight, -weight * u_nom, -a, -b, lower, upper, solver, warm)
    if x is not None and np.all(a @ x - b >= -FEASIBILITY_TOL * scale):
        return QPOutcome(x, True, 0.0, False)
    m, n = a.shape
    # fallback: A u + sigma >= b, sigma >= 0, + slack_weight/2 |sigma|^2 (the box on u stays hard)
    a_s = np.hstack([a, np.eye(m)])
    w_s = np.concatenate([weight, np.full(m, slack_weight * float(np.max(weight)))])
    q_s = np.concatenate([-weight * u_nom, np.zeros(m)])
    lb = np.concatenate([lower, np.zeros(m)])
    ub = np.concatenate([upper, np.full(m, np.inf)])
    xs = _qp(w_s, q_s, -a_s, -b, lb, ub, solver, None)
    if xs is None:  # not even the relaxed programme: the nearest point of the box (never raised)
        u = np.clip(u_nom, lower, upper)
        return QPOutcome(u, True, float(np.max(b - a @ u, initial=0.0)), True)
    return QPOutcome(xs[:n], True, float(np.max(xs[n:], initial=0.0)), True)


def filter_commands(setup: SafetySetup, cons: Constraints, u_nom: np.ndarray, robots: np.ndarray,
                    speed: np.ndarray, warm: np.ndarray | None) -> QPOutcome:
    """The programme over the variables (K, 2) of ``robots`` (K,) at velocities ``speed`` (K, 2) (their
    rows' other robots are fixed): ``u_nom`` itself when every row and bound holds there, else
    :func:`solve_filter_qp`."""
    lo, hi = setup.bounds(speed)
    full = np.zeros((setup.mass.size, 2))
    full[robots] = u_nom
    if cons.holds(full) and np.all(u_nom >= lo) and np.all(u_nom <= hi):
        return QPOutcome(u_nom, False, 0.0, False)
    columns = np.full(setup.mass.size, -1)
    columns[robots] = np.arange(robots.size)
    k = robots.size
    out = solve_filter_qp(u_nom.reshape(-1), np.tile(setup.barrier.weights, k), cons.dense(columns, 2 * k), cons.b,
                          lo.reshape(-1), hi.reshape(-1), setup.solver, setup.slack_weight, warm)
    return QPOutcome(out.u.reshape(k, 2), out.active, out.slack, out.failed)


# ------------------------------------------------------------------------------- one robot's filter
def filter_robot(setup: SafetySetup, i: int, own: np.ndarray, own_age: float, others: np.ndarray,
                 other_ids: np.ndarray, other_ages: np.ndarray, u_nom: np.ndarray,
                 warm: np.ndarray | None = None) -> tuple[QPOutcome, int]:
    """Robot i's own programme (decentralised): its commands only, half of each pairwise constraint.

    Parameters
    ----------
    setup : the filter
    i : the robot (0-based; its m, J)
    own : (3,) or (5,) its measured state; own_age: its age [s]
    others : (K, 3|5) the latest states it holds of other robots (ids ``other_ids`` (K,)), ``other_ages``
        (K,) their ages [s]
    u_nom : (2,) its law's body command: (v, omega), or (F, tau) for the dynamic law
    warm : its previous filtered variables

    Returns
    -------
    (outcome, sensed): outcome.u the filtered body command (2,) (same units as ``u_nom``); the number of
    robots it took into account (within ``sensing_radius``).
    """
    b = setup.barrier
    n = setup.mass.size
    state = np.zeros((n, own.size))
    state[i] = own
    state[other_ids] = others
    ages = np.zeros(n)
    ages[i], ages[other_ids] = own_age, other_ages
    motion = Motion.of(state, b.projection, setup.dynamic)
    grow = setup.inflation * (own_age + ages[other_ids])
    near = np.linalg.norm(motion.points[other_ids] - motion.points[i], axis=1) - grow <= setup.sensing_radius
    sensed = np.asarray(other_ids)[near]
    pairs = np.stack([np.full(sensed.size, i), sensed], axis=-1)
    owners = np.zeros(n, dtype=bool)
    owners[i] = True
    me = np.array([i])
    parts = [pair_constraints(motion, b, pairs, "split", b.pair_margin + grow[near], owners),
             static_constraints(motion, b, me, setup.obstacles, setup.arena)]
    scale = np.array([setup.mass[i], setup.inertia[i]]) if setup.dynamic else np.ones(2)
    out = filter_commands(setup, Constraints.stack(parts), (u_nom / scale)[None], me, motion.speed[me], warm)
    if not out.active:
        return QPOutcome(u_nom, False, 0.0, False), int(sensed.size)
    return QPOutcome(out.u[0] * scale, True, out.slack, out.failed), int(sensed.size)


# --------------------------------------------------------------------------------- pose channels
@dataclass(frozen=True)
class PoseChannels:
    """Every robot's broadcast pose through the scenario's channels: link j -> i for every ordered pair.

    ``deliveries.latest[l, k]`` is the send instant of the latest pose robot ``receiver[l]`` holds of
    robot ``sender[l]`` at instant k (-1: none); ``index[i, j]`` the link j -> i.
    """

    deliveries: Deliveries
    index: np.ndarray

    @classmethod
    def of(cls, sc: Scenario, n: int, control_t: np.ndarray) -> PoseChannels:
        pr = all_pairs(n)
        pairs = np.vstack([pr, pr[:, ::-1]])  # (sender, receiver)
        links = Links(pairs[:, 0].copy(), pairs[:, 1].copy())
        index = np.full((n, n), -1, dtype=np.int64)
        index[pairs[:, 1], pairs[:, 0]] = np.arange(pairs.shape[0])
        return cls(deliver(sc, links, control_t, sc.seed), index)


# ------------------------------------------------------------------------------------ the stage
class SafetyFilter:
    """The safety filter as a :class:`~vsform.sim.timeline.Stage`: the law's body commands in, the
    filtered ones out (see the module docstring). Its :meth:`report` goes to ``Result.info['safety']``.

    Parameters
    ----------
    setup : the filter (:func:`safety_setup`)
    n : number of robots
    control_t : (n_c,) the control instants [s]
    poses : with ``network``, the pose channels (decentralized mode); None: the camera's frames
    share : centralized mode's pairwise constraints: ``joint`` (one row on both robots; the default) or
        ``split`` (the decentralised halves, for comparing the two modes)
    """

    def __init__(self, setup: SafetySetup, n: int, control_t: np.ndarray, poses: PoseChannels | None = None,
                 share: Share = "joint") -> None:
        self.setup, self.n, self.control_t, self.poses, self.share = setup, n, control_t, poses, share
        n_c = control_t.size
        self.active = np.zeros((n_c, n), dtype=bool)
        self.change = np.zeros((n_c, n))
        self.ratio = np.ones((n_c, n))
        self.slack = np.zeros(n_c)
        self.failed = np.zeros(n_c, dtype=bool)
        self.ran = np.zeros(n_c, dtype=bool)
        self.sensed = np.zeros((n_c, n), dtype=np.int64)
        self._warm: list[np.ndarray | None] = [None] * (n + 1)
        self._pairs, self._robots = all_pairs(n), np.arange(n)
        self._sent: np.ndarray | None = None
        self._sent_taken = np.zeros((n_c, n))
        self._sent_seen = np.zeros((n_c, n), dtype=bool)

    def _scale(self) -> np.ndarray:
        s = self.setup
        return np.stack([s.mass, s.inertia], axis=-1) if s.dynamic else np.ones((self.n, 2))

    def __call__(self, sensed: Sensed, commands: Commands) -> Commands:
        k = sensed.k
        if self.poses is not None:
            if self._sent is None:
                self._sent = np.zeros((self.control_t.size, *sensed.measured.shape))
            self._sent[k], self._sent_taken[k], self._sent_seen[k] = sensed.measured, sensed.taken, sensed.seen
        if not sensed.located:
            return commands  # at rest until every robot has been seen (the law stage's rule)
        self.ran[k] = True
        nominal = commands.body
        out = self._central(sensed, nominal) if self.setup.mode == "centralized" else self._decentral(sensed, nominal)
        if out is nominal:
            return commands
        scale = self._scale()
        w = self.setup.barrier.weights
        diff = (out - nominal) / scale
        self.change[k] = np.sqrt(np.sum(w * diff * diff, axis=1))
        if not self.setup.dynamic:  # how much of the projected point's nominal speed is left
            nom = np.sqrt(np.sum(w * nominal ** 2, axis=1))
            self.ratio[k] = np.where(nom > 0, np.sqrt(np.sum(w * out ** 2, axis=1)) / np.where(nom > 0, nom, 1), 1)
        return Commands(out, commands.wheels, commands.issued, commands.saturated, commands.delivered)

    def _central(self, sensed: Sensed, nominal: np.ndarray) -> np.ndarray:
        s, k, n = self.setup, sensed.k, self.n
        b = s.barrier
        motion = Motion.of(sensed.measured, b.projection, s.dynamic)
        age = sensed.t - sensed.taken
        pairs = self._pairs
        margin = b.pair_margin + s.inflation * (age[pairs[:, 0]] + age[pairs[:, 1]]) if s.inflation else None
        parts = [pair_constraints(motion, b, pairs, self.share, margin),
                 static_constraints(motion, b, self._robots, s.obstacles, s.arena)]
        scale = self._scale()
        out = filter_commands(s, Constraints.stack(parts), nominal / scale, self._robots, motion.speed, self._warm[n])
        self.sensed[k] = n - 1
        if not out.active:
            return nominal
        self._warm[n] = out.u.reshape(-1)
        u = out.u * scale
        self.active[k] = np.any(u != nominal, axis=1)
        self.slack[k], self.failed[k] = out.slack, out.failed
        return u

    def _decentral(self, sensed: Sensed, nominal: np.ndarray) -> np.ndarray:
        s, k, n = self.setup, sensed.k, self.n
        out = nominal
        for i in range(n):
            others = np.array([j for j in range(n) if j != i])
            if self.poses is None:
                states, ages = sensed.measured[others], sensed.t - sensed.taken[others]
            else:
                src = self.poses.deliveries.latest[self.poses.index[i, others], k]
                assert self._sent is not None
                have = src >= 0
                have[have] = self._sent_seen[src[have], others[have]]  # a robot never seen sent no pose
                others, src = others[have], src[have]
                states = self._sent[src, others]
                ages = sensed.t - self._sent_taken[src, others]
            res, count = filter_robot(s, i, sensed.measured[i], float(sensed.t - sensed.taken[i]), states, others,
                                      ages, nominal[i], self._warm[i])
            self.sensed[k, i] = count
            if not res.active:
                continue
            if out is nominal:
                out = nominal.copy()
            scale = np.array([s.mass[i], s.inertia[i]]) if s.dynamic else np.ones(2)
            self._warm[i] = res.u / scale
            out[i] = res.u
            self.active[k, i] = bool(np.any(res.u != nominal[i]))
            self.slack[k] = max(self.slack[k], res.slack)
            self.failed[k] |= res.failed
        return out

    def report(self) -> dict[str, object]:
        """What the filter did (``Result.info['safety']``): the share of control instants at which it
        changed a command, by how much (the change of the projected point's velocity (kinematic) or
        acceleration (dynamic), in the QP's metric), the fallback's use, the intervals of activity, the
        robots it still held back at the end (``held_robots``: changed at half the instants of the last
        tenth of the run or more -- a robot that has not reached its place and is held is deadlocked or
        blocked) and of those the ones it held almost still (``stalled_robots``: the projected point's
        speed cut below a tenth of the law's at every one of those instants; kinematic law), and every
        ``stall`` of the run: a robot so held for ``STALL_S`` seconds or more (a deadlock, resolved or not;
        at most ``MAX_STALLS`` listed)."""
        ran = self.ran
        n_ran = int(ran.sum())
        any_active = np.asarray(self.active.any(axis=1), dtype=bool)
        changes = self.change[self.active]
        tail = max(1, n_ran // 10)  # the last tenth of the instants the filter ran
        last = np.flatnonzero(ran)[-tail:] if n_ran else np.zeros(0, dtype=int)
        held = [int(i) + 1 for i in range(self.n) if last.size and self.active[last, i].mean() >= 0.5]
        stalled = [i for i in held if np.all(self.ratio[last, i - 1] < 0.1)]
        still = self.ran[:, None] & self.active & (self.ratio < 0.1)
        stalls = [{"robot": i + 1, "from_s": a, "to_s": b}
                  for i in range(self.n) for a, b in _intervals(self.control_t, still[:, i])
                  if b - a >= STALL_S][:MAX_STALLS]
        return {
            "mode": self.setup.mode, "solver": self.setup.solver, "instants": n_ran,
            "active_instants": int(any_active.sum()),
            "active_share": float(any_active.sum() / n_ran) if n_ran else 0.0,
            "active_robot_share": float(self.active.sum() / (n_ran * self.n)) if n_ran else 0.0,
            "mean_change": float(changes.mean()) if changes.size else 0.0,
            "max_change": float(changes.max()) if changes.size else 0.0,
            "change_unit": "m/s^2" if self.setup.dynamic else "m/s",
            "slack_instants": int(self.failed.sum()), "max_slack": float(self.slack.max(initial=0.0)),
            "mean_sensed": float(self.sensed[ran].mean()) if n_ran else 0.0,
            "active_intervals": _intervals(self.control_t, any_active),
            "held_robots": held, "stalled_robots": stalled, "stalls": stalls,
        }


def _intervals(t: np.ndarray, flag: np.ndarray) -> list[list[float]]:
    """[[start, end], ...] of the runs of True in ``flag`` on the instants ``t`` (end: the next instant)."""
    if not flag.any():
        return []
    f = np.concatenate([[False], flag, [False]]).astype(np.int8)
    starts, ends = np.flatnonzero(np.diff(f) == 1), np.flatnonzero(np.diff(f) == -1)
    nxt = np.append(t, t[-1])
    return [[float(t[a]), float(nxt[b])] for a, b in zip(starts, ends, strict=True)]


def safety_filter(sc: Scenario, system: System, control_t: np.ndarray) -> SafetyFilter | None:
    """The scenario's filter stage on the control instants ``control_t`` (None without ``safety``)."""
    setup = safety_setup(sc, system)
    if setup is None:
        return None
    poses = PoseChannels.of(sc, system.n_robots, control_t) if (
        sc.network is not None and setup.mode == "decentralized") else None
    return SafetyFilter(setup, system.n_robots, control_t, poses)


def safety_summary(result: Result) -> dict[str, object] | None:
    """The safety part of a run's ``summary.json`` (None for a scenario without ``safety``, ``obstacles``
    or ``arena``): :func:`vsform.core.safety.safety_metrics` on the output samples, and what the filter did
    (``Result.info['safety']``: the share of control instants at which it changed a command and by how much).

    Distances are measured at the output samples (``output_step``): a closer pass between two samples is
    not seen; the filter's own counts are per control instant.
    """
    raw = result.scenario
    if not (raw.get("safety") or raw.get("obstacles") or raw.get("arena")):
        return None  # before validating: every other run's summary stays as it was, and costs nothing
    sc = Scenario.model_validate(raw)
    obstacles, arena = geometry(sc)
    s = sc.safety
    mt = safety_metrics(result.t, result.pose, obstacles, arena, s.distance if s is not None else None,
                        s.clearance_distance if s is not None else None)
    out: dict[str, object] = {
        "distance_m": s.distance if s is not None else None,
        "clearance_m": s.clearance_distance if s is not None else None,
        "min_robot_distance_m": mt.min_distance, "min_robot_distance_time_s": mt.min_distance_time,
        "min_robot_distance_pair": list(mt.min_distance_pair),
        "min_obstacle_distance_m": mt.min_obstacle_distance, "min_wall_distance_m": mt.min_wall_distance,
        "violation_samples": mt.violation_samples, "violations": mt.violations,
    }
    f = result.info.get("safety")
    if isinstance(f, dict):
        out["filter"] = {k: v for k, v in f.items() if k != "active_intervals"}
    return out
