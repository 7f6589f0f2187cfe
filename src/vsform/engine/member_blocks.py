"""Ensembles of small formations with the inner loop across members (issue 15, item 4).

:mod:`.kernels` advances one member at a time and loops over its robots: for the paper's triangle that
inner loop has three iterations, too short for SIMD and dominated by its own overhead. Here members of an
ensemble are cut into *blocks* of at most :data:`WIDTH` members of one formation (the same virtual centre
and places, :attr:`Ensemble.form_of`) and laid out structure-of-arrays, ``state[k][robot][member]``; every
loop that does arithmetic runs across the members of a block, contiguous in memory, and vectorises.

The members of a block share what depends on the formation alone: the desired motion (12)-(13) of robot i
at a stage time -- position, the atan2 of its heading, v_d, omega_d and their rates -- is the same pure
function of the same inputs for each of them, so it is computed once per robot and block (once instead of
once per member: a large part of the per-robot work of the one-member kernel) and each member continues
its own phase from it. Everything that depends on a member -- the phase continuation, sincos of its
heading, its errors (14) and rates (15)/(33), the coupling sums over the shared CSR rows of (18)-(20) with
its own gains, the law (16)/(36), the model (10)/(29) and the RK4 update -- is computed per member by the
calls of :mod:`.kernels`, in the same order, with the neighbours' terms added in the same order.

**Bit for bit.** Each member's numbers are the same operations on the same operands as in
:func:`.kernels.rk4_block` (IEEE arithmetic without reassociation or contraction, scalar or SIMD alike), so
the results are identical to the one-member layout for every member (``tests/test_engine_members.py``),
and for any number of threads (blocks are independent; a thread takes a contiguous range of them).

Layouts (B members, N robots, K = 3 or 5 states, W = block width): work arrays (K, N, W), (3, N, W), ...;
the coupling entries of a block (3, nnz, W); per-robot desired motion (4, N) (shared by the block).
"""

from __future__ import annotations

import math

import numpy as np

from vsform.core import arith
from vsform.engine._jit import njit, njit_inline, njit_parallel, prange
from vsform.engine.fastmath import sincos
from vsform.engine.kernels import CORE_ARITHMETIC, STAGE_HALF_STEPS, TWO_PI, desired_robot, twin

__all__ = ["WIDTH", "blocks_of", "rk4_blocks", "rk4_blocks_parallel", "width_for"]

assert CORE_ARITHMETIC  # the core's arithmetic is registered with numba (imported for that effect)

#: Most and least members per block (the inner loops' trip count), and the bytes of a block's working
#: set that :func:`width_for` aims at. Measured (docs/performance.md, 'Ensembles of small formations'):
#: the time per robot-step falls with the width as a block's fixed costs per robot and stage (the shared
#: desired motion, the loops' set-up) spread over more members -- 16 members: 100-120 ns, 64: 40 ns,
#: 256: 31 ns at N = 3-32 -- until the block leaves the L2 cache (N = 100: 41 ns at 64, 54 at 256).
WIDTH = 256
MIN_WIDTH = 32
BLOCK_BYTES = 4 * 2**20

#: Bytes of work arrays per robot and member of a block (states, errors, rates, their second buffers,
#: trigonometry, held inputs, phases, dynamic gains, masses; about 40 float64), besides the coupling entries.
BYTES_PER_ROBOT_MEMBER = 40 * 8


def width_for(n_robots: int, nnz: int) -> int:
    """The block width for formations of ``n_robots`` robots and ``nnz`` CSR entries: the largest power of
    two from :data:`MIN_WIDTH` to :data:`WIDTH` whose block fits :data:`BLOCK_BYTES`."""
    per_member = n_robots * BYTES_PER_ROBOT_MEMBER + nnz * 3 * 8
    w = WIDTH
    while w > MIN_WIDTH and w * per_member > BLOCK_BYTES:
        w //= 2
    return w


def blocks_of(form_of: np.ndarray, live: np.ndarray, width: int) -> tuple[np.ndarray, np.ndarray]:
    """Blocks of the ``live`` members (indices, increasing): members of one formation together, in order,
    cut into blocks of at most ``width``. Returns (ptr (n_blocks + 1,), members (n_live,)), block k being
    ``members[ptr[k]:ptr[k + 1]]``."""
    live = np.asarray(live, dtype=np.int64)
    members = live[np.argsort(form_of[live], kind="stable")]
    g = form_of[members]
    ptr = [0]
    start = 0
    for k in range(1, members.size + 1):
        if k == members.size or g[k] != g[start] or k - start == width:
            ptr.append(k)
            start = k
    return np.asarray(ptr, dtype=np.int64), members


