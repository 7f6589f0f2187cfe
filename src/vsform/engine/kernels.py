"""The compiled hot loop of the fixed-step engine: RK4 of the closed loop, fused, one robot at a time.

Every function here is plain Python over floats and arrays, compiled by numba when the extra ``[fast]``
is installed (:mod:`._jit`). The paper's arithmetic -- desired motion (12)-(13), errors (14), rates
(15)/(33), the laws (16) and (30)-(36) -- is not written here: the kernels call the functions of
:mod:`vsform.core.arith`, the same objects the simulator calls on arrays, which numba compiles inlined
(:func:`._jit.jitable`). What is here is the engine's own: the loops, the CSR walk of the coupling sums
over the rows of (18)-(20), the branch of atan2, the RK4 stages and the model (10)/(29). The loops over
robots have no calls and no branches left in their bodies once inlined (the trigonometry is
:mod:`.fastmath`), so that LLVM turns them into SIMD code. :mod:`.numpy_path` drives the same
functions of :mod:`vsform.core.arith` with numpy arrays; the two agree to rounding (tests: 1e-12; they
differ only by the trigonometry).

Array layouts (all float64 unless noted; B members of an ensemble, N robots, K = 3 or 5 states):

* ``sig`` (G, n_times, 16): the virtual centre at the stage times t0 + j h / 2 of formation g, see
  :data:`SIGNALS`;
* ``place`` (G, n_place_times, 8, N): p_i and its derivatives of orders 1..3, (px, py) each;
* ``indptr`` (N + 1,), ``indices`` (nnz,) int64: one CSR pattern (diagonal included) shared by the
  members; ``coupling`` (B, 3, nnz): the entries of C^x, C^y, C^theta, Eqs. (18)-(20), on it;
* ``dyn`` (B, 3, N): c^vx, c^vv, c^omega of Eq. (36); ``mass``, ``inertia`` (B, N);
* state ``z`` (B, N, K); internally each member is copied to a robot-last working layout (K, N).
"""

from __future__ import annotations

import math
import types
from collections.abc import Callable

import numpy as np

from vsform.core import arith
from vsform.engine._jit import jitable, njit, njit_inline, njit_parallel, prange
from vsform.engine.fastmath import atan2, sincos

TWO_PI = 2.0 * math.pi

#: Columns of a virtual-centre signal row: position and its derivatives of orders 1..3 (x, y each),
#: heading theta_vc and its derivatives of orders 1..3, cos/sin theta_vc, and the VC velocity in its own
#: frame, R(theta_vc)^T dr_vc/dt.
SIGNALS = (
    "x", "y", "dx", "dy", "ddx", "ddy", "dddx", "dddy",
    "theta", "omega", "domega", "ddomega", "cos", "sin", "ux", "uy",
)

#: Stage offsets of classical RK4 in half steps, and the weights of the stage sums.
STAGE_HALF_STEPS = (0, 1, 1, 2)

#: The core's pointwise arithmetic, registered with numba: a kernel's call compiles the function itself.
CORE_ARITHMETIC = tuple(jitable(f) for f in arith.FUNCTIONS)


@njit_inline
def desired_robot(
    vx: float, vy: float, vdx: float, vdy: float, vddx: float, vddy: float, vdddx: float, vdddy: float,
    w: float, dw: float, ddw: float, c: float, s: float, ux: float, uy: float,
    p0x: float, p0y: float, p1x: float, p1y: float, p2x: float, p2y: float, p3x: float, p3y: float,
    with_rates: bool,
) -> tuple[float, float, float, float, float, float, float]:
    """Desired motion of one robot, Eqs. (12)-(13), from the VC signals (scalars, the columns of
    :data:`SIGNALS` but theta) and its place p_i(t) with derivatives.

    Returns (x_d, y_d, phi, v_d, omega_d, dv_d, domega_d), where phi = atan2 of the robot's desired
    velocity in the VC frame (wrapped; theta_d = theta_vc + phi continued in time) and the rates are
    zero unless ``with_rates``: :func:`vsform.core.arith.desired_motion` and
    :func:`~vsform.core.arith.desired_velocity`, as :meth:`vsform.core.formation.Formation.desired`
    composes them, with the atan2 of :mod:`.fastmath`.
    (Scalars, not the signal row: loop-invariant loads from an array would keep LLVM from vectorising.)
    """
    x_d, y_d, dx, dy, ddx, ddy, dddx, dddy, hx, hy = arith.desired_motion(
        vx, vy, vdx, vdy, vddx, vddy, vdddx, vdddy, w, dw, ddw, c, s, ux, uy,
        p0x, p0y, p1x, p1y, p2x, p2y, p3x, p3y, with_rates,
    )
    v, omega, dv, domega = arith.desired_velocity(dx, dy, ddx, ddy, dddx, dddy, with_rates)
    return x_d, y_d, atan2(hy, hx), v, omega, dv, domega


@njit_inline
def _error_tail(
    i: int, x_d: float, y_d: float, phi: float, v_d: float, w_d: float, th_vc: float, Z: np.ndarray,
    dynamic: bool, phi_ref: np.ndarray, phi_out: np.ndarray, TRIG: np.ndarray, E: np.ndarray, R: np.ndarray,
) -> None:
    """Robot i's phase continuation, errors (14) and, ``dynamic`` (a literal at every call), rates
    (15)/(33), from its desired motion (x_d, y_d, the wrapped phi of atan2, v_d, omega_d)."""
    phi = phi + TWO_PI * math.floor((phi_ref[i] - phi) / TWO_PI + 0.5)
    phi_out[i] = phi
    th = Z[2, i]
    s, c = sincos(th)
    xe, ye, the = arith.body_error(x_d, y_d, th_vc + phi, Z[0, i], Z[1, i], th, c, s)
    E[0, i] = xe
    E[1, i] = ye
    E[2, i] = the
    TRIG[0, i] = s
    TRIG[1, i] = c
    if dynamic:
        se, ce = sincos(the)
        R[0, i], R[1, i], R[2, i] = arith.error_rate(xe, ye, ce, se, Z[3, i], Z[4, i], v_d, w_d)


