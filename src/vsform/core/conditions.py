"""The conditions of Theorems 3.1 (kinematic law (16)) and 3.2 (dynamic law (36)), checked with numbers.

:func:`check_system` returns a :class:`CheckReport`: every condition, whether it holds, and the numbers
behind the verdict (gains and their signs, symmetry, the smallest eigenvalues of C^x, I + C^y, C^theta,
the range of the desired speeds v_di over the run, the bounds on p_i, dp_i/dt (Theorems 3.1, 3.2) and on
omega_di and its rate (Definition 2.2: bounded, Lipschitz), a persistence-of-excitation estimate of
col(omega_di) (Definition 2.2) and, for information, whether the graph is connected).

Every number is computed so that it neither underflows nor overflows with the number of robots N, in
time and memory that grow linearly with N (issue 18):

* Definition 2.2 is read as a product over the robots, prod_i |omega_di(s)| >= mu, a number of the
  order of |omega_d|^N. It is evaluated as its logarithm, log mu = sum_i log |omega_di|, and judged by
  its scale-free equivalent, the geometric mean mu^(1/N) = exp(log mu / N) [rad/s]: a formation whose
  robots all see the same omega_d(t) gets the same verdict for every N.
* The matrices (18)-(20) are diag(c) plus a weighted Laplacian L of the graph. Their smallest
  eigenvalue is bracketed by bounds of O(N + E) cost, the lower one certified (a Laplacian with
  nonnegative weights is positive semidefinite, so lambda_min(diag(c) + L) >= min_i c_i); the exact
  value comes from a sparse shift-invert Lanczos solve when asked, when N is small, or when the bounds
  do not decide the sign. No dense N x N matrix is ever formed.
* The desired motion is sampled over the run in blocks of at most :data:`SAMPLE_BLOCK` robot-samples,
  reduced as it goes (extrema, and the log product per sample for Definition 2.2): memory O(N + n_t),
  not O(N n_t).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sps
import scipy.sparse.linalg as spla
from scipy.ndimage import maximum_filter1d
from scipy.sparse.csgraph import connected_components

from vsform.core import arith
from vsform.core.closed_loop import System
from vsform.core.formation import Formation
from vsform.core.graph import Graph
from vsform.errors import SimulationError
from vsform.io import plain_data

PE_GEOMETRIC_MEAN_MIN = 1e-8
"""PE is judged to hold when mu**(1/N) (a geometric mean of |omega_di|) exceeds this [rad/s]."""

EXACT_EIGENVALUE_MAX_N = 2000
"""Up to this many robots the smallest eigenvalues of (18)-(20) are computed exactly by default."""

SAMPLE_BLOCK = 1 << 15
"""Robot-samples (time samples x robots) of the desired motion evaluated at once: bounds the memory
(each temporary is 256 KiB, so the blocks stay in cache: 2^15 to 2^16 measured fastest, 2^18 1.4 x slower)."""

DECAY_DENSE_MAX_N = 500
"""Up to this many robots the decay estimate uses the full correlations <omega_di omega_dj> over the run
(dense N x N, O(N^2 n_t + N^3)); beyond, the robots' turn rates are taken as in phase (sparse, O(N + E))."""

_PE_FRACTION = 0.9  # the estimate of T is the shortest window whose mu reaches this fraction of the best


@dataclass(frozen=True)
class Condition:
    """One condition of a theorem: its name, verdict, a sentence, and its numbers."""

    name: str
    holds: bool
    detail: str
    values: dict[str, Any] = field(default_factory=dict)
    informational: bool = False


@dataclass(frozen=True)
class CheckReport:
    """The conditions of Theorem 3.1 or 3.2 for one scenario."""

    theorem: str
    law: str
    conditions: tuple[Condition, ...]
    not_applicable: str = ""
    """Why the theorem says nothing about this closed loop (a law or plant that is not the paper's), or ''.
    The conditions are still evaluated (those on v_d, omega_d describe the reference whatever the law),
    but none is a verdict: :attr:`ok` is True and nothing is 'violated'."""

    @property
    def applies(self) -> bool:
        return not self.not_applicable

    @property
    def ok(self) -> bool:
        """True when every (non-informational) condition holds, or when the theorem does not apply."""
        return not self.violated

    @property
    def violated(self) -> list[Condition]:
        if self.not_applicable:
            return []
        return [c for c in self.conditions if not c.holds and not c.informational]

    def to_dict(self) -> dict[str, Any]:
        out = {"theorem": self.theorem, "law": self.law, "ok": self.ok,
               "conditions": [plain_data(asdict(c)) for c in self.conditions]}
        if self.not_applicable:
            out["applicable"] = False
            out["not_applicable"] = self.not_applicable
        return out

    def text(self) -> str:
        if self.not_applicable:
            head = f"Theorem {self.theorem} ({self.law} law): not applicable to {self.not_applicable}"
        else:
            head = f"Theorem {self.theorem} ({self.law} law): " + (
                "all conditions hold" if self.ok else f"{len(self.violated)} condition(s) violated")
        lines = [head]
        for c in self.conditions:
            mark = "info" if c.informational else ("n/a" if self.not_applicable else "holds" if c.holds
                                                   else "VIOLATED")
            lines.append(f"  [{mark:>8}] {c.name}: {c.detail}")
        return "\n".join(lines)