@njit_inline
def _errors_pass(
    nb: int, sg: np.ndarray, P: np.ndarray, const_place: bool, dynamic: bool, Z: np.ndarray,
    PH: np.ndarray, PHN: np.ndarray, DES: np.ndarray, TRIG: np.ndarray, E: np.ndarray, R: np.ndarray,
    min_speed: float,
) -> int:
    """Desired motion (12)-(13) once per robot, then per member: phase, errors (14), rates (15)/(33)
    (:func:`.kernels.errors_block`'s operations). Returns the first robot whose v_d is below
    ``min_speed`` or not finite (:func:`.kernels.first_singular`), else -1.

    (Every array is indexed in full, ``E[0, i, q]``, never through a row view ``E[0, i]``: each view is a
    new array whose reference count numba changes atomically, about a microsecond per robot and stage in
    all -- more than the arithmetic of a block of 16 members.)"""
    vx, vy, vdx, vdy, vddx, vddy, vdddx, vdddy = sg[0], sg[1], sg[2], sg[3], sg[4], sg[5], sg[6], sg[7]
    th_vc, w, dw, ddw, c_vc, s_vc, ux, uy = sg[8], sg[9], sg[10], sg[11], sg[12], sg[13], sg[14], sg[15]
    n = Z.shape[1]
    bad = -1
    for i in range(n):
        if const_place:
            x_d, y_d, phi0, v_d, w_d, dv_d, dw_d = desired_robot(
                vx, vy, vdx, vdy, vddx, vddy, vdddx, vdddy, w, dw, ddw, c_vc, s_vc, ux, uy,
                P[0, i], P[1, i], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, dynamic,
            )
        else:
            x_d, y_d, phi0, v_d, w_d, dv_d, dw_d = desired_robot(
                vx, vy, vdx, vdy, vddx, vddy, vdddx, vdddy, w, dw, ddw, c_vc, s_vc, ux, uy,
                P[0, i], P[1, i], P[2, i], P[3, i], P[4, i], P[5, i], P[6, i], P[7, i], dynamic,
            )
        DES[0, i] = v_d
        DES[1, i] = w_d
        DES[2, i] = dv_d
        DES[3, i] = dw_d
        if bad < 0 and not v_d >= min_speed:
            bad = i
        for q in range(nb):
            phi = phi0 + TWO_PI * math.floor((PH[i, q] - phi0) / TWO_PI + 0.5)
            PHN[i, q] = phi
            th = Z[2, i, q]
            s, c = sincos(th)
            E[0, i, q], E[1, i, q], E[2, i, q] = arith.body_error(x_d, y_d, th_vc + phi, Z[0, i, q], Z[1, i, q],
                                                                   th, c, s)
            TRIG[0, i, q] = s
            TRIG[1, i, q] = c
        if dynamic:
            for q in range(nb):
                se, ce = sincos(E[2, i, q])
                R[0, i, q], R[1, i, q], R[2, i, q] = arith.error_rate(E[0, i, q], E[1, i, q], ce, se, Z[3, i, q],
                                                                      Z[4, i, q], v_d, w_d)
    return bad