@njit_inline
def errors_block(
    lo: int, hi: int, sig: np.ndarray, P: np.ndarray, const_place: bool, Z: np.ndarray, dynamic: bool,
    phi_ref: np.ndarray, phi_out: np.ndarray, DES: np.ndarray, TRIG: np.ndarray, E: np.ndarray, R: np.ndarray,
    X: np.ndarray, reuse: bool,
) -> None:
    """Desired motion (12)-(13), errors (14) and, dynamic, error rates (15)/(33) of robots lo..hi-1.

    (The loops over robots run on unsigned indices: with a signed start that the compiler cannot prove
    non-negative, numba wraps every index for negative values, and those selects keep LLVM from
    vectorising the loop -- 2.3x slower. The same in :func:`held_block` and :func:`law_update_block`.)

    phi is continued from ``phi_ref`` (the value at the start of the step): the branch of atan2 nearest
    to it, as :class:`vsform.angle.AngleContinuation` does on its table. With ``const_place`` only
    P[0], P[1] are read (the derivatives of a constant place are zero).

    The desired motion depends on the stage time alone, and RK4 evaluates at each time twice (stages 1
    and 2 at t + h/2, stage 3 and the next step's stage 0 at t + h): it is stored in ``X`` (x_d, y_d and
    atan2's phi) and ``DES`` (v_d, omega_d and their rates), and with ``reuse`` read back from them
    instead of computed again -- the same numbers, computed once.
    """
    vx, vy, vdx, vdy, vddx, vddy, vdddx, vdddy = sig[0], sig[1], sig[2], sig[3], sig[4], sig[5], sig[6], sig[7]
    th_vc, w, dw, ddw, c_vc, s_vc, ux, uy = sig[8], sig[9], sig[10], sig[11], sig[12], sig[13], sig[14], sig[15]
    # Copies of one loop body, so that no loop carries a branch (LLVM vectorises branch-free loops).
    if reuse:
        if dynamic:
            for i in range(np.uint64(lo), np.uint64(hi)):
                _error_tail(i, X[0, i], X[1, i], X[2, i], DES[0, i], DES[1, i], th_vc, Z, True, phi_ref, phi_out,
                            TRIG, E, R)
        else:
            for i in range(np.uint64(lo), np.uint64(hi)):
                _error_tail(i, X[0, i], X[1, i], X[2, i], DES[0, i], DES[1, i], th_vc, Z, False, phi_ref, phi_out,
                            TRIG, E, R)
    elif const_place and not dynamic:
        for i in range(np.uint64(lo), np.uint64(hi)):
            x_d, y_d, phi, v_d, w_d, dv_d, dw_d = desired_robot(
                vx, vy, vdx, vdy, vddx, vddy, vdddx, vdddy, w, dw, ddw, c_vc, s_vc, ux, uy,
                P[0, i], P[1, i], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, False,
            )
            X[0, i] = x_d
            X[1, i] = y_d
            X[2, i] = phi
            DES[0, i] = v_d
            DES[1, i] = w_d
            _error_tail(i, x_d, y_d, phi, v_d, w_d, th_vc, Z, False, phi_ref, phi_out, TRIG, E, R)
    elif not dynamic:
        for i in range(np.uint64(lo), np.uint64(hi)):
            x_d, y_d, phi, v_d, w_d, dv_d, dw_d = desired_robot(
                vx, vy, vdx, vdy, vddx, vddy, vdddx, vdddy, w, dw, ddw, c_vc, s_vc, ux, uy,
                P[0, i], P[1, i], P[2, i], P[3, i], P[4, i], P[5, i], P[6, i], P[7, i], False,
            )
            X[0, i] = x_d
            X[1, i] = y_d
            X[2, i] = phi
            DES[0, i] = v_d
            DES[1, i] = w_d
            _error_tail(i, x_d, y_d, phi, v_d, w_d, th_vc, Z, False, phi_ref, phi_out, TRIG, E, R)
    elif const_place:
        for i in range(np.uint64(lo), np.uint64(hi)):
            x_d, y_d, phi, v_d, w_d, dv_d, dw_d = desired_robot(
                vx, vy, vdx, vdy, vddx, vddy, vdddx, vdddy, w, dw, ddw, c_vc, s_vc, ux, uy,
                P[0, i], P[1, i], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, True,
            )
            X[0, i] = x_d
            X[1, i] = y_d
            X[2, i] = phi
            DES[0, i] = v_d
            DES[1, i] = w_d
            DES[2, i] = dv_d
            DES[3, i] = dw_d
            _error_tail(i, x_d, y_d, phi, v_d, w_d, th_vc, Z, True, phi_ref, phi_out, TRIG, E, R)
    else:
        for i in range(np.uint64(lo), np.uint64(hi)):
            x_d, y_d, phi, v_d, w_d, dv_d, dw_d = desired_robot(
                vx, vy, vdx, vdy, vddx, vddy, vdddx, vdddy, w, dw, ddw, c_vc, s_vc, ux, uy,
                P[0, i], P[1, i], P[2, i], P[3, i], P[4, i], P[5, i], P[6, i], P[7, i], True,
            )
            X[0, i] = x_d
            X[1, i] = y_d
            X[2, i] = phi
            DES[0, i] = v_d
            DES[1, i] = w_d
            DES[2, i] = dv_d
            DES[3, i] = dw_d
            _error_tail(i, x_d, y_d, phi, v_d, w_d, th_vc, Z, True, phi_ref, phi_out, TRIG, E, R)


