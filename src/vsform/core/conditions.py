"""The conditions of Theorems 3.1 (kinematic law (16)) and 3.2 (dynamic law (36)), checked with numbers.

:func:`check` returns a :class:`CheckReport`: every condition, whether it holds, and the numbers behind
the verdict (gains and their signs, symmetry, eigenvalues of C^x, I + C^y, C^theta, the range of the
desired speeds v_di over the run, the bounds on p_i, dp_i/dt (Theorems 3.1, 3.2) and on omega_di and its
rate (Definition 2.2: bounded, Lipschitz), a persistence-of-excitation estimate of col(omega_di)
(Definition 2.2) and, for information, whether the graph is connected).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import scipy.sparse as sps
import scipy.sparse.linalg as spla
from scipy.ndimage import maximum_filter1d

from vsform.core.closed_loop import System
from vsform.errors import SimulationError
from vsform.io import plain_data

PE_GEOMETRIC_MEAN_MIN = 1e-8
"""PE is judged to hold when mu**(1/N) (a geometric mean of |omega_di|) exceeds this [rad/s]."""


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

    @property
    def ok(self) -> bool:
        """True when every (non-informational) condition holds."""
        return all(c.holds for c in self.conditions if not c.informational)

    @property
    def violated(self) -> list[Condition]:
        return [c for c in self.conditions if not c.holds and not c.informational]

    def to_dict(self) -> dict[str, Any]:
        return {"theorem": self.theorem, "law": self.law, "ok": self.ok,
                "conditions": [plain_data(asdict(c)) for c in self.conditions]}

    def text(self) -> str:
        lines = [f"Theorem {self.theorem} ({self.law} law): " + ("all conditions hold" if self.ok else
                 f"{len(self.violated)} condition(s) violated")]
        for c in self.conditions:
            mark = "info" if c.informational else ("holds" if c.holds else "VIOLATED")
            lines.append(f"  [{mark:>8}] {c.name}: {c.detail}")
        return "\n".join(lines)


def _min_eig(C: sps.csr_matrix) -> float:
    n = C.shape[0]
    if n <= 400:
        return float(np.linalg.eigvalsh(C.toarray()).min())
    return float(spla.eigsh(C.astype(float), k=1, which="SA", return_eigenvectors=False, tol=1e-8)[0])


def _sign_condition(name: str, values: np.ndarray, bound: float = 0.0) -> Condition:
    bad = np.nonzero(~(values > bound))[0]
    if bad.size:
        who = ", ".join(f"robot {i + 1}: {values[i]:g}" for i in bad[:5])
        return Condition(name, False, f"must be > {bound:g}; {who}", {"min": float(values.min())})
    return Condition(name, True, f"all > {bound:g} (min {values.min():g})", {"min": float(values.min())})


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
    the best mu over the ladder, with its mu.
    """
    prod = np.prod(np.abs(omega_d), axis=1)
    span = t[-1] - t[0]
    dt = float(np.median(np.diff(t))) if t.size > 1 else 1.0
    best: tuple[float, float] = (float("nan"), 0.0)
    candidates = []
    for T in np.geomspace(max(dt, span / 1000), max(dt, span / 2), 24):
        w = max(1, int(round(T / dt)))
        if w >= prod.size:
            break
        # running maximum over the forward window of samples k .. k + w, cut at the last sample
        # (the zero padding beyond it changes no maximum, as prod >= 0)
        fwd = maximum_filter1d(prod, size=w + 1, origin=-((w + 1) // 2), mode="constant", cval=0.0)
        candidates.append((float(T), float((fwd if to_end else fwd[: prod.size - w]).min())))
    if not candidates:
        return best
    top = max(mu for _, mu in candidates)
    for T, mu in candidates:
        if mu >= 0.9 * top:
            return (T, mu)
    return best


@dataclass(frozen=True)
class _DesiredNumbers:
    """The desired motion over the run, as the checks need it: v_di, omega_di (n_t, N) and maxima."""

    v: np.ndarray
    omega: np.ndarray
    max_place: float  # max_i,t |p_i(t)| [m]
    max_place_rate: float  # max_i,t |dp_i/dt| [m/s]
    max_domega: float  # max_i,t |d omega_di/dt| [rad/s^2]


def _desired_numbers(system: System, t: np.ndarray, chunk: int = 20_000) -> _DesiredNumbers:
    """v_di, omega_di on ``t`` and the maxima of |p_i|, |dp_i/dt| and |d omega_di/dt| (exact derivatives,
    Eq. (13) and the shape's), evaluated in chunks to bound memory on long runs."""
    v, omega = [], []
    m_p = m_dp = m_dw = 0.0
    for k in range(0, t.size, chunk):
        tk = t[k : k + chunk]
        d = system.formation.desired(tk)
        p = system.formation.shape(tk)
        v.append(d.v)
        omega.append(d.omega)
        m_p = max(m_p, float(np.linalg.norm(p[0], axis=-1).max()))
        m_dp = max(m_dp, float(np.linalg.norm(p[1], axis=-1).max()))
        m_dw = max(m_dw, float(np.abs(d.domega).max()))
    return _DesiredNumbers(np.concatenate(v), np.concatenate(omega), m_p, m_dp, m_dw)


def check_system(system: System, t: np.ndarray, notes: Sequence[Condition] = ()) -> CheckReport:
    """The conditions of Theorem 3.1 (kinematic) or 3.2 (dynamic) for a closed loop.

    Parameters
    ----------
    system : the closed loop (gains, graph, matrices (18)-(20), formation)
    t : (n_t,) the times over which the time-dependent conditions (v_di nonzero and bounded, omega_d
        persistently exciting, Def. 2.2) are evaluated on the desired motion [s]
    notes : informational conditions of the scenario, listed before the graph's connectivity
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
    for kind in ("x", "y", "theta"):
        w = getattr(graph, f"ct_{kind}")
        active = graph.active()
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
    for label, C in (("C^x", system.matrices.C_x), ("I + C^y", eye + system.matrices.C_y),
                     ("C^theta", system.matrices.C_theta)):
        lam = _min_eig(C)
        conds.append(Condition(f"{label} positive definite", lam > 0, f"smallest eigenvalue {lam:.6g}",
                               {"min_eigenvalue": lam}))
    try:
        desired = _desired_numbers(system, t)
    except SimulationError as exc:
        conds.append(Condition("v_di(t) nonzero and bounded", False, str(exc), {"time": exc.time, "robot": exc.robot}))
        return CheckReport("3.2" if system.law == "dynamic" else "3.1", system.law, tuple(conds))
    v_d, omega_d = desired.v, desired.omega
    v_min, v_max = float(v_d.min()), float(v_d.max())
    k, i = np.unravel_index(np.argmin(v_d), v_d.shape)
    conds.append(Condition(
        "v_di(t) nonzero and bounded", bool(v_min > 1e-6 and np.isfinite(v_max)),
        f"min {v_min:.6g} m/s (robot {i + 1}, t = {t[k]:g} s), max {v_max:.6g} m/s over the run",
        {"min": v_min, "max": v_max, "argmin_robot": int(i) + 1, "argmin_time": float(t[k])},
    ))
    conds.append(Condition(
        "p_i(t) and dp_i/dt bounded", bool(np.isfinite(desired.max_place) and np.isfinite(desired.max_place_rate)),
        f"max |p_i| = {desired.max_place:.6g} m, max |dp_i/dt| = {desired.max_place_rate:.6g} m/s "
        "over the run's samples (finite)",
        {"max_place": desired.max_place, "max_place_rate": desired.max_place_rate},
    ))
    w_max = float(np.abs(omega_d).max())
    conds.append(Condition(
        "omega_di(t) bounded and Lipschitz (Def. 2.2)", bool(np.isfinite(w_max) and np.isfinite(desired.max_domega)),
        f"max |omega_di| = {w_max:.6g} rad/s, Lipschitz constant max |d omega_di/dt| = {desired.max_domega:.6g} "
        "rad/s^2 over the run's samples (finite)",
        {"max_omega": w_max, "lipschitz": desired.max_domega},
    ))
    T, mu = persistence_of_excitation(t, omega_d)
    T_in, mu_in = persistence_of_excitation(t, omega_d, to_end=False)
    n = system.n_robots
    gm = mu ** (1.0 / n) if mu > 0 else 0.0
    end = float(np.prod(np.abs(omega_d[-1])))
    note = ""
    if gm <= PE_GEOMETRIC_MEAN_MIN:
        peak_gm = float(np.prod(np.abs(omega_d), axis=1).max()) ** (1.0 / n)
        note = ("; a straight-line trajectory (omega_d = 0) is not PE" if peak_gm <= PE_GEOMETRIC_MEAN_MIN else
                "; the excitation does not recur within any window up to the end of the run "
                "(e.g. omega_d vanishing over its last part)")
    conds.append(Condition(
        "col(omega_di) persistently exciting (Def. 2.2)", bool(gm > PE_GEOMETRIC_MEAN_MIN),
        f"estimate T = {T:.4g} s, mu = {mu:.4g} (geometric mean {gm:.3g} rad/s) with every window up to the "
        f"end of the run, where prod |omega_di| = {end:.4g}; windows inside the run only: T = {T_in:.4g} s, "
        f"mu = {mu_in:.4g}" + note,
        {"T": T, "mu": mu, "geometric_mean": gm, "prod_at_end": end, "T_inside": T_in, "mu_inside": mu_in},
    ))
    if system.law == "dynamic":
        dg = system.dynamic_gains
        conds += [_sign_condition("c^vx_i > 0", dg.c_vx), _sign_condition("c^vv_i > 0", dg.c_vv),
                  _sign_condition("c^omega_i > 0", dg.c_omega)]
    conds += list(notes)
    conn = graph.is_connected()
    conds.append(Condition("graph connected", conn,
                           "the coupled graph is connected" if conn else
                           "the coupled graph is not connected (the theorems do not require it; "
                           "unconnected robots only track)",
                           {"connected": conn}, informational=True))
    return CheckReport("3.2" if system.law == "dynamic" else "3.1", system.law, tuple(conds))