@njit_inline
def _sums(nb: int, i: int, dynamic: bool, indptr: np.ndarray, indices: np.ndarray, CB: np.ndarray, E: np.ndarray,
          R: np.ndarray, S: np.ndarray) -> None:
    """Coupling sums of robot i over its CSR row, per member, into S (6, W): sx = 0.0, then sx += C E_j in
    the row's order, as :func:`.kernels.law_update_block` (the first term is added to 0.0, not stored:
    the same rounding, and -0.0 becomes 0.0 as there)."""
    lo, hi = indptr[i], indptr[i + 1]
    if hi == lo:  # no row entries (the engine's rows hold the diagonal; for completeness): sums are 0.0
        for q in range(nb):
            for r in range(6):
                S[r, q] = 0.0
    for k in range(lo, hi):
        j = indices[k]
        if k == lo:
            for q in range(nb):
                S[0, q] = 0.0 + CB[0, k, q] * E[0, j, q]
                S[1, q] = 0.0 + CB[1, k, q] * E[1, j, q]
                S[2, q] = 0.0 + CB[2, k, q] * E[2, j, q]
        else:
            for q in range(nb):
                S[0, q] += CB[0, k, q] * E[0, j, q]
                S[1, q] += CB[1, k, q] * E[1, j, q]
                S[2, q] += CB[2, k, q] * E[2, j, q]
        if dynamic:
            if k == lo:
                for q in range(nb):
                    S[3, q] = 0.0 + CB[0, k, q] * R[0, j, q]
                    S[4, q] = 0.0 + CB[1, k, q] * R[1, j, q]
                    S[5, q] = 0.0 + CB[2, k, q] * R[2, j, q]
            else:
                for q in range(nb):
                    S[3, q] += CB[0, k, q] * R[0, j, q]
                    S[4, q] += CB[1, k, q] * R[1, j, q]
                    S[5, q] += CB[2, k, q] * R[2, j, q]


@njit_inline
def _law_robot(
    nb: int, i: int, kind: int, dynamic: bool, half: float, a: float, sixth: float, E: np.ndarray,
    DES: np.ndarray, TRIG: np.ndarray, DYN: np.ndarray, MS: np.ndarray, IN: np.ndarray, src: np.ndarray,
    Z0: np.ndarray, ZS: np.ndarray, ACC: np.ndarray, HELD: np.ndarray, S: np.ndarray,
) -> None:
    """The law (16)/(36), the model (10)/(29) and the RK4 update of robot i, one loop across the members.
    ``kind`` (a literal at each call, so that the compiler folds it): 0 stage 0, 1 stages 1-2 (``a`` the
    stage's factor), 3 stage 3. ``src``: this stage's state (Z0 at stage 0, else ZS)."""
    v_d = DES[0, i]
    w_d = DES[1, i]
    if dynamic:
        dv_d = DES[2, i]
        dw_d = DES[3, i]
        for q in range(nb):
            v = src[3, i, q]
            w = src[4, i, q]
            m = MS[i, q]
            J = IN[i, q]
            _, _, force, torque = arith.dynamic_formation_law(
                v_d, w_d, dv_d, dw_d, S[0, q], S[1, q], S[2, q], S[3, q], S[4, q], S[5, q], E[0, i, q], v, w,
                DYN[0, i, q], DYN[1, i, q], DYN[2, i, q], m, J)
            d0 = v * TRIG[1, i, q]
            d1 = v * TRIG[0, i, q]
            d2 = w
            d3 = force / m
            d4 = torque / J
            HELD[0, i, q] = force
            HELD[1, i, q] = torque
            if kind == 0:
                ACC[0, i, q] = d0
                ACC[1, i, q] = d1
                ACC[2, i, q] = d2
                ACC[3, i, q] = d3
                ACC[4, i, q] = d4
                ZS[0, i, q] = Z0[0, i, q] + half * d0
                ZS[1, i, q] = Z0[1, i, q] + half * d1
                ZS[2, i, q] = Z0[2, i, q] + half * d2
                ZS[3, i, q] = Z0[3, i, q] + half * d3
                ZS[4, i, q] = Z0[4, i, q] + half * d4
            elif kind == 1:
                ACC[0, i, q] = ACC[0, i, q] + 2.0 * d0
                ACC[1, i, q] = ACC[1, i, q] + 2.0 * d1
                ACC[2, i, q] = ACC[2, i, q] + 2.0 * d2
                ACC[3, i, q] = ACC[3, i, q] + 2.0 * d3
                ACC[4, i, q] = ACC[4, i, q] + 2.0 * d4
                ZS[0, i, q] = Z0[0, i, q] + a * d0
                ZS[1, i, q] = Z0[1, i, q] + a * d1
                ZS[2, i, q] = Z0[2, i, q] + a * d2
                ZS[3, i, q] = Z0[3, i, q] + a * d3
                ZS[4, i, q] = Z0[4, i, q] + a * d4
            else:
                Z0[0, i, q] = Z0[0, i, q] + sixth * (ACC[0, i, q] + d0)
                Z0[1, i, q] = Z0[1, i, q] + sixth * (ACC[1, i, q] + d1)
                Z0[2, i, q] = Z0[2, i, q] + sixth * (ACC[2, i, q] + d2)
                Z0[3, i, q] = Z0[3, i, q] + sixth * (ACC[3, i, q] + d3)
                Z0[4, i, q] = Z0[4, i, q] + sixth * (ACC[4, i, q] + d4)
    else:
        for q in range(nb):
            v, w = arith.formation_velocities(v_d, w_d, S[0, q], S[1, q], S[2, q])
            d0 = v * TRIG[1, i, q]
            d1 = v * TRIG[0, i, q]
            d2 = w
            HELD[0, i, q] = v
            HELD[1, i, q] = w
            if kind == 0:
                ACC[0, i, q] = d0
                ACC[1, i, q] = d1
                ACC[2, i, q] = d2
                ZS[0, i, q] = Z0[0, i, q] + half * d0
                ZS[1, i, q] = Z0[1, i, q] + half * d1
                ZS[2, i, q] = Z0[2, i, q] + half * d2
            elif kind == 1:
                ACC[0, i, q] = ACC[0, i, q] + 2.0 * d0
                ACC[1, i, q] = ACC[1, i, q] + 2.0 * d1
                ACC[2, i, q] = ACC[2, i, q] + 2.0 * d2
                ZS[0, i, q] = Z0[0, i, q] + a * d0
                ZS[1, i, q] = Z0[1, i, q] + a * d1
                ZS[2, i, q] = Z0[2, i, q] + a * d2
            else:
                Z0[0, i, q] = Z0[0, i, q] + sixth * (ACC[0, i, q] + d0)
                Z0[1, i, q] = Z0[1, i, q] + sixth * (ACC[1, i, q] + d1)
                Z0[2, i, q] = Z0[2, i, q] + sixth * (ACC[2, i, q] + d2)