@njit
def errors_stage(
    sig: np.ndarray, P: np.ndarray, const_place: bool, Z: np.ndarray, dynamic: bool, phi_ref: np.ndarray,
    phi_out: np.ndarray, DES: np.ndarray, TRIG: np.ndarray, E: np.ndarray, R: np.ndarray,
) -> None:
    """:func:`errors_block` of all robots (the desired motion computed)."""
    errors_block(0, Z.shape[1], sig, P, const_place, Z, dynamic, phi_ref, phi_out, DES, TRIG, E, R,
                 np.empty((3, Z.shape[1])), False)


@njit
def kinematic_law(DES: np.ndarray, S: np.ndarray, TRIG: np.ndarray, D: np.ndarray, HELD: np.ndarray) -> None:
    """Law (16) (:func:`vsform.core.arith.formation_velocities`) with the model (10)."""
    n = D.shape[1]
    for i in range(n):
        v, w = arith.formation_velocities(DES[0, i], DES[1, i], S[0, i], S[1, i], S[2, i])
        D[0, i] = v * TRIG[1, i]
        D[1, i] = v * TRIG[0, i]
        D[2, i] = w
        HELD[0, i] = v
        HELD[1, i] = w


@njit
def dynamic_law(
    DES: np.ndarray, E: np.ndarray, S: np.ndarray, RS: np.ndarray, TRIG: np.ndarray, Z: np.ndarray,
    dyn: np.ndarray, mass: np.ndarray, inertia: np.ndarray, D: np.ndarray, HELD: np.ndarray,
) -> None:
    """Law (36) with (30), (31) and the exact dv_bar/dt, domega_bar/dt
    (:func:`vsform.core.arith.dynamic_formation_law`), and the model (29)."""
    n = D.shape[1]
    for i in range(n):
        v = Z[3, i]
        w = Z[4, i]
        _, _, force, torque = arith.dynamic_formation_law(
            DES[0, i], DES[1, i], DES[2, i], DES[3, i], S[0, i], S[1, i], S[2, i], RS[0, i], RS[1, i], RS[2, i],
            E[0, i], v, w, dyn[0, i], dyn[1, i], dyn[2, i], mass[i], inertia[i])
        D[0, i] = v * TRIG[1, i]
        D[1, i] = v * TRIG[0, i]
        D[2, i] = w
        D[3, i] = force / mass[i]
        D[4, i] = torque / inertia[i]
        HELD[0, i] = force
        HELD[1, i] = torque


@njit_inline
def held_block(
    lo: int, hi: int, stage: int, h: float, Z0: np.ndarray, ZS: np.ndarray, ACC: np.ndarray, HELD: np.ndarray,
    dynamic: bool, mass: np.ndarray, inertia: np.ndarray, D: np.ndarray,
) -> None:
    """Stages 1-3 of a step with the law held (sampled-data): the model (10) or (29) with the inputs of
    stage 0 and the RK4 update, for robots lo..hi-1."""
    src = ZS
    n_k = Z0.shape[0]
    for i in range(np.uint64(lo), np.uint64(hi)):
        s, c = sincos(src[2, i])
        if dynamic:
            v = src[3, i]
            D[0, i] = v * c
            D[1, i] = v * s
            D[2, i] = src[4, i]
            D[3, i] = HELD[0, i] / mass[i]
            D[4, i] = HELD[1, i] / inertia[i]
        else:
            v = HELD[0, i]
            D[0, i] = v * c
            D[1, i] = v * s
            D[2, i] = HELD[1, i]
    if stage == 1:
        for k in range(n_k):
            for i in range(np.uint64(lo), np.uint64(hi)):
                ACC[k, i] = ACC[k, i] + 2.0 * D[k, i]
                ZS[k, i] = Z0[k, i] + (0.5 * h) * D[k, i]
    elif stage == 2:
        for k in range(n_k):
            for i in range(np.uint64(lo), np.uint64(hi)):
                ACC[k, i] = ACC[k, i] + 2.0 * D[k, i]
                ZS[k, i] = Z0[k, i] + h * D[k, i]
    else:
        for k in range(n_k):
            for i in range(np.uint64(lo), np.uint64(hi)):
                Z0[k, i] = Z0[k, i] + (h / 6.0) * (ACC[k, i] + D[k, i])


#: Robots per strip of the law's pass: a strip's coupled sums, derivatives and inputs to hold are
#: stored in a buffer of 13 x STRIP floats (in L1) between the loops of the pass, so that each loop
#: is short and, but for the CSR gathers, vectorises.
STRIP = 256

#: Rows of a strip buffer: the sums sx, sy, st, rx, ry, rt (0-5), the derivatives d0..d4 of the model
#: (6-10), the law's outputs to hold (v, omega or F, tau) (11-12).
_SUMS, _DERIV, _OUT = 0, 6, 11