def exp_text(log_x: float, digits: int = 4) -> str:
    """``f"{exp(log_x):.{digits}g}"`` without underflow or overflow: 1.805e-77 as ever, and 3.2e-76543 too."""
    if not math.isfinite(log_x):
        return "0" if log_x < 0 else ("inf" if log_x > 0 else "nan")
    if -700.0 < log_x < 700.0:
        return f"{math.exp(log_x):.{digits}g}"
    log10 = log_x / math.log(10.0)
    e = math.floor(log10)
    m = float(f"{10.0 ** (log10 - e):.{digits}g}")
    if m >= 10.0:
        m, e = m / 10.0, e + 1
    return f"{m:.{digits}g}e{e:+03d}"


# ----------------------------------------------------------------------------------------------------
# Eigenvalues of the matrices (18)-(20)
# ----------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class EigenvalueBounds:
    """A bracket of lambda_min(diag(c) + L) for a weighted graph Laplacian L.

    Attributes
    ----------
    lower : certified: lambda_min >= lower (see :func:`eigenvalue_bounds`)
    upper : lambda_min <= upper (Rayleigh quotients of the all-ones vector and of each unit vector)
    nonnegative_weights : every edge weight >= 0 (then ``lower`` = min_i c_i)
    """

    lower: float
    upper: float
    nonnegative_weights: bool

    @property
    def tight(self) -> bool:
        """Lower and upper bound agree to rounding: the lower bound is the eigenvalue."""
        return bool(self.upper - self.lower <= 8.0 * np.finfo(float).eps * max(1.0, abs(self.lower), abs(self.upper)))


def eigenvalue_bounds(c: np.ndarray, edges: np.ndarray, weights: np.ndarray) -> EigenvalueBounds:
    """Bounds on the smallest eigenvalue of C = diag(c) + L, the structure of Eqs. (18)-(20), in O(N + E).

    Parameters
    ----------
    c : (N,) the diagonal part (the gains c^kind_i; 1 + c^y_i for I + C^y)
    edges : (E, 2) 0-based undirected edges
    weights : (E,) the coupling gains ct^kind_ij on them

    Notes
    -----
    L = sum over edges {i, j} of w_ij (e_i - e_j)(e_i - e_j)^T, so x^T L x = sum w_ij (x_i - x_j)^2.
    With every w_ij >= 0 the Laplacian is positive semidefinite and, by Weyl's inequality (or directly,
    x^T C x >= min_i c_i |x|^2), lambda_min(C) >= min_i c_i: certified, whatever N. With negative weights
    this is Gershgorin's bound, lambda_min(C) >= min_i (C_ii - sum_{j != i} |C_ij|) = min_i (c_i -
    2 sum_{j: w_ij < 0} |w_ij|), which equals min_i c_i when no weight is negative. Upper bound: the
    Rayleigh quotient of the all-ones vector, mean(c) (L 1 = 0), and of each unit vector, C_ii = c_i +
    sum_j w_ij. When the two meet (equal gains, or an isolated robot with the smallest gain) the lower
    bound is the eigenvalue.
    """
    c = np.asarray(c, dtype=float)
    n = c.size
    w = np.asarray(weights, dtype=float)
    e = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    neg = w < 0
    nonneg = not bool(neg.any())
    if nonneg:
        lower = float(c.min())
    else:
        pen = 2.0 * (np.bincount(e[neg, 0], -w[neg], n) + np.bincount(e[neg, 1], -w[neg], n))
        lower = float((c - pen).min())
    degree = np.bincount(e[:, 0], w, n) + np.bincount(e[:, 1], w, n)
    upper = min(float(c.mean()), float((c + degree).min()))
    return EigenvalueBounds(lower, max(lower, upper), nonneg)


def smallest_eigenvalue(C: sps.spmatrix, bounds: EigenvalueBounds) -> float:
    """lambda_min of a sparse symmetric C inside ``bounds``, by shift-invert Lanczos (ARPACK ``eigsh``).

    The shift sigma = lower - (upper - lower) lies below the spectrum (``lower`` is certified), so the
    eigenvalue nearest it is the smallest one; the sparse LU of C - sigma I costs what the graph's fill
    costs (a ring: O(N)). Tolerance: machine precision. Tight bounds need no solve (see
    :meth:`EigenvalueBounds.tight`). Cost: milliseconds for N <= 10^3; for N = 10^5 on a ring with
    unequal gains, a few seconds (the lowest eigenvalues are then close together).
    """
    n = C.shape[0]
    if bounds.tight:
        return bounds.lower
    if n == 1:
        return float(C.diagonal()[0])
    sigma = bounds.lower - (bounds.upper - bounds.lower)
    lam = spla.eigsh(sps.csc_matrix(C, dtype=float), k=1, sigma=sigma, which="LM", tol=0.0,
                     return_eigenvectors=False)
    return float(lam[0])


def gershgorin_bounds(C: sps.spmatrix) -> EigenvalueBounds:
    """Bounds on lambda_min of any sparse symmetric C: Gershgorin's discs below, Rayleigh quotients above."""
    C = sps.csr_matrix(C, dtype=float)
    d = C.diagonal()
    radius = np.asarray(abs(C).sum(axis=1)).ravel() - np.abs(d)
    lower = float((d - radius).min())
    upper = min(float(d.min()), float(C.sum()) / C.shape[0])
    return EigenvalueBounds(lower, max(lower, upper), False)


def _bounds(C: sps.spmatrix, c: np.ndarray, graph: Graph, kind: str) -> EigenvalueBounds:
    """:func:`eigenvalue_bounds` of C = diag(c) + L(ct^kind), once C is seen to be that matrix (to
    rounding); else :func:`gershgorin_bounds` of C's own entries."""
    rest = sps.csr_matrix(C - sps.diags(c) - graph.laplacian(kind))
    if rest.nnz and float(abs(rest).max()) > 1e-12 * max(1.0, float(abs(C).max())):
        return gershgorin_bounds(C)
    return eigenvalue_bounds(c, graph.edges, getattr(graph, f"ct_{kind}"))