@njit_inline
def _law_pass(
    nb: int, stage: int, dynamic: bool, h: float, indptr: np.ndarray, indices: np.ndarray,
    CB: np.ndarray, E: np.ndarray, R: np.ndarray, DES: np.ndarray, TRIG: np.ndarray, DYN: np.ndarray,
    MS: np.ndarray, IN: np.ndarray, Z0: np.ndarray, ZS: np.ndarray, ACC: np.ndarray, HELD: np.ndarray,
    S: np.ndarray,
) -> None:
    """Coupling sums over the CSR rows, the law (16)/(36), the model (10)/(29) and RK4 stage ``stage``'s
    update, per member (:func:`.kernels.law_update_block`'s operations; the inputs to hold are always
    written). ``ZS`` holds this stage's state on entry (stages 1-3) and the next stage's state on exit."""
    half = 0.5 * h
    sixth = h / 6.0
    a = half if stage < 2 else h
    n = Z0.shape[1]
    src = Z0 if stage == 0 else ZS
    for i in range(n):
        _sums(nb, i, dynamic, indptr, indices, CB, E, R, S)
        if dynamic:
            if stage == 0:
                _law_robot(nb, i, 0, True, half, a, sixth, E, DES, TRIG, DYN, MS, IN, src, Z0, ZS, ACC, HELD, S)
            elif stage < 3:
                _law_robot(nb, i, 1, True, half, a, sixth, E, DES, TRIG, DYN, MS, IN, src, Z0, ZS, ACC, HELD, S)
            else:
                _law_robot(nb, i, 3, True, half, a, sixth, E, DES, TRIG, DYN, MS, IN, src, Z0, ZS, ACC, HELD, S)
        else:
            if stage == 0:
                _law_robot(nb, i, 0, False, half, a, sixth, E, DES, TRIG, DYN, MS, IN, src, Z0, ZS, ACC, HELD, S)
            elif stage < 3:
                _law_robot(nb, i, 1, False, half, a, sixth, E, DES, TRIG, DYN, MS, IN, src, Z0, ZS, ACC, HELD, S)
            else:
                _law_robot(nb, i, 3, False, half, a, sixth, E, DES, TRIG, DYN, MS, IN, src, Z0, ZS, ACC, HELD, S)