@njit_inline
def _sums_csr(
    lo: int, hi: int, dynamic: bool, indptr: np.ndarray, indices: np.ndarray, C: np.ndarray, E: np.ndarray,
    R: np.ndarray, SB: np.ndarray,
) -> None:
    """Coupled sums of robots lo..hi-1 over their CSR rows of (18)-(20) into the strip buffer: sx = 0.0,
    then sx += C^x[i, j] xe_j in the row's order (likewise y, theta; dynamic: the rates (33) too).
    Scalar: the neighbours are gathers through ``indices``."""
    for i in range(np.uint64(lo), np.uint64(hi)):
        q = i - np.uint64(lo)
        sx = 0.0
        sy = 0.0
        st = 0.0
        rx = 0.0
        ry = 0.0
        rt = 0.0
        for k in range(indptr[i], indptr[i + np.uint64(1)]):
            j = indices[k]
            sx += C[0, k] * E[0, j]
            sy += C[1, k] * E[1, j]
            st += C[2, k] * E[2, j]
            if dynamic:
                rx += C[0, k] * R[0, j]
                ry += C[1, k] * R[1, j]
                rt += C[2, k] * R[2, j]
        SB[0, q] = sx
        SB[1, q] = sy
        SB[2, q] = st
        if dynamic:
            SB[3, q] = rx
            SB[4, q] = ry
            SB[5, q] = rt


@njit
def coupled(indptr: np.ndarray, indices: np.ndarray, C: np.ndarray, E: np.ndarray, S: np.ndarray) -> None:
    """Coupled sums S = (C^x E_x, C^y E_y, C^theta E_theta), the rows of (18)-(20) times the errors
    (:func:`_sums_csr` of every robot)."""
    _sums_csr(0, E.shape[1], False, indptr, indices, C, E, E, S)


@njit_inline
def _law_strip(
    lo: int, hi: int, dynamic: bool, src: np.ndarray, E: np.ndarray, DES: np.ndarray, TRIG: np.ndarray,
    dyn: np.ndarray, mass: np.ndarray, inertia: np.ndarray, SB: np.ndarray,
) -> None:
    """The law (16) or (36) with (30), (31), and the model (10) or (29), of robots lo..hi-1 from their
    stored sums: the derivatives d0..d4 and the law's outputs into the strip buffer. ``src`` is the
    stage's state (v, omega of (29) for the dynamic law); ``dynamic`` literal at each call (a branch-free
    loop, vectorised)."""
    for i in range(np.uint64(lo), np.uint64(hi)):
        q = i - np.uint64(lo)
        v_d = DES[0, i]
        w_d = DES[1, i]
        s = TRIG[0, i]
        c = TRIG[1, i]
        if dynamic:
            v = src[3, i]
            w = src[4, i]
            _, _, force, torque = arith.dynamic_formation_law(
                v_d, w_d, DES[2, i], DES[3, i], SB[0, q], SB[1, q], SB[2, q], SB[3, q], SB[4, q], SB[5, q],
                E[0, i], v, w, dyn[0, i], dyn[1, i], dyn[2, i], mass[i], inertia[i])
            SB[6, q] = v * c
            SB[7, q] = v * s
            SB[8, q] = w
            SB[9, q] = force / mass[i]
            SB[10, q] = torque / inertia[i]
            SB[11, q] = force
            SB[12, q] = torque
        else:
            v, w = arith.formation_velocities(v_d, w_d, SB[0, q], SB[1, q], SB[2, q])
            SB[6, q] = v * c
            SB[7, q] = v * s
            SB[8, q] = w
            SB[11, q] = v
            SB[12, q] = w


@njit_inline
def _update_strip(
    lo: int, hi: int, stage: int, hold: bool, k_state: int, h: float, SB: np.ndarray,
    Z0: np.ndarray, ZS: np.ndarray, ACC: np.ndarray, HELD: np.ndarray,
) -> None:
    """RK4 stage ``stage``'s update of robots lo..hi-1 from their stored derivatives (one loop per state
    component, as :func:`held_block`), and with ``hold`` the law's outputs kept for the step."""
    half = 0.5 * h
    sixth = h / 6.0
    a = half if stage < 2 else h
    if hold:
        for i in range(np.uint64(lo), np.uint64(hi)):
            q = i - np.uint64(lo)
            HELD[0, i] = SB[11, q]
            HELD[1, i] = SB[12, q]
    if stage == 0:
        for k in range(k_state):
            for i in range(np.uint64(lo), np.uint64(hi)):
                d = SB[6 + k, i - np.uint64(lo)]
                ACC[k, i] = d
                ZS[k, i] = Z0[k, i] + half * d
    elif stage < 3:
        for k in range(k_state):
            for i in range(np.uint64(lo), np.uint64(hi)):
                d = SB[6 + k, i - np.uint64(lo)]
                ACC[k, i] = ACC[k, i] + 2.0 * d
                ZS[k, i] = Z0[k, i] + a * d
    else:
        for k in range(k_state):
            for i in range(np.uint64(lo), np.uint64(hi)):
                d = SB[6 + k, i - np.uint64(lo)]
                Z0[k, i] = Z0[k, i] + sixth * (ACC[k, i] + d)


#: Kinds of a run of rows (:mod:`vsform.engine.stencil`): CSR rows, or rows whose entries are the
#: robots at fixed offsets, in a stencil of 3 or of 5.
ROWS_CSR = 0
ROWS_STENCIL3 = 1
ROWS_STENCIL5 = 2