def _definiteness(label: str, C: sps.spmatrix, c: np.ndarray, graph: Graph, kind: str, exact: bool | None) -> Condition:
    """The condition "label positive definite" of C = diag(c) + L(ct^kind), from bounds or the exact value."""
    b = _bounds(C, c, graph, kind)
    decided = b.lower > 0.0 or b.upper <= 0.0
    want = exact if exact is not None else C.shape[0] <= EXACT_EIGENVALUE_MAX_N
    values: dict[str, Any] = {"lower_bound": b.lower, "upper_bound": b.upper}
    failure = ""
    if want or not decided or b.tight:
        try:
            lam = smallest_eigenvalue(C, b)
        except spla.ArpackError as exc:  # ArpackNoConvergence included
            failure = f"; the sparse eigensolver did not converge ({type(exc).__name__})"
        else:
            values = {"min_eigenvalue": lam, **values, "exact": True}
            return Condition(f"{label} positive definite", lam > 0, f"smallest eigenvalue {lam:.6g}", values)
    why = ("a Laplacian with nonnegative weights is positive semidefinite, so lambda_min >= min c_i"
           if b.nonnegative_weights else "Gershgorin")
    return Condition(
        f"{label} positive definite", b.lower > 0.0,
        f"smallest eigenvalue in [{b.lower:.6g}, {b.upper:.6g}] (lower bound certified: {why}"
        + (failure or "; the exact value on request") + ")" + ("" if decided else ": undecided, taken as violated"),
        {"min_eigenvalue": None, **values, "exact": False},
    )


# ----------------------------------------------------------------------------------------------------
# Persistence of excitation, Definition 2.2
# ----------------------------------------------------------------------------------------------------


def log_product(omega_d: np.ndarray) -> np.ndarray:
    """sum_i log |omega_di| per sample of (n_t, N) ``omega_d``: log prod_i |omega_di|, -inf where one is 0."""
    with np.errstate(divide="ignore"):
        return np.log(np.abs(np.asarray(omega_d, dtype=float))).sum(axis=-1)


