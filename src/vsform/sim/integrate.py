"""The closed loop of all robots, integrated with scipy's solve_ivp, restarted at perturbations."""

from __future__ import annotations

import itertools
import warnings
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.integrate import ODEintWarning, odeint, solve_ivp

from vsform.core.closed_loop import System
from vsform.engine.adaptive import MAX_JACOBIAN_STATE, FusedClosedLoop, compilable_law
from vsform.errors import ExtensionNotice, SimulationError


@dataclass(frozen=True)
class SolverOptions:
    """solve_ivp settings: method, tolerances, largest step [s]."""

    method: str = "LSODA"
    rtol: float = 1e-9
    atol: float = 1e-9
    max_step: float | None = None
    compiled: bool = True
    """Use the compiled closed loop (:class:`vsform.engine.adaptive.FusedClosedLoop`, with its exact
    Jacobian for LSODA, BDF and Radau) when numba is installed; else :meth:`System.evaluate`."""


def integrate(
    system: System,
    grid: np.ndarray,
    duration: float,
    options: SolverOptions,
    progress: Callable[[float, float], None] | None = None,
) -> tuple[np.ndarray, dict]:
    """Integrate the closed loop piecewise between pose jumps; states on ``grid``, (n_t, N, k)."""
    n, k = system.n_robots, system.state_size
    shape = (1, n, k)
    next_report = [0.0]
    fused = None
    if options.compiled and (system.is_paper or compilable_law(system) is not None):
        # (16)/(36) on (10)/(29), or a user's kinematic law with its pointwise form: the compiled loop
        fused = FusedClosedLoop.build(system, duration)
    if options.compiled and fused is None and not system.is_paper:  # never a mix of two laws
        warnings.warn(f"{' and '.join(system.custom_parts())}: not compiled, so the closed loop runs on "
                      "System.evaluate (the reference path; slower)", ExtensionNotice, stacklevel=2)
    # Without a closed-form theta_vc the compiled closed loop integrates the virtual centre with the
    # robots (fused.n_vc extra states); otherwise it evaluates the reference's own quadrature.
    vc = fused.initial(system, np.zeros((n, k)))[n * k :] if fused is not None else np.zeros(0)
    evaluate = fused.rhs if fused is not None else (
        lambda t, y: system.evaluate(np.array([t]), y.reshape(shape)).derivative.ravel()
    )
    jac = None
    if (fused is not None and fused.has_jacobian and options.method in ("LSODA", "BDF", "Radau")
            and fused.size <= MAX_JACOBIAN_STATE):
        jac = fused.jacobian  # exact, of (16)/(36); a user's compiled law has none: the solver estimates it

    def rhs(t: float, y: np.ndarray) -> np.ndarray:
        if progress is not None and t >= next_report[0]:
            progress(t, duration)
            next_report[0] = t + duration / 100.0
        return evaluate(t, y)

    out = np.empty((grid.size, n, k))
    z = system.initial_state.astype(float).copy()
    times = [0.0] + [j.time for j in system.jumps] + [duration]
    stats = {"nfev": 0, "segments": 0}
    jumps = list(system.jumps)
    for seg, (t_a, t_b) in enumerate(itertools.pairwise(times)):
        if seg > 0:
            j = jumps[seg - 1]
            z[j.robot, :3] += np.asarray(j.delta)
        last = seg == len(times) - 2
        mask = (grid >= t_a) & ((grid <= t_b) if last else (grid < t_b))
        if t_b <= t_a:
            out[mask] = z
            continue
        t_eval = np.append(grid[mask][grid[mask] < t_b], t_b)
        extra = {"jac": jac} if jac is not None else {}
        y0 = np.concatenate([z.ravel(), vc])
        if fused is not None and options.method == "LSODA":
            sol = _lsoda(rhs, jac, (t_a, t_b), y0, t_eval, options)
        else:
            sol = solve_ivp(
                rhs, (t_a, t_b), y0, method=options.method, t_eval=t_eval, rtol=options.rtol,
                atol=options.atol, max_step=options.max_step if options.max_step is not None else np.inf,
                **extra,
            )
        stats["nfev"] += int(sol.nfev)
        stats["njev"] = stats.get("njev", 0) + int(getattr(sol, "njev", 0) or 0)
        stats["segments"] += 1
        stats["compiled"] = fused is not None
        if not system.is_paper:
            stats["closed_loop"] = system.custom_parts()
            if fused is not None:
                stats["jacobian"] = "estimated by the solver (a user's law has no exact Jacobian)"
        if sol.status != 0:
            t_fail = float(sol.t[-1])
            raise SimulationError(f"the solver failed at t = {t_fail:g} s: {sol.message}{_diagnose(system, t_fail)}",
                                  time=t_fail)
        vc = sol.y[n * k :, -1].copy()
        ys = sol.y[: n * k].T.reshape(-1, n, k)
        out[mask] = ys[: mask.sum()]
        z = ys[-1].copy()
        _check_finite(grid[mask], out[mask])
        if not np.all(np.isfinite(z)):
            bad = int(np.argwhere(~np.isfinite(z))[0][0])
            raise SimulationError(f"the state of robot {bad + 1} became non-finite by t = {t_b:g} s", t_b, bad + 1)
    if progress is not None:
        progress(duration, duration)
    return out, stats