@njit_inline
def _sums_stencil(
    lo: int, hi: int, m: int, o: np.ndarray, G: np.ndarray, X: np.ndarray, SB: np.ndarray, row: int,
) -> None:
    """Coupled sums of robots lo..hi-1 whose rows are the stencil of ``m`` offsets ``o`` (3 or 5, literal
    at each call; uint64: i + o wraps to i - |o| for a negative offset, and an unsigned index is not
    wrapped by numba), with the entries of C^x, C^y, C^theta in ``G`` (m entries, 3 matrices, N), times
    ``X`` (the errors (14) or their rates (33)), into rows row..row+2 of the strip buffer. The terms of the
    CSR row in its own order, each added to the sum from 0.0, as :func:`_sums_csr` adds them: the same
    rounding."""
    o0 = o[0]
    o1 = o[1]
    o2 = o[2]
    o3 = o[3] if m == 5 else o0
    o4 = o[4] if m == 5 else o0
    for i in range(np.uint64(lo), np.uint64(hi)):
        k = i - np.uint64(lo)
        sx = 0.0
        sy = 0.0
        st = 0.0
        sx += G[0, 0, i] * X[0, i + o0]
        sy += G[0, 1, i] * X[1, i + o0]
        st += G[0, 2, i] * X[2, i + o0]
        sx += G[1, 0, i] * X[0, i + o1]
        sy += G[1, 1, i] * X[1, i + o1]
        st += G[1, 2, i] * X[2, i + o1]
        sx += G[2, 0, i] * X[0, i + o2]
        sy += G[2, 1, i] * X[1, i + o2]
        st += G[2, 2, i] * X[2, i + o2]
        if m == 5:
            sx += G[3, 0, i] * X[0, i + o3]
            sy += G[3, 1, i] * X[1, i + o3]
            st += G[3, 2, i] * X[2, i + o3]
            sx += G[4, 0, i] * X[0, i + o4]
            sy += G[4, 1, i] * X[1, i + o4]
            st += G[4, 2, i] * X[2, i + o4]
        SB[row, k] = sx
        SB[row + 1, k] = sy
        SB[row + 2, k] = st


@njit_inline
def law_update_rows(
    lo: int, hi: int, stage: int, hold: bool, dynamic: bool, h: float,
    indptr: np.ndarray, indices: np.ndarray, C: np.ndarray, E: np.ndarray, R: np.ndarray,
    DES: np.ndarray, TRIG: np.ndarray, dyn: np.ndarray, mass: np.ndarray, inertia: np.ndarray,
    Z0: np.ndarray, ZS: np.ndarray, ACC: np.ndarray, HELD: np.ndarray,
    seg: np.ndarray, kind: np.ndarray, o3: np.ndarray, G3: np.ndarray, o5: np.ndarray, G5: np.ndarray,
    SB: np.ndarray,
) -> None:
    """The law's pass of robots lo..hi-1: the coupled sums over their rows of (18)-(20), the law (16) or
    (36) with the model (10) or (29), and RK4 stage ``stage``'s update, strip by strip (:data:`STRIP`
    robots, the buffer ``SB`` (13, STRIP)): :func:`_sums_csr` or, for a run of stencil rows
    (:mod:`vsform.engine.stencil`; run r is robots seg[r]..seg[r+1]-1 of kind ``kind[r]``),
    :func:`_sums_stencil` (of the errors, and dynamic of the rates); then :func:`_law_strip` and :func:`_update_strip`.

    Same operations as :func:`coupled`, :func:`kinematic_law` / :func:`dynamic_law` and the stage update
    of :func:`rk4_block` (and of the numpy path), in the same order for every robot, whatever the runs
    and strips: a float stored and read back is the same float. ``ZS`` holds this stage's state on entry
    (stages 1-3) and the next stage's state on exit; only robot i's own entries are read before they are
    written."""
    src = Z0 if stage == 0 else ZS
    k_state = Z0.shape[0]
    r = np.searchsorted(seg, lo, side="right") - 1
    n_runs = kind.size
    while r < n_runs and seg[r] < hi:
        x = max(seg[r], lo)
        y = min(seg[r + 1], hi)
        kr = kind[r]
        while x < y:
            z = min(x + STRIP, y)
            if kr == ROWS_STENCIL3:
                _sums_stencil(x, z, 3, o3, G3, E, SB, 0)
                if dynamic:
                    _sums_stencil(x, z, 3, o3, G3, R, SB, 3)
            elif kr == ROWS_STENCIL5:
                _sums_stencil(x, z, 5, o5, G5, E, SB, 0)
                if dynamic:
                    _sums_stencil(x, z, 5, o5, G5, R, SB, 3)
            elif dynamic:
                _sums_csr(x, z, True, indptr, indices, C, E, R, SB)
            else:
                _sums_csr(x, z, False, indptr, indices, C, E, R, SB)
            if dynamic:
                _law_strip(x, z, True, src, E, DES, TRIG, dyn, mass, inertia, SB)
            else:
                _law_strip(x, z, False, src, E, DES, TRIG, dyn, mass, inertia, SB)
            _update_strip(x, z, stage, hold, k_state, h, SB, Z0, ZS, ACC, HELD)
            x = z
        r += 1


@njit_inline
def law_update_block(
    lo: int, hi: int, stage: int, hold: bool, dynamic: bool, h: float,
    indptr: np.ndarray, indices: np.ndarray, C: np.ndarray, E: np.ndarray, R: np.ndarray,
    DES: np.ndarray, TRIG: np.ndarray, dyn: np.ndarray, mass: np.ndarray, inertia: np.ndarray,
    Z0: np.ndarray, ZS: np.ndarray, ACC: np.ndarray, HELD: np.ndarray,
) -> None:
    """:func:`law_update_rows` of robots lo..hi-1 with every row through the CSR loop (a buffer of its own)."""
    n = Z0.shape[1]
    law_update_rows(lo, hi, stage, hold, dynamic, h, indptr, indices, C, E, R, DES, TRIG, dyn, mass, inertia,
                    Z0, ZS, ACC, HELD, np.array([0, n], dtype=np.int64), np.zeros(1, dtype=np.int64),
                    np.zeros(3, dtype=np.uint64), np.zeros((3, 3, 0)), np.zeros(5, dtype=np.uint64),
                    np.zeros((5, 3, 0)), np.zeros((13, STRIP)))