def excitation_level(t: np.ndarray, log_prod: np.ndarray, *, to_end: bool = True) -> tuple[float, float]:
    """Estimate (T, log mu) of Definition 2.2 from ``log_prod`` (n_t,) = log prod_i |omega_di(t_k)|.

    The windows of :func:`persistence_of_excitation`, on the logarithm (exp is increasing, so maxima and
    minima over windows commute with it): log mu(T) = min over the windows of the maximum of log_prod
    over the window. Returns the shortest T of the ladder whose mu(T) reaches 90 % of the best mu, i.e.
    log mu(T) >= log mu_best + log 0.9, with its log mu (-inf where mu = 0). No product is formed, so
    nothing underflows however many robots there are.
    """
    log_prod = np.asarray(log_prod, dtype=float)
    span = t[-1] - t[0]
    dt = float(np.median(np.diff(t))) if t.size > 1 else 1.0
    candidates = []
    for T in np.geomspace(max(dt, span / 1000), max(dt, span / 2), 24):
        w = max(1, int(round(T / dt)))
        if w >= log_prod.size:
            break
        # running maximum over the forward window of samples k .. k + w, cut at the last sample
        # (the padding beyond it, -inf, changes no maximum)
        fwd = maximum_filter1d(log_prod, size=w + 1, origin=-((w + 1) // 2), mode="constant", cval=-np.inf)
        candidates.append((float(T), float((fwd if to_end else fwd[: log_prod.size - w]).min())))
    if not candidates:
        return (float("nan"), -math.inf)
    top = max(level for _, level in candidates)
    for T, level in candidates:
        if level >= top + math.log(_PE_FRACTION):
            return (T, level)
    return (float("nan"), -math.inf)


def persistence_of_excitation(t: np.ndarray, omega_d: np.ndarray, *, to_end: bool = True) -> tuple[float, float]:
    """Estimate (T, mu) of Definition 2.2 for col(omega_d1, ..., omega_dN) sampled on ``t``.

    Definition 2.2 asks, for every time t, an s within T of t with prod_i |omega_di(s)| >= mu. On the run
    [t0, t_end] every window [t, t + T] with t0 <= t <= t_end is checked on the part of it the run covers,
    [t, min(t + T, t_end)]: the windows that start in the last T seconds are not dropped, for the end of
    the run is what it says about t -> infinity, where the theorems' claim lies. So mu(T) <= prod_i
    |omega_di(t_end)|: a desired turn rate that vanishes over the last part of the run gives mu = 0
    whatever T. ``to_end=False`` checks only the windows that lie wholly inside the run (an estimate of
    the excitation inside it, blind to how the run ends).

    For each window length T from a ladder (up to half the run), mu(T) = min over those windows of the
    maximum of prod_i |omega_di(s)| over the window. Returns the shortest T whose mu(T) reaches 90 % of
    the best mu over the ladder, with its mu. Computed in log space (:func:`excitation_level`): mu is a
    float and is 0.0 where it is below the smallest one (e.g. 0.17^N for N > 420); for the verdict use
    :func:`excitation_level`'s log mu, or its N-th root, the geometric mean.
    """
    T, level = excitation_level(t, log_product(omega_d), to_end=to_end)
    return T, math.exp(level)


# ----------------------------------------------------------------------------------------------------
# The desired motion over the run, reduced block by block
# ----------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _DesiredNumbers:
    """What the checks need of the desired motion over the run: extrema and the log product per sample."""

    v_min: float
    v_argmin: tuple[int, int]  # (time sample, robot) of the smallest v_di, the first in (k, i) order
    v_max: float
    max_place: float  # max_i,t |p_i(t)| [m]
    max_place_rate: float  # max_i,t |dp_i/dt| [m/s]
    max_omega: float  # max_i,t |omega_di| [rad/s]
    max_domega: float  # max_i,t |d omega_di/dt| [rad/s^2]
    log_prod: np.ndarray  # (n_t,) sum_i log |omega_di(t_k)|
    mean_sq_omega: np.ndarray  # (N,) the mean over the samples of omega_di^2 [rad^2/s^2]
    omega_gram: np.ndarray | None  # (N, N) the mean of omega_di omega_dj, for N <= DECAY_DENSE_MAX_N, else None


def _blocks(n_t: int, n: int, size: int = SAMPLE_BLOCK) -> Iterator[tuple[slice, list[slice]]]:
    """(time slice, robot slices) covering n_t x n in blocks of at most ``size`` robot-samples."""
    per_row = min(n, size)
    rows = max(1, size // n)
    robots = [slice(i, min(i + per_row, n)) for i in range(0, n, per_row)]
    for k in range(0, n_t, rows):
        yield slice(k, min(k + rows, n_t)), robots


def _desired_numbers(formation: Formation, t: np.ndarray, progress: Callable[[int, int], None] | None = None,
                     block: int = SAMPLE_BLOCK) -> _DesiredNumbers:
    """v_di, omega_di, d omega_di/dt of Eq. (13) and the places p_i, dp_i/dt on ``t``, reduced as they come.

    The arithmetic is :meth:`Formation.desired`'s (:mod:`vsform.core.arith`: Eq. (12) differentiated
    exactly, then (13)), without the desired heading theta_di, which no condition needs (continuing it
    in time needs a table of every robot over the run). The virtual centre is sampled at the last time
    first, so that its tables are extended once, as for one call over the whole run. A constant shape
    enters as its places and exact zeros for their rates (the same numbers, less work).

    Raises
    ------
    SimulationError
        Where the desired motion is not finite or a desired speed v_di falls below the formation's
        ``min_speed`` (Eq. (13) is singular): names the first such time and robot.
    """
    n, n_t = formation.n_robots, t.size
    formation.reference.sample(t[-1:])
    constant = formation.shape.is_constant
    if constant:
        p0 = np.array(formation.shape(t[:1])[0, 0])  # (N, 2)
        m_p, m_dp = float(np.sqrt(p0[:, 0] * p0[:, 0] + p0[:, 1] * p0[:, 1]).max()), 0.0
    else:
        m_p = m_dp = 0.0
    v_min, v_arg, v_max = math.inf, (0, 0), -math.inf
    m_w = m_dw = 0.0
    log_prod = np.zeros(n_t)
    sq = np.zeros(n)
    gram = np.zeros((n, n)) if n <= DECAY_DENSE_MAX_N else None
    for ts, robots in _blocks(n_t, n, block):
        tk = t[ts]
        ref = formation.reference.sample(tk)
        p = None if constant else formation.shape(tk)
        th, r = ref.theta, ref.pos
        c0, s0 = np.cos(th[0])[:, None], np.sin(th[0])[:, None]
        for rs in robots:
            if p is None:
                places: tuple = (p0[rs, 0], p0[rs, 1], *(0.0,) * 6)
            else:
                places = tuple(p[k, :, rs, a] for k in range(4) for a in (0, 1))
                m_p = max(m_p, float(np.sqrt(p[0, :, rs, 0] ** 2 + p[0, :, rs, 1] ** 2).max()))
                m_dp = max(m_dp, float(np.sqrt(p[1, :, rs, 0] ** 2 + p[1, :, rs, 1] ** 2).max()))
            # the VC's body-frame velocity (ux, uy) enters only the heading vector, which is not needed: 0
            args: list[Any] = [*(r[k, :, a, None] for k in range(4) for a in (0, 1)),
                               *(th[k][:, None] for k in (1, 2, 3)), c0, s0, 0.0, 0.0, *places, True]
            x_d, y_d, dx, dy, ddx, ddy, dddx, dddy, _, _ = arith.desired_motion(*args)
            shape = (tk.size, rs.stop - rs.start)
            if not np.isfinite(x_d + y_d + dx + dy + ddx + ddy).all():  # one pass; the culprit below
                finite = np.broadcast_to(np.isfinite(x_d) & np.isfinite(y_d) & np.isfinite(dx) & np.isfinite(dy)
                                         & np.isfinite(ddx) & np.isfinite(ddy), shape)
                if not finite.all():
                    k, i = np.argwhere(~finite)[0]
                    robot = rs.start + int(i) + 1
                    raise SimulationError(
                        f"the desired motion (12) of robot {robot} is not finite at t = {tk[k]:g} s: the virtual "
                        f"centre's motion ({formation.reference.describe()}) or the place p_{robot}(t) blows up there",
                        time=float(tk[k]), robot=robot)
            with np.errstate(divide="ignore", invalid="ignore"):  # where v_di = 0: reported just below
                v, omega, _, domega = (np.broadcast_to(a, shape) for a in
                                       arith.desired_velocity(dx, dy, ddx, ddy, dddx, dddy, True))
            slow = ~(v >= formation.min_speed)
            if slow.any():
                k, i = np.argwhere(slow)[0]
                robot = rs.start + int(i) + 1
                what = "not finite" if not np.isfinite(v[k, i]) else f"{v[k, i]:.3g} m/s"
                raise SimulationError(
                    f"the desired speed v_d of robot {robot} is {what} at t = {tk[k]:g} s: "
                    "Eq. (13) is singular there (the theorems assume v_d != 0)", time=float(tk[k]), robot=robot)
            k, i = np.unravel_index(np.argmin(v), v.shape)
            key = (float(v[k, i]), ts.start + int(k), rs.start + int(i))
            if key < (v_min, *v_arg):
                v_min, v_arg = key[0], key[1:]
            v_max = max(v_max, float(v.max()))
            m_w = max(m_w, float(np.abs(omega).max()))
            m_dw = max(m_dw, float(np.abs(domega).max()))
            log_prod[ts] += log_product(omega)
            sq[rs] += np.einsum("ki,ki->i", omega, omega)
            if gram is not None:
                if rs.start == 0 and rs.stop == n:
                    gram += omega.T @ omega
                else:  # the robots split over slices (a block smaller than N): no cross terms here
                    gram = None
        if progress is not None:
            progress(ts.stop, n_t)
    scale = 1.0 / max(n_t, 1)
    return _DesiredNumbers(v_min, v_arg, v_max, m_p, m_dp, m_w, m_dw, log_prod, sq * scale,
                           None if gram is None else gram * scale)


# ----------------------------------------------------------------------------------------------------
# What to expect: the slowest error decay rate, an estimate (issue 12)
# ----------------------------------------------------------------------------------------------------

DECAY_NAME = "expected decay rate (estimate)"
"""The name of the informational condition that says how fast the errors are expected to decay."""

_PENCIL_TOL = 1e-4  # ARPACK's residual tolerance for the in-phase pencil: its eigenvalue to about 1e-5 (an
# estimate, 3 digits shown); 1e-6 costs 15 x more on a ring of 2000 robots, whose lowest eigenvalues cluster
_SLOW_MODEL_FRACTION = 0.25  # the slow model is trusted while its rate is below this fraction of lambda_min(C^x)


def slow_position_rate(K: sps.spmatrix, B: sps.spmatrix, mean_sq_omega: np.ndarray, gram: np.ndarray | None,
                       b_lower: float, exact: bool) -> tuple[float, float, str]:
    """Decay rate of the position errors' slow mode in the averaged slow model of the linear loop (22).

    With Theta_e = 0 the closed loop (17) is the linear time-varying system (22), X' = -K X + Omega_d B Y,
    Y' = -Omega_d X, with K = C^x and B = I + C^y (the dynamic law (38): K = C^x + C^vv^-1 C^vx, see
    :func:`expected_decay`). Where the position errors decay slowly next to K, X follows its
    quasi-steady value K^-1 Omega_d B Y (singular perturbation: Khalil, *Nonlinear Systems*, 3rd ed., 2002,
    Ch. 11) and Y' = -Omega_d K^-1 Omega_d B Y; averaged over the run (ibid., Ch. 10),
    Y' = -(G o K^-1) B Y with G_ij = <omega_di omega_dj> (``o``: the entrywise product). Its slowest rate is
    lambda_min(L^T (G o K^-1) L), B = L L^T (the same spectrum, made symmetric).

    Parameters
    ----------
    K, B : the (N, N) sparse matrices above, symmetric positive definite
    mean_sq_omega : (N,) <omega_di^2> over the run [rad^2/s^2]
    gram : (N, N) <omega_di omega_dj>, or None: the turn rates are then taken as in phase, G = r r^T with
        r_i = sqrt(<omega_di^2>), and the rate is lambda_min of the sparse pencil (R B R, K), R = diag(r)
    b_lower : a certified lower bound on lambda_min(B)
    exact : with ``gram`` None, solve the pencil (dense up to :data:`DECAY_DENSE_MAX_N` robots, else sparse
        shift-invert Lanczos, to about 1e-5 relative); else bound it in O(N + E)

    Returns
    -------
    (lower, upper, method) : the rate [1/s], lower == upper when computed; ``method`` is "correlation"
        (the full G), "in phase" (G = r r^T, solved) or "in phase, bounds" (G = r r^T, bracketed:
        lambda_min(R B R) / lambda_max(K) below, Rayleigh quotients of the all-ones and unit vectors above)
    """
    n = K.shape[0]
    if gram is not None:
        Kd = K.toarray()
        k_inv = sla.cho_solve(sla.cho_factor(Kd), np.eye(n))
        L = np.linalg.cholesky(B.toarray())
        M = L.T @ (gram * k_inv) @ L
        lam = float(np.linalg.eigvalsh(0.5 * (M + M.T))[0])
        return lam, lam, "correlation"
    r = np.sqrt(np.asarray(mean_sq_omega, dtype=float))
    R = sps.diags(r)
    A = sps.csc_matrix(R @ B @ R)
    K = sps.csc_matrix(K, dtype=float)
    kd = K.diagonal()
    k_max = float((kd + np.asarray(abs(K).sum(axis=1)).ravel() - np.abs(kd)).max())  # Gershgorin, above
    lower = max(0.0, float(r.min()) ** 2 * b_lower / k_max)
    upper = min(float(r @ (B @ r)) / float(K.sum()), float((r * r * B.diagonal() / kd).min()))
    upper = max(lower, upper)
    if exact:
        if n <= DECAY_DENSE_MAX_N:
            lam = float(sla.eigh(A.toarray(), K.toarray(), eigvals_only=True, subset_by_index=[0, 0])[0])
            return lam, lam, "in phase"
        try:
            sigma = lower - (upper - lower) - 1e-12 * max(1.0, upper)
            lam = float(spla.eigsh(A, k=1, M=K, sigma=sigma, which="LM", tol=_PENCIL_TOL,
                                   return_eigenvectors=False)[0])
        except spla.ArpackError:
            pass
        else:
            return lam, lam, "in phase"
    return lower, upper, "in phase, bounds"


def _rate_text(lo: float, hi: float) -> str:
    return f"{lo:.3g} 1/s" if lo == hi else f"in [{lo:.3g}, {hi:.3g}] 1/s"


def _time_text(rate: float, factor: float) -> str:
    return f"{math.log(factor) / rate:.3g} s" if rate > 0 and math.isfinite(rate) else "never"


def expected_decay(system: System, conds: Sequence[Condition], desired: _DesiredNumbers,
                   exact_eigenvalues: bool | None = None) -> Condition:
    """The informational condition :data:`DECAY_NAME`: how fast the errors are expected to decay.

    * Heading errors: Theta_e' = -C^theta Theta_e exactly under law (16) ((17), (26)), so their slowest rate
      is lambda_min(C^theta), taken from the condition "C^theta positive definite" (its certified bracket
      where the exact value was not computed). The dynamic law adds Omega_e' = -C^omega Omega_e, which
      drives Theta_e' = -C^theta Theta_e - Omega_e ((41), block triangular): min(lambda_min(C^theta), min c^omega_i).
    * Position errors: :func:`slow_position_rate` of the averaged slow model of (22), with K = C^x (kinematic)
      or C^x + diag(c^vx_i / c^vv_i) (dynamic: V_e' = C^vx X_e - C^vv V_e of (38) at its quasi-steady value),
      capped by the Liouville limit -tr(A)/n of the linear loop z' = A(t) z (det Phi(t) = exp(t tr A), so the
      largest singular value of its transition matrix decays no faster than exp(t tr(A)/n)): tr(C^x)/(2N)
      for (22), (tr C^x + sum c^vv_i)/(3N) for (38).
    * The slowest rate is the smaller of the two (the position errors are driven by the heading errors in
      the cascade (17)); I(t) (43), quadratic in the position errors, decays at about twice it.

    An estimate, not a bound: the paper proves exponential stability (Theorem 2.3 through the observability
    Gramian, the cascade Theorem 2.4) without a rate. Not evaluated (holds False) where a condition of the
    theorem is violated.
    """
    by = {c.name: c for c in conds}
    n = system.n_robots
    dynamic = system.law == "dynamic"
    violated = [c.name for c in conds if not c.holds and not c.informational]
    th = by["C^theta positive definite"].values
    if th.get("min_eigenvalue") is not None:
        h_lo = h_hi = float(th["min_eigenvalue"])
    else:
        h_lo, h_hi = float(th["lower_bound"]), float(th["upper_bound"])
    if violated:
        growth = ""
        if th.get("min_eigenvalue") is not None and h_lo < 0:
            growth = (f"; the heading errors grow as exp({-h_lo:.3g} t) (Theta_e' = -C^theta Theta_e, exactly, with "
                      f"lambda_min(C^theta) = {h_lo:.3g})")
        return Condition(DECAY_NAME, False,
                         f"not estimated: no decay is implied while a condition is violated ({'; '.join(violated)})"
                         + growth, {"rate": None, "heading_rate": h_lo if th.get("min_eigenvalue") is not None
                                    else None}, informational=True)
    B = sps.identity(n, format="csr") + system.matrices.C_y
    K = sps.csr_matrix(system.matrices.C_x, dtype=float)
    trace, states = float(K.diagonal().sum()), 2 * n
    extra = ""
    if dynamic:
        dg = system.dynamic_gains
        h_lo, h_hi = min(h_lo, float(dg.c_omega.min())), min(h_hi, float(dg.c_omega.min()))
        damping = dg.c_vx / dg.c_vv
        K = K + sps.diags(damping)
        trace, states = trace + float(dg.c_vv.sum()), 3 * n
        extra = (f" Dynamic law (36): c^omega adds the heading mode min c^omega_i = {dg.c_omega.min():.3g} 1/s "
                 f"(Omega_e' = -C^omega Omega_e); c^vx, c^vv add the damping c^vx_i/c^vv_i (up to "
                 f"{damping.max():.3g} 1/s) to C^x (V_e near (C^vv)^-1 C^vx X_e in (38)), which slows the slow mode, "
                 f"and velocity-error modes near c^vv_i (min {dg.c_vv.min():.3g} 1/s).")
    b_lower = float(by["I + C^y positive definite"].values["lower_bound"])
    exact = exact_eigenvalues if exact_eigenvalues is not None else n <= EXACT_EIGENVALUE_MAX_N
    p_lo, p_hi, method = slow_position_rate(K, B, desired.mean_sq_omega, desired.omega_gram, b_lower, exact)
    cap = trace / states
    p_lo, p_hi = min(p_lo, cap), min(p_hi, cap)
    lo, hi = min(h_lo, p_lo), min(h_hi, p_hi)
    rms = np.sqrt(desired.mean_sq_omega)
    cx = by["C^x positive definite"].values
    cx_min = float(cx["min_eigenvalue"] if cx.get("min_eigenvalue") is not None else cx["lower_bound"])
    k_text = "K = C^x" if not dynamic else "K = C^x + diag(c^vx_i/c^vv_i)"
    average = "<Omega_d K^-1 Omega_d>" if method == "correlation" else (
        "R K^-1 R, R = diag(rms omega_di) (the turn rates taken as in phase)")
    cap_text = "tr(C^x)/(2N)" if not dynamic else "(tr C^x + sum c^vv_i)/(3N)"
    warn = ""
    if p_hi > _SLOW_MODEL_FRACTION * cx_min:
        warn = (f" Here the position rate is not well below lambda_min(C^x) = {cx_min:.3g} 1/s, as the slow model "
                "assumes: expect oscillating errors; the estimate is less reliable there (often too fast).")
    bound_note = "" if lo == hi else "; bracketed (exact eigenvalues not computed), the times from the lower end"
    spread = f"{rms.min():.3g}" + (f"-{rms.max():.3g}" if f"{rms.max():.3g}" != f"{rms.min():.3g}" else "")
    detail = (
        f"slowest rate {_rate_text(lo, hi)} (an estimate, not a bound{bound_note}): errors at 5 % after "
        f"{_time_text(lo, 20.0)}, at 1 % after {_time_text(lo, 100.0)}; I(t) (43), quadratic in them, at 1 % after "
        f"{_time_text(2.0 * lo, 100.0)}; counted after the initial transient. "
        f"Heading errors: {_rate_text(h_lo, h_hi)} (exact: Theta_e' = -C^theta Theta_e, (17): lambda_min(C^theta)"
        + ("; (41): min c^omega_i" if dynamic else "") + "). "
        f"Position errors: {_rate_text(p_lo, p_hi)}, the slow mode of (22) (the loop once Theta_e = 0) averaged over "
        f"the run: lambda_min of (I + C^y)^(1/2) {average} (I + C^y)^(1/2), {k_text}, rms omega_di {spread} rad/s; "
        f"at most {cap_text} = {cap:.3g} 1/s (Liouville's formula: det Phi = exp(-t tr), so the "
        "slowest mode decays no faster than the mean). Not for sampled, delayed, saturated or mismatched "
        "loops (docs/notation.md)." + warn + extra
    )
    values = {"rate": lo, "rate_upper": hi, "heading_rate": h_lo, "heading_rate_upper": h_hi,
              "position_rate": p_lo, "position_rate_upper": p_hi, "liouville_limit": cap, "method": method,
              "time_to_5_percent": math.log(20.0) / lo if lo > 0 else None,
              "time_to_1_percent": math.log(100.0) / lo if lo > 0 else None,
              "index_rate": 2.0 * lo, "omega_rms_min": float(rms.min()), "omega_rms_max": float(rms.max())}
    return Condition(DECAY_NAME, bool(lo > 0 and math.isfinite(lo)), detail, values, informational=True)


# ----------------------------------------------------------------------------------------------------
# The check
# ----------------------------------------------------------------------------------------------------


def _sign_condition(name: str, values: np.ndarray, bound: float = 0.0) -> Condition:
    bad = np.nonzero(~(values > bound))[0]
    if bad.size:
        who = ", ".join(f"robot {i + 1}: {values[i]:g}" for i in bad[:5])
        return Condition(name, False, f"must be > {bound:g}; {who}", {"min": float(values.min())})
    return Condition(name, True, f"all > {bound:g} (min {values.min():g})", {"min": float(values.min())})


def _connected(graph: Graph) -> bool:
    """Whether the edges that carry a nonzero coupling connect every robot (sparse: O(N + E))."""
    e = graph.edges[graph.active()]
    n = graph.n_robots
    adj = sps.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
    return bool(connected_components(adj, directed=False, return_labels=False) == 1)


def _pe_condition(t: np.ndarray, log_prod: np.ndarray, n: int) -> Condition:
    """Definition 2.2, read as a product over the robots, judged by its N-th root (the geometric mean).

    Values: ``T``, ``T_inside`` [s]; ``mu``, ``mu_inside``, ``prod_at_end`` [(rad/s)^N] as floats (0.0 once
    they underflow, a few hundred robots on); their natural logarithms ``log_mu``, ``log_mu_inside``,
    ``log_prod_at_end`` (exact at any N; -inf for 0); ``geometric_mean`` = exp(log_mu / N) [rad/s], the
    number the verdict compares with :data:`PE_GEOMETRIC_MEAN_MIN`; ``n_robots``.
    """
    T, log_mu = excitation_level(t, log_prod)
    T_in, log_mu_in = excitation_level(t, log_prod, to_end=False)
    gm = math.exp(log_mu / n)
    log_end = float(log_prod[-1])
    holds = bool(log_mu / n > math.log(PE_GEOMETRIC_MEAN_MIN))
    note = ""
    if not holds:
        peak = float(log_prod.max()) / n
        note = ("; a straight-line trajectory (omega_d = 0) is not PE" if not peak > math.log(PE_GEOMETRIC_MEAN_MIN)
                else "; the excitation does not recur within any window up to the end of the run "
                "(e.g. omega_d vanishing over its last part)")
    detail = (
        f"estimate T = {T:.4g} s, mu = {exp_text(log_mu)} (geometric mean {gm:.3g} rad/s) with every window up to "
        f"the end of the run, where prod |omega_di| = {exp_text(log_end)}; windows inside the run only: "
        f"T = {T_in:.4g} s, mu = {exp_text(log_mu_in)}; Def. 2.2 read as prod_i |omega_di(s)| >= mu over the "
        f"{n} robot(s), judged by its scale-free N-th root, the geometric mean mu^(1/N) > "
        f"{PE_GEOMETRIC_MEAN_MIN:g} rad/s" + note
    )
    return Condition(
        "col(omega_di) persistently exciting (Def. 2.2)", holds, detail,
        {"T": T, "mu": math.exp(log_mu), "geometric_mean": gm, "prod_at_end": math.exp(log_end),
         "T_inside": T_in, "mu_inside": math.exp(log_mu_in),
         "log_mu": log_mu, "log_mu_inside": log_mu_in, "log_prod_at_end": log_end, "n_robots": n},
    )


def check_system(system: System, t: np.ndarray, notes: Sequence[Condition] = (), *,
                 exact_eigenvalues: bool | None = None,
                 progress: Callable[[int, int], None] | None = None) -> CheckReport:
    """The conditions of Theorem 3.1 (kinematic) or 3.2 (dynamic) for a closed loop.

    Parameters
    ----------
    system : the closed loop (gains, graph, matrices (18)-(20), formation)
    t : (n_t,) the times over which the time-dependent conditions (v_di nonzero and bounded, omega_d
        persistently exciting, Def. 2.2) are evaluated on the desired motion [s]
    notes : informational conditions of the scenario, listed before the graph's connectivity
    exact_eigenvalues : compute the smallest eigenvalues of C^x, I + C^y, C^theta exactly (sparse
        shift-invert Lanczos); False: the certified bounds only, unless they leave the sign open;
        None (default): exactly for N <= :data:`EXACT_EIGENVALUE_MAX_N`
    progress : called as ``progress(samples_done, n_t)`` while the desired motion is sampled

    Notes
    -----
    Time O(N n_t) and memory O(N + n_t + nnz) whatever N (see the module's docstring).
    """
    g = system.gains
    conds: list[Condition] = [
        _sign_condition("c^x_i > 0", g.c_x),
        _sign_condition("c^theta_i > 0", g.c_theta),
    ]
    if np.all(g.c_y > 0):
        conds.append(_sign_condition("c^y_i > 0", g.c_y))
    else:
        c = _sign_condition("c^y_i > -1 (Remark 4)", g.c_y, -1.0)
        conds.append(Condition(c.name, c.holds, c.detail + " (negative c^y may give poor transients)", c.values))
    graph = system.graph
    active = graph.active()
    for kind in ("x", "y", "theta"):
        w = getattr(graph, f"ct_{kind}")
        bad = np.nonzero(active & ~(w > 0))[0]
        if bad.size:
            who = ", ".join(f"{graph.edges[k, 0] + 1}-{graph.edges[k, 1] + 1}: {w[k]:g}" for k in bad[:5])
            conds.append(Condition(f"ct^{kind}_ij > 0 on every edge", False,
                                   f"an edge of the graph carries a zero {kind}-coupling ({who})",
                                   {"edges": (graph.edges[bad] + 1).tolist()}))
        else:
            conds.append(Condition(f"ct^{kind}_ij > 0 on every edge", True,
                                   f"{int(active.sum())} coupled edges, min {w[active].min() if active.any() else 0:g}",
                                   {"n_edges": int(active.sum())}))
    for kind, C in (("x", system.matrices.C_x), ("y", system.matrices.C_y), ("theta", system.matrices.C_theta)):
        asym = float(abs(C - C.T).max()) if C.nnz else 0.0
        conds.append(Condition(f"C^{kind} symmetric", asym == 0.0,
                               f"symmetric by construction (one gain per undirected edge); max |C - C^T| = {asym:g}",
                               {"asymmetry": asym}))
    eye = sps.identity(system.n_robots, format="csr")
    for label, C, diag, kind in (("C^x", system.matrices.C_x, g.c_x, "x"),
                                 ("I + C^y", eye + system.matrices.C_y, 1.0 + g.c_y, "y"),
                                 ("C^theta", system.matrices.C_theta, g.c_theta, "theta")):
        conds.append(_definiteness(label, C, diag, graph, kind, exact_eigenvalues))
    theorem = "3.2" if system.law == "dynamic" else "3.1"
    try:
        desired = _desired_numbers(system.formation, t, progress)
    except SimulationError as exc:
        conds.append(Condition("v_di(t) nonzero and bounded", False, str(exc), {"time": exc.time, "robot": exc.robot}))
        return CheckReport(theorem, system.law, tuple(conds))
    k, i = desired.v_argmin
    conds.append(Condition(
        "v_di(t) nonzero and bounded", bool(desired.v_min > 1e-6 and np.isfinite(desired.v_max)),
        f"min {desired.v_min:.6g} m/s (robot {i + 1}, t = {t[k]:g} s), max {desired.v_max:.6g} m/s over the run",
        {"min": desired.v_min, "max": desired.v_max, "argmin_robot": int(i) + 1, "argmin_time": float(t[k])},
    ))
    conds.append(Condition(
        "p_i(t) and dp_i/dt bounded", bool(np.isfinite(desired.max_place) and np.isfinite(desired.max_place_rate)),
        f"max |p_i| = {desired.max_place:.6g} m, max |dp_i/dt| = {desired.max_place_rate:.6g} m/s "
        "over the run's samples (finite)",
        {"max_place": desired.max_place, "max_place_rate": desired.max_place_rate},
    ))
    w_max = desired.max_omega
    conds.append(Condition(
        "omega_di(t) bounded and Lipschitz (Def. 2.2)", bool(np.isfinite(w_max) and np.isfinite(desired.max_domega)),
        f"max |omega_di| = {w_max:.6g} rad/s, Lipschitz constant max |d omega_di/dt| = {desired.max_domega:.6g} "
        "rad/s^2 over the run's samples (finite)",
        {"max_omega": w_max, "lipschitz": desired.max_domega},
    ))
    conds.append(_pe_condition(t, desired.log_prod, system.n_robots))
    if system.law == "dynamic":
        dg = system.dynamic_gains
        conds += [_sign_condition("c^vx_i > 0", dg.c_vx), _sign_condition("c^vv_i > 0", dg.c_vv),
                  _sign_condition("c^omega_i > 0", dg.c_omega)]
    conds.append(expected_decay(system, conds, desired, exact_eigenvalues))
    conds += list(notes)
    conn = _connected(graph)
    conds.append(Condition("graph connected", conn,
                           "the coupled graph is connected" if conn else
                           "the coupled graph is not connected (the theorems do not require it; "
                           "unconnected robots only track)",
                           {"connected": conn}, informational=True))
    return CheckReport(theorem, system.law, tuple(conds))