@njit_inline
def _held_pass(
    nb: int, stage: int, dynamic: bool, h: float, Z0: np.ndarray, ZS: np.ndarray, ACC: np.ndarray,
    HELD: np.ndarray, MS: np.ndarray, IN: np.ndarray, D: np.ndarray,
) -> None:
    """Stages 1-3 with the law held: the model with stage 0's inputs (:func:`.kernels.held_block`) into
    D (K, W), then the update."""
    n = Z0.shape[1]
    k_state = Z0.shape[0]
    half = 0.5 * h
    a = half if stage < 2 else h
    sixth = h / 6.0
    for i in range(n):
        if dynamic:
            for q in range(nb):
                s, c = sincos(ZS[2, i, q])
                v = ZS[3, i, q]
                D[0, q] = v * c
                D[1, q] = v * s
                D[2, q] = ZS[4, i, q]
                D[3, q] = HELD[0, i, q] / MS[i, q]
                D[4, q] = HELD[1, i, q] / IN[i, q]
        else:
            for q in range(nb):
                s, c = sincos(ZS[2, i, q])
                v = HELD[0, i, q]
                D[0, q] = v * c
                D[1, q] = v * s
                D[2, q] = HELD[1, i, q]
        for c in range(k_state):
            if stage < 3:
                for q in range(nb):
                    ACC[c, i, q] = ACC[c, i, q] + 2.0 * D[c, q]
                    ZS[c, i, q] = Z0[c, i, q] + a * D[c, q]
            else:
                for q in range(nb):
                    Z0[c, i, q] = Z0[c, i, q] + sixth * (ACC[c, i, q] + D[c, q])