@njit
def law_and_update(
    stage: int, hold: bool, dynamic: bool, h: float,
    indptr: np.ndarray, indices: np.ndarray, C: np.ndarray, E: np.ndarray, R: np.ndarray,
    DES: np.ndarray, TRIG: np.ndarray, dyn: np.ndarray, mass: np.ndarray, inertia: np.ndarray,
    Z0: np.ndarray, ZS: np.ndarray, ACC: np.ndarray, HELD: np.ndarray,
) -> None:
    """:func:`law_update_block` of all robots."""
    law_update_block(0, E.shape[1], stage, hold, dynamic, h, indptr, indices, C, E, R, DES, TRIG, dyn, mass,
                     inertia, Z0, ZS, ACC, HELD)


@njit_inline
def first_singular(DES: np.ndarray, min_speed: float, lo: int, hi: int) -> int:
    """Index of the first robot of lo..hi-1 whose desired speed is below ``min_speed`` or not finite, else -1."""
    for i in range(lo, hi):
        if not DES[0, i] >= min_speed:
            return i
    return -1


@njit
def _errors_part(
    lo: int, hi: int, sig: np.ndarray, P: np.ndarray, const_place: bool, Z: np.ndarray, dynamic: bool,
    phi_ref: np.ndarray, phi_out: np.ndarray, DES: np.ndarray, TRIG: np.ndarray, E: np.ndarray, R: np.ndarray,
    min_speed: float, X: np.ndarray, reuse: bool,
) -> int:
    """:func:`errors_block` of robots lo..hi-1, then :func:`first_singular` of them. (The passes of
    :func:`_member_steps` are functions of their own, not inlined: inside numba's parallel regions an
    inlined loop is not vectorised, a called function keeps its own SIMD code.)"""
    errors_block(lo, hi, sig, P, const_place, Z, dynamic, phi_ref, phi_out, DES, TRIG, E, R, X, reuse)
    return first_singular(DES, min_speed, lo, hi)


@njit
def _law_part(
    lo: int, hi: int, stage: int, hold: bool, dynamic: bool, h: float,
    indptr: np.ndarray, indices: np.ndarray, C: np.ndarray, E: np.ndarray, R: np.ndarray,
    DES: np.ndarray, TRIG: np.ndarray, dyn: np.ndarray, mass: np.ndarray, inertia: np.ndarray,
    Z0: np.ndarray, ZS: np.ndarray, ACC: np.ndarray, HELD: np.ndarray, D: np.ndarray,
    copy_phase: bool, PH: np.ndarray, PH_new: np.ndarray, write_out: bool, out_row: np.ndarray,
    seg: np.ndarray, kind: np.ndarray, o3: np.ndarray, G3: np.ndarray, o5: np.ndarray, G5: np.ndarray,
    SB: np.ndarray,
) -> None:
    """The law's pass of robots lo..hi-1 (:func:`law_update_rows`, or :func:`held_block` for the stages
    1-3 of a held law), phi taken over and the output row written where due."""
    if stage == 0 or not hold:
        law_update_rows(lo, hi, stage, hold, dynamic, h, indptr, indices, C, E, R, DES, TRIG, dyn, mass, inertia,
                        Z0, ZS, ACC, HELD, seg, kind, o3, G3, o5, G5, SB)
    else:
        held_block(lo, hi, stage, h, Z0, ZS, ACC, HELD, dynamic, mass, inertia, D)
    if copy_phase:
        for i in range(lo, hi):
            PH[i] = PH_new[i]
    if write_out:
        for i in range(lo, hi):
            for c in range(Z0.shape[0]):
                out_row[i, c] = Z0[c, i]