@dataclass(frozen=True)
class _Solution:
    """The fields of solve_ivp's result that :func:`integrate` reads."""

    t: np.ndarray
    y: np.ndarray
    status: int
    message: str
    nfev: int
    njev: int


def _lsoda(
    rhs: Callable[[float, np.ndarray], np.ndarray],
    jac: Callable[[float, np.ndarray], np.ndarray] | None,
    span: tuple[float, float],
    y0: np.ndarray,
    t_eval: np.ndarray,
    options: SolverOptions,
) -> _Solution:
    """LSODA through ``scipy.integrate.odeint``: the same ODEPACK solver and tolerances as solve_ivp's
    'LSODA', with its step loop in Fortran instead of Python (for the compiled closed loop, that loop
    is most of the cost); never steps past ``span[1]`` (tcrit)."""
    t_a, t_b = span
    prepend = t_eval[0] != t_a
    times = np.concatenate([[t_a], t_eval]) if prepend else t_eval
    # Steps allowed per output interval: an average step down to 1 us (a healthy run of the paper's cases
    # takes ~1e2 per 0.1 s); beyond that the solver is fighting a singularity, and says so in a second.
    mxstep = int(max(1e5, 1e6 * float(np.max(np.diff(times), initial=0.0))))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ODEintWarning)  # a failure is raised as a SimulationError below
        ys, info = odeint(
            rhs, y0, times, Dfun=jac, tfirst=True, rtol=options.rtol, atol=options.atol,
            hmax=options.max_step if options.max_step is not None else 0.0, mxstep=mxstep, tcrit=[t_b],
            full_output=True,
        )
    ok = info["message"] == "Integration successful."
    ys = ys[1:] if prepend else ys
    # After a failure odeint leaves the later entries of tcur unwritten (garbage, not zeros): only values
    # inside the span are times it reached.
    tcur = np.asarray(info["tcur"], dtype=float)
    reached = tcur[np.isfinite(tcur) & (tcur >= t_a) & (tcur <= t_b)]
    t_done = float(np.max(reached, initial=t_a))
    return _Solution(t=t_eval if ok else np.array([t_done]), y=ys.T, status=0 if ok else -1,
                     message=str(info["message"]), nfev=int(info["nfe"][-1]), njev=int(info["nje"][-1]))


def _diagnose(system: System, t: float) -> str:
    """Why a solver may have failed at t: a desired motion that blows up or is singular there."""
    try:
        with np.errstate(all="ignore"):
            d = system.formation.desired(np.array([t]))
    except SimulationError as exc:
        return f" ({exc})"
    except (ValueError, ArithmeticError, MemoryError):  # the diagnosis must never hide the solver's failure
        return ""
    i = int(np.argmax(d.v[0]))
    v_max = float(d.v[0, i])
    if v_max > 1e3:
        return (f" (there the desired speed v_d of robot {i + 1} is {v_max:.3g} m/s: does the virtual centre's "
                "motion or a place p_i(t) blow up?)")
    return ""


def _check_finite(t: np.ndarray, states: np.ndarray) -> None:
    bad = ~np.all(np.isfinite(states), axis=-1)
    if bad.any():
        k, i = np.argwhere(bad)[0]
        raise SimulationError(
            f"the simulation diverged: the state of robot {i + 1} is not finite at t = {t[k]:g} s",
            time=float(t[k]), robot=int(i) + 1,
        )