@njit
def block_steps(
    members: np.ndarray, g: int, n_steps: int, step0: int, h: float, every: int, out_base: int,
    sig: np.ndarray, place: np.ndarray, place_varies: bool,
    indptr: np.ndarray, indices: np.ndarray, coupling: np.ndarray,
    dyn: np.ndarray, mass: np.ndarray, inertia: np.ndarray,
    dynamic: bool, hold: bool, min_speed: float,
    z: np.ndarray, phi: np.ndarray, out: np.ndarray, status: np.ndarray, status_info: np.ndarray,
    Z0: np.ndarray, ZS: np.ndarray, ACC: np.ndarray, E: np.ndarray, R: np.ndarray, E2: np.ndarray,
    R2: np.ndarray, TRIG: np.ndarray, HELD: np.ndarray, PH: np.ndarray, PHN: np.ndarray, DES: np.ndarray,
    CB: np.ndarray, DYN: np.ndarray, MS: np.ndarray, IN: np.ndarray, S: np.ndarray, D: np.ndarray,
) -> None:
    """``n_steps`` RK4 steps of the members ``members`` (at most W, all of formation g), structure-of-arrays:
    the stages of :func:`.kernels._member_steps` (one part) in the same order, member by member."""
    nb = members.size
    n = z.shape[1]
    k_state = z.shape[2]
    nnz = indices.size
    t0 = step0 * h
    for q in range(nb):
        b = members[q]
        for i in range(n):
            for c in range(k_state):
                Z0[c, i, q] = z[b, i, c]
            PH[i, q] = phi[b, i]
            for c in range(3):
                DYN[c, i, q] = dyn[b, c, i]
            MS[i, q] = mass[b, i]
            IN[i, q] = inertia[b, i]
        for k in range(nnz):
            for c in range(3):
                CB[c, k, q] = coupling[b, c, k]
    bad = _errors_pass(nb, sig[g, 0], place[g, 0], not place_varies, dynamic, Z0, PH, PHN, DES, TRIG, E, R,
                       min_speed)
    failed = False
    if bad >= 0:
        for q in range(nb):
            status[members[q]] = 1
            status_info[members[q], 0] = t0
            status_info[members[q], 1] = bad
        failed = True
    Ec, Rc, En, Rn = E, R, E2, R2
    for s in range(n_steps):
        if failed:
            break
        gs = step0 + s + 1
        write_out = gs % every == 0
        row = min(max(0, gs // every - out_base), max(0, out.shape[0] - 1))
        for stage in range(4):
            copy_phase = stage == 3 if not hold else stage == 0
            if stage < 3:
                nxt, s_nxt = stage + 1, s
            else:
                nxt, s_nxt = 0, s + 1
            next_errors = (not hold or nxt == 0) and s_nxt < n_steps
            if stage == 0 or not hold:
                _law_pass(nb, stage, dynamic, h, indptr, indices, CB, Ec, Rc, DES, TRIG, DYN, MS, IN,
                          Z0, ZS, ACC, HELD, S)
            else:
                _held_pass(nb, stage, dynamic, h, Z0, ZS, ACC, HELD, MS, IN, D)
            if copy_phase:
                for i in range(n):
                    for q in range(nb):
                        PH[i, q] = PHN[i, q]
            if stage == 3 and write_out:
                for q in range(nb):
                    b = members[q]
                    for i in range(n):
                        for c in range(k_state):
                            out[row, b, i, c] = Z0[c, i, q]
            if next_errors:
                ts = 2 * s_nxt + STAGE_HALF_STEPS[nxt]
                P = place[g, ts if place_varies else 0]
                src = ZS if nxt > 0 else Z0
                bad = _errors_pass(nb, sig[g, ts], P, not place_varies, dynamic, src, PH, PHN, DES, TRIG, En, Rn,
                                   min_speed)
                if bad >= 0:
                    for q in range(nb):
                        status[members[q]] = 1
                        status_info[members[q], 0] = t0 + (s_nxt + 0.5 * STAGE_HALF_STEPS[nxt]) * h
                        status_info[members[q], 1] = bad
                    failed = True
                    break
                Ec, En = En, Ec
                Rc, Rn = Rn, Rc
    for q in range(nb):
        b = members[q]
        for i in range(n):
            for c in range(k_state):
                z[b, i, c] = Z0[c, i, q]
            phi[b, i] = PH[i, q]


@njit_inline
def _block_work(k_state: int, n: int, nnz: int, w: int) -> tuple:
    return (np.empty((k_state, n, w)), np.empty((k_state, n, w)), np.empty((k_state, n, w)),
            np.zeros((3, n, w)), np.zeros((3, n, w)), np.zeros((3, n, w)), np.zeros((3, n, w)),
            np.empty((2, n, w)), np.zeros((2, n, w)), np.empty((n, w)), np.empty((n, w)), np.zeros((4, n)),
            np.empty((3, nnz, w)), np.empty((3, n, w)), np.empty((n, w)), np.empty((n, w)),
            np.empty((6, w)), np.zeros((5, w)))


def _rk4_blocks(
    n_parts: int, block_ptr: np.ndarray, block_members: np.ndarray, width: int,
    n_steps: int, step0: int, h: float, every: int, out_base: int,
    sig: np.ndarray, place: np.ndarray, place_varies: bool, form_of: np.ndarray,
    indptr: np.ndarray, indices: np.ndarray, coupling: np.ndarray,
    dyn: np.ndarray, mass: np.ndarray, inertia: np.ndarray,
    dynamic: bool, hold: bool, min_speed: float,
    z: np.ndarray, phi: np.ndarray, out: np.ndarray, status: np.ndarray, status_info: np.ndarray,
) -> None:
    """:func:`.kernels.rk4_block` for the members of the blocks (``block_members[block_ptr[k]:block_ptr[k + 1]]``,
    each of one formation, at most ``width``), structure-of-arrays; the blocks cut into ``n_parts``
    contiguous parts, one per thread (``prange``). Bit for bit :func:`.kernels.rk4_block` for each member."""
    n_blocks = block_ptr.size - 1
    n, k_state = z.shape[1], z.shape[2]
    nnz = indices.size
    for p in prange(n_parts):
        Z0, ZS, ACC, E, R, E2, R2, TRIG, HELD, PH, PHN, DES, CB, DYN, MS, IN, S, D = _block_work(
            k_state, n, nnz, width)
        for blk in range((p * n_blocks) // n_parts, ((p + 1) * n_blocks) // n_parts):
            members = block_members[block_ptr[blk]:block_ptr[blk + 1]]
            block_steps(members, form_of[members[0]], n_steps, step0, h, every, out_base, sig, place,
                        place_varies, indptr, indices, coupling, dyn, mass, inertia, dynamic, hold, min_speed,
                        z, phi, out, status, status_info, Z0, ZS, ACC, E, R, E2, R2, TRIG, HELD, PH, PHN, DES,
                        CB, DYN, MS, IN, S, D)


#: :func:`_rk4_blocks` compiled serial (``prange`` is ``range``) and parallel (the parts on threads), cached
#: apart (:func:`.kernels.twin`).
rk4_blocks = njit(_rk4_blocks)
rk4_blocks_parallel = njit_parallel(twin(_rk4_blocks, "_parallel"))