def _member_steps(
    n_parts: int, b: int, n_steps: int, step0: int, h: float, every: int, out_base: int,
    sig: np.ndarray, place: np.ndarray, place_varies: bool, form_of: np.ndarray,
    indptr: np.ndarray, indices: np.ndarray, coupling: np.ndarray,
    dyn: np.ndarray, mass: np.ndarray, inertia: np.ndarray,
    dynamic: bool, hold: bool, min_speed: float,
    z: np.ndarray, phi: np.ndarray, out: np.ndarray, status: np.ndarray, status_info: np.ndarray,
    Z0: np.ndarray, ZS: np.ndarray, ACC: np.ndarray, D: np.ndarray, E: np.ndarray, R: np.ndarray,
    E2: np.ndarray, R2: np.ndarray, DES: np.ndarray, TRIG: np.ndarray, HELD: np.ndarray, PH: np.ndarray,
    PH_new: np.ndarray, BAD: np.ndarray, X: np.ndarray, rows: tuple, SB: np.ndarray,
) -> None:
    """``n_steps`` RK4 steps of member b (see :func:`rk4_block`), its robots cut into ``n_parts`` contiguous
    parts (``prange``: the parts run on threads when this is compiled parallel, :data:`member_steps_parallel`;
    one part and a plain loop in :data:`member_steps`).

    One pass over the robots per RK4 stage: the coupling sums, the law, the model and the stage's update
    of robot i (:func:`law_update_block`), then -- robot i's next state is all they need -- the desired
    motion and errors of the next stage (:func:`errors_block`) into a second error buffer, since the
    sums of the robots after i still read this stage's errors. The desired motion is computed at stages 1
    and 3 and reused at stages 2 and 0 (the same stage times; :func:`errors_block`). The buffers swap
    between passes; a pass is one parallel region, its end the only synchronisation.

    Each robot's numbers are computed by the same operations in the same order whatever the parts: a
    pass writes its robots' own entries only, the sums read the errors of the finished pass before, and
    nothing is summed across robots; so the result is bit for bit the same for any number of parts and
    threads (and the same as the unfused passes of :func:`errors_stage` then :func:`law_and_update`).
    The work arrays (K, N) etc. are the caller's; ``SB`` (n_parts, 13, :data:`STRIP`) the strips' buffers.
    ``rows``: the runs of rows (:func:`vsform.engine.stencil.row_runs`; :func:`csr_rows` for CSR alone).
    """
    seg, kind, o3, G3_all, o5, G5_all = rows
    G3 = G3_all[b]
    G5 = G5_all[b]
    n = z.shape[1]
    k_state = z.shape[2]
    t0 = step0 * h
    g = form_of[b]
    C = coupling[b]
    dyn_b = dyn[b]
    mass_b = mass[b]
    inertia_b = inertia[b]
    for i in range(n):
        for c in range(k_state):
            Z0[c, i] = z[b, i, c]
        PH[i] = phi[b, i]
    # Errors of stage 0 of the first step.
    P = place[g, 0]
    sg = sig[g, 0]
    for p in prange(n_parts):
        lo = (p * n) // n_parts
        hi = ((p + 1) * n) // n_parts
        BAD[p] = _errors_part(lo, hi, sg, P, not place_varies, Z0, dynamic, PH, PH_new, DES, TRIG, E, R, min_speed,
                              X, False)
    bad = -1
    for p in range(n_parts):
        if BAD[p] >= 0:
            bad = BAD[p]
            break
    if bad >= 0:
        status[b] = 1
        status_info[b, 0] = t0
        status_info[b, 1] = bad
    Ec, Rc, En, Rn = E, R, E2, R2
    failed = bad >= 0
    for s in range(n_steps):
        if failed:
            break
        gs = step0 + s + 1
        write_out = gs % every == 0
        out_row = out[min(max(0, gs // every - out_base), max(0, out.shape[0] - 1)), b]  # used where write_out
        for stage in range(4):
            copy_phase = stage == 3 if not hold else stage == 0
            # The stage whose errors this pass computes: the next one, where the law is evaluated there.
            if stage < 3:
                nxt, s_nxt = stage + 1, s
            else:
                nxt, s_nxt = 0, s + 1
            next_errors = (not hold or nxt == 0) and s_nxt < n_steps
            # Stage 2 is at stage 1's time, stage 0 at the last step's stage-3 time: the same desired motion.
            reuse = not hold and (nxt == 2 or nxt == 0)
            ts = 2 * s_nxt + STAGE_HALF_STEPS[nxt]
            P = place[g, ts if place_varies else 0]
            sg = sig[g, ts if next_errors else 0]
            src = ZS if nxt > 0 else Z0
            write_now = stage == 3 and write_out
            for p in prange(n_parts):
                lo = (p * n) // n_parts
                hi = ((p + 1) * n) // n_parts
                _law_part(lo, hi, stage, hold, dynamic, h, indptr, indices, C, Ec, Rc, DES, TRIG, dyn_b, mass_b,
                          inertia_b, Z0, ZS, ACC, HELD, D, copy_phase, PH, PH_new, write_now, out_row,
                          seg, kind, o3, G3, o5, G5, SB[p])
                if next_errors:
                    BAD[p] = _errors_part(lo, hi, sg, P, not place_varies, src, dynamic, PH, PH_new, DES, TRIG, En, Rn,
                                          min_speed, X, reuse)
            if next_errors:
                bad = -1
                for p in range(n_parts):
                    if BAD[p] >= 0:
                        bad = BAD[p]
                        break
                if bad >= 0:
                    status[b] = 1
                    status_info[b, 0] = t0 + (s_nxt + 0.5 * STAGE_HALF_STEPS[nxt]) * h
                    status_info[b, 1] = bad
                    failed = True
                    break
                Ec, En = En, Ec
                Rc, Rn = Rn, Rc
    for i in range(n):
        for c in range(k_state):
            z[b, i, c] = Z0[c, i]
        phi[b, i] = PH[i]


def twin(func: Callable, suffix: str) -> Callable:
    """A second function object of ``func``'s code under another name (``name + suffix``), for a second
    compilation of it with other flags. numba's on-disk cache keys a compiled function by its name, line,
    signature and bytecode but not by its flags: ``njit(f)`` and ``njit(parallel=True)(f)`` would share
    one cache entry, and a fresh process would load whichever was saved last for both (a serial kernel
    running parallel regions at every pass, or a parallel one on one thread)."""
    g = types.FunctionType(func.__code__, func.__globals__, func.__name__ + suffix, func.__defaults__,
                           func.__closure__)
    g.__qualname__ = func.__qualname__ + suffix
    g.__module__ = func.__module__
    g.__doc__ = func.__doc__
    return g


#: :func:`_member_steps` compiled serial (``prange`` is ``range``; one part) and parallel (the parts on
#: threads), as two functions so that they are cached apart (:func:`twin`).
member_steps = njit(_member_steps)
member_steps_parallel = njit_parallel(twin(_member_steps, "_parallel"))


def csr_rows(n_members: int, n_robots: int) -> tuple:
    """The ``rows`` argument of the kernels for CSR rows alone: one run of every robot (see
    :func:`vsform.engine.stencil.row_runs` for runs of stencil rows)."""
    return (np.array([0, n_robots], dtype=np.int64), np.array([ROWS_CSR], dtype=np.int64),
            np.zeros(3, dtype=np.uint64), np.zeros((n_members, 3, 3, 0)), np.zeros(5, dtype=np.uint64),
            np.zeros((n_members, 5, 3, 0)))


@njit_inline
def _work(k_state: int, n: int, n_parts: int) -> tuple:
    return (np.empty((k_state, n)), np.empty((k_state, n)), np.empty((k_state, n)), np.empty((k_state, n)),
            np.empty((3, n)), np.zeros((3, n)), np.empty((3, n)), np.zeros((3, n)), np.empty((4, n)),
            np.empty((2, n)), np.empty((2, n)), np.empty(n), np.empty(n), np.empty(n_parts, dtype=np.int64),
            np.empty((3, n)), np.zeros((n_parts, 13, STRIP)))


@njit
def rk4_block(
    n_steps: int, step0: int, h: float, every: int, out_base: int,
    sig: np.ndarray, place: np.ndarray, place_varies: bool, form_of: np.ndarray,
    indptr: np.ndarray, indices: np.ndarray, coupling: np.ndarray,
    dyn: np.ndarray, mass: np.ndarray, inertia: np.ndarray,
    dynamic: bool, hold: bool, min_speed: float,
    z: np.ndarray, phi: np.ndarray, out: np.ndarray, status: np.ndarray, status_info: np.ndarray, rows: tuple,
) -> None:
    """Advance every member of an ensemble by ``n_steps`` classical RK4 steps of size ``h``, one thread.

    The law is evaluated at every stage (the continuous closed loop; order 4) or, with ``hold``, once
    per step and held over it (a sampled-data controller with period h; RK4 of the plant).
    After global step g = step0 + s + 1 with g % every == 0 the state is written to
    ``out[g // every - out_base, b]``. A member whose desired speed vanishes stops: status[b] = 1,
    status_info[b] = (time, robot).
    """
    n_members, n, k_state = z.shape
    Z0, ZS, ACC, D, E, R, E2, R2, DES, TRIG, HELD, PH, PH_new, BAD, X, SB = _work(k_state, n, 1)
    for b in range(n_members):
        if status[b] != 0:
            continue
        member_steps(1, b, n_steps, step0, h, every, out_base, sig, place, place_varies, form_of, indptr, indices,
                     coupling, dyn, mass, inertia, dynamic, hold, min_speed, z, phi, out, status, status_info,
                     Z0, ZS, ACC, D, E, R, E2, R2, DES, TRIG, HELD, PH, PH_new, BAD, X, rows, SB)


@njit
def rk4_block_robots(
    n_parts: int, n_steps: int, step0: int, h: float, every: int, out_base: int,
    sig: np.ndarray, place: np.ndarray, place_varies: bool, form_of: np.ndarray,
    indptr: np.ndarray, indices: np.ndarray, coupling: np.ndarray,
    dyn: np.ndarray, mass: np.ndarray, inertia: np.ndarray,
    dynamic: bool, hold: bool, min_speed: float,
    z: np.ndarray, phi: np.ndarray, out: np.ndarray, status: np.ndarray, status_info: np.ndarray, rows: tuple,
) -> None:
    """:func:`rk4_block` with each member's robots split into ``n_parts`` parts run on the threads
    (big formations; members one after the other). Bit for bit :func:`rk4_block`."""
    n_members, n, k_state = z.shape
    Z0, ZS, ACC, D, E, R, E2, R2, DES, TRIG, HELD, PH, PH_new, BAD, X, SB = _work(k_state, n, n_parts)
    for b in range(n_members):
        if status[b] != 0:
            continue
        member_steps_parallel(n_parts, b, n_steps, step0, h, every, out_base, sig, place, place_varies, form_of,
                              indptr, indices, coupling, dyn, mass, inertia, dynamic, hold, min_speed, z, phi, out,
                              status, status_info, Z0, ZS, ACC, D, E, R, E2, R2, DES, TRIG, HELD, PH, PH_new, BAD, X,
                              rows, SB)


@njit_parallel
def rk4_block_members(
    n_parts: int, n_steps: int, step0: int, h: float, every: int, out_base: int,
    sig: np.ndarray, place: np.ndarray, place_varies: bool, form_of: np.ndarray,
    indptr: np.ndarray, indices: np.ndarray, coupling: np.ndarray,
    dyn: np.ndarray, mass: np.ndarray, inertia: np.ndarray,
    dynamic: bool, hold: bool, min_speed: float,
    z: np.ndarray, phi: np.ndarray, out: np.ndarray, status: np.ndarray, status_info: np.ndarray, rows: tuple,
) -> None:
    """:func:`rk4_block` with the members split into ``n_parts`` contiguous parts run on the threads
    (ensembles; each member on one thread, with work arrays of its part's own). Members do not
    interact, so this is bit for bit :func:`rk4_block`."""
    n_members, n, k_state = z.shape
    for p in prange(n_parts):
        Z0, ZS, ACC, D, E, R, E2, R2, DES, TRIG, HELD, PH, PH_new, BAD, X, SB = _work(k_state, n, 1)
        for b in range((p * n_members) // n_parts, ((p + 1) * n_members) // n_parts):
            if status[b] != 0:
                continue
            member_steps(1, b, n_steps, step0, h, every, out_base, sig, place, place_varies, form_of, indptr,
                         indices, coupling, dyn, mass, inertia, dynamic, hold, min_speed, z, phi, out, status,
                         status_info, Z0, ZS, ACC, D, E, R, E2, R2, DES, TRIG, HELD, PH, PH_new, BAD, X, rows, SB)
