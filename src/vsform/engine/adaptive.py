"""The closed loop as one compiled function, for the adaptive solvers of :func:`vsform.sim.integrate.simulate`.

:meth:`vsform.core.closed_loop.System.evaluate` is the reference implementation of the closed loop; it costs
hundreds of microseconds per call on three robots (numpy overhead on tiny arrays), and a stiff paper
case needs tens of thousands of calls. :class:`FusedClosedLoop` computes the same right-hand side --
virtual centre, desired motion (12)-(13), errors (14)/(15), coupling sums (18)-(20), law (16) or (36),
model (10) or (29) -- in one numba call of about a microsecond, and its exact Jacobian (the chain rule
written out; no finite differences) for the implicit solvers.

What differs from the reference, by design:

* a unicycle virtual centre (44) whose heading has a closed form is evaluated by the reference's own
  quadrature (:meth:`~vsform.core.reference.UnicycleReference.quadrature_table`: the panel sums, completed
  by the same 16-node Gauss-Legendre rule); without a closed form, (x_vc, y_vc, theta_vc) are
  integrated as part of the ODE state instead of being read from the reference's dense solution
  (integration error only);
* the reference and shape expressions are evaluated by a register program (:mod:`.program`), the
  trigonometry of the robot loop by :mod:`.fastmath`: rounding only;
* headings theta_di are continued with the formation's own table (the same 2 pi k as the reference).

The tests hold the right-hand side to System.evaluate at 1e-12 and trajectories to the integration error.

The right-hand side calls the engine's kernels, hence the core's arithmetic (:mod:`vsform.core.arith`).
The Jacobian is the one named exception to "each law written once" (DESIGN.md): it is the law's
derivative, the chain rule through (14), (15)/(33), (18)-(20), (16) or (30)-(36) and (10) or (29)
written out by hand, a second text of the law's structure (not of its values). It cannot be derived
from :mod:`vsform.core.arith`: numba has no automatic differentiation, finite differences are not exact,
and the derivatives of (14) and (15) are other expressions than (14) and (15). (The law's own part is
affine in the sums, so its tangents could be had by calling :mod:`vsform.core.arith` with the feed-forward
zeroed; that would cover only that part, and change the Jacobian's rounding.) It is pinned to the
single-source law by tests: against central differences of this right-hand side
(tests/test_engine.py) and of :meth:`System.evaluate <vsform.core.closed_loop.System.evaluate>`, the
numpy evaluation of the same arithmetic (tests/test_law_single_source.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vsform.core import arith
from vsform.core.closed_loop import System
from vsform.core.reference import PathReference, UnicycleReference
from vsform.engine._jit import HAVE_NUMBA, njit, njit_inline, njit_nocache
from vsform.engine.ensemble import csr_pattern, pattern_values
from vsform.engine.fastmath import sincos
from vsform.engine.kernels import TWO_PI, coupled, dynamic_law, errors_stage, kinematic_law
from vsform.engine.program import UnsupportedExpressionError, compile_program, run_program

# Header of the integer parameter block: scalars, then (offset, length) of each packed block.
_H_N, _H_K, _H_NVC, _H_KIND, _H_CLOSED, _H_CONST, _H_DYN, _H_NREG = range(8)
_IBLOCKS = ("indptr", "indices", "code", "outputs", "code_q", "outputs_q")
_FBLOCKS = ("coupling", "dyn", "mass", "inertia", "places", "consts", "grid_f", "table_f", "grid_r", "table_r",
            "misc", "consts_q", "quad", "gauss")
_HEADER = 8 + 2 * (len(_IBLOCKS) + len(_FBLOCKS))
(I_INDPTR, I_INDICES, I_CODE, I_OUT, I_CODE_Q, I_OUT_Q) = (8 + 2 * k for k in range(len(_IBLOCKS)))
(F_C, F_DYN, F_MASS, F_INERTIA, F_PLACES, F_CONSTS, F_GRID_F, F_TABLE_F, F_GRID_R, F_TABLE_R, F_MISC,
 F_CONSTS_Q, F_QUAD, F_GAUSS) = (8 + 2 * len(_IBLOCKS) + 2 * k for k in range(len(_FBLOCKS)))

#: Largest state for which the dense Jacobian is formed (beyond it the solver estimates its own).
MAX_JACOBIAN_STATE = 400


@njit
def _iblock(ip: np.ndarray, slot: int) -> np.ndarray:
    return ip[ip[slot] : ip[slot] + ip[slot + 1]]


@njit
def _fblock(fp: np.ndarray, ip: np.ndarray, slot: int) -> np.ndarray:
    return fp[ip[slot] : ip[slot] + ip[slot + 1]]


@njit
def _continued(grid: np.ndarray, table: np.ndarray, t: float, col: int, ncol: int) -> float:
    """The continuation table at t, linearly interpolated (as AngleContinuation.__call__)."""
    n = grid.size
    idx = min(max(int(np.searchsorted(grid, t)), 1), n - 1)
    ta = grid[idx - 1]
    tb = grid[idx]
    w = (t - ta) / (tb - ta)
    return (1.0 - w) * table[(idx - 1) * ncol + col] + w * table[idx * ncol + col]


@njit
def _vc_position(t: float, fp: np.ndarray, ip: np.ndarray) -> tuple[float, float]:
    """(x_vc, y_vc) at t: the reference's panel sums plus Gauss-Legendre over [kH, t] of
    (v cos theta_vc, v sin theta_vc) (:meth:`UnicycleReference.quadrature_table`)."""
    quad = _fblock(fp, ip, F_QUAD)
    gauss = _fblock(fp, ip, F_GAUSS)
    code = _iblock(ip, I_CODE_Q)
    consts = _fblock(fp, ip, F_CONSTS_Q)
    out = _iblock(ip, I_OUT_Q)
    theta0 = _fblock(fp, ip, F_MISC)[0]
    h = quad[0]
    n_edges = (quad.size - 1) // 2
    k = min(int(math.floor(t / h)), n_edges - 2)
    a = h * k
    half = 0.5 * (t - a)
    mid = 0.5 * (t + a)
    n_nodes = gauss.size // 2
    regs = np.empty(ip[_H_NREG])
    sx = 0.0
    sy = 0.0
    for q in range(n_nodes):
        run_program(code, consts, regs, mid + half * gauss[q])
        th = theta0 + regs[out[1]]
        v = regs[out[0]]
        sx += gauss[n_nodes + q] * (v * math.cos(th))
        sy += gauss[n_nodes + q] * (v * math.sin(th))
    return quad[1 + 2 * k] + half * sx, quad[2 + 2 * k] + half * sy


@njit
def closed_loop_stage(t: float, y: np.ndarray, fp: np.ndarray, ip: np.ndarray) -> tuple:
    """What every law reads at (t, y): the virtual centre's signals, the places, the robots' states, the
    desired motion (12)-(13) and its trigonometry, the errors (14) and their rates (15)/(33) (dynamic), and
    their coupled sums (18)-(20). Returns (P, Z, DES, TRIG, E, R, S, RS, v, c, s, w): the arrays of
    :mod:`.kernels`, and the centre's speed v, heading cos/sin c, s and turn rate w (for its own state).
    """
    n = ip[_H_N]
    k_state = ip[_H_K]
    n_vc = ip[_H_NVC]
    path = ip[_H_KIND] == 1
    closed = ip[_H_CLOSED] == 1
    const_place = ip[_H_CONST] == 1
    dynamic = ip[_H_DYN] == 1
    misc = _fblock(fp, ip, F_MISC)
    regs = np.empty(ip[_H_NREG])
    run_program(_iblock(ip, I_CODE), _fblock(fp, ip, F_CONSTS), regs, t)
    out = _iblock(ip, I_OUT)
    n_rob = n * k_state
    # Virtual-centre signals (columns of kernels.SIGNALS).
    sig = np.empty(16)
    if path:
        sig[0] = regs[out[0]]
        sig[2] = regs[out[1]]
        sig[4] = regs[out[2]]
        sig[6] = regs[out[3]]
        sig[1] = regs[out[4]]
        sig[3] = regs[out[5]]
        sig[5] = regs[out[6]]
        sig[7] = regs[out[7]]
        wrapped = math.atan2(sig[3], sig[2])
        approx = _continued(_fblock(fp, ip, F_GRID_R), _fblock(fp, ip, F_TABLE_R), t, 0, 1)
        th = wrapped + TWO_PI * math.floor((approx - wrapped) / TWO_PI + 0.5)
        w = regs[out[8]]
        dw = regs[out[9]]
        ddw = regs[out[10]]
        n_sig = 11
        v = 0.0
    else:
        v = regs[out[0]]
        dv = regs[out[1]]
        ddv = regs[out[2]]
        w = regs[out[3]]
        dw = regs[out[4]]
        ddw = regs[out[5]]
        n_sig = 6
        if closed:
            th = misc[0] + regs[out[6]]
            n_sig = 7
        else:
            th = y[n_rob + 2]
        c = math.cos(th)
        s = math.sin(th)
        if n_vc > 0:
            sig[0] = y[n_rob]
            sig[1] = y[n_rob + 1]
        else:
            sig[0], sig[1] = _vc_position(t, fp, ip)
        sig[2] = v * c
        sig[3] = v * s
        sig[4] = dv * c - v * w * s
        sig[5] = dv * s + v * w * c
        sig[6] = ddv * c - 2 * dv * w * s - v * dw * s - v * w**2 * c
        sig[7] = ddv * s + 2 * dv * w * c + v * dw * c - v * w**2 * s
    c = math.cos(th)
    s = math.sin(th)
    sig[8] = th
    sig[9] = w
    sig[10] = dw
    sig[11] = ddw
    sig[12] = c
    sig[13] = s
    sig[14], sig[15] = arith.body_frame(sig[2], sig[3], c, s)
    P = np.zeros((8, n))
    if const_place:
        places = _fblock(fp, ip, F_PLACES)
        for i in range(n):
            P[0, i] = places[2 * i]
            P[1, i] = places[2 * i + 1]
    else:
        for i in range(n):
            for q in range(8):
                P[q, i] = regs[out[n_sig + 8 * i + q]]
    Z = np.empty((k_state, n))
    for i in range(n):
        for q in range(k_state):
            Z[q, i] = y[i * k_state + q]
    grid_f = _fblock(fp, ip, F_GRID_F)
    table_f = _fblock(fp, ip, F_TABLE_F)
    phi_ref = np.empty(n)
    for i in range(n):
        phi_ref[i] = _continued(grid_f, table_f, t, i, n)
    phi = np.empty(n)
    DES = np.empty((4, n))
    TRIG = np.empty((2, n))
    E = np.empty((3, n))
    R = np.zeros((3, n))
    S = np.empty((3, n))
    RS = np.zeros((3, n))
    errors_stage(sig, P, const_place, Z, dynamic, phi_ref, phi, DES, TRIG, E, R)
    indptr = _iblock(ip, I_INDPTR)
    indices = _iblock(ip, I_INDICES)
    C = _fblock(fp, ip, F_C).reshape(3, indices.size)
    coupled(indptr, indices, C, E, S)
    if dynamic:
        coupled(indptr, indices, C, R, RS)
    return P, Z, DES, TRIG, E, R, S, RS, v, c, s, w


@njit
def vc_derivative(dy: np.ndarray, n_rob: int, n_vc: int, v: float, c: float, s: float, w: float) -> None:
    """The virtual centre's own state (44), when it is integrated with the robots: (v cos, v sin, w)."""
    if n_vc > 0:
        dy[n_rob] = v * c
        dy[n_rob + 1] = v * s
        if n_vc == 3:
            dy[n_rob + 2] = w


@njit
def fused_closed_loop(
    t: float, y: np.ndarray, fp: np.ndarray, ip: np.ndarray, dy: np.ndarray, jac: np.ndarray, want_jac: bool
) -> None:
    """Right-hand side dy = f(t, y) of the closed loop and, with ``want_jac``, its Jacobian df/dy.

    y = (robot states row by row, (N, K) flattened; then the virtual-centre states, if any).
    """
    n = ip[_H_N]
    k_state = ip[_H_K]
    n_vc = ip[_H_NVC]
    dynamic = ip[_H_DYN] == 1
    n_rob = n * k_state
    P, Z, DES, TRIG, E, _R, S, RS, v, c, s, w = closed_loop_stage(t, y, fp, ip)
    indptr = _iblock(ip, I_INDPTR)
    indices = _iblock(ip, I_INDICES)
    C = _fblock(fp, ip, F_C).reshape(3, indices.size)
    dyn = _fblock(fp, ip, F_DYN).reshape(3, n)
    mass = _fblock(fp, ip, F_MASS)
    inertia = _fblock(fp, ip, F_INERTIA)
    D = np.empty((k_state, n))
    HELD = np.empty((2, n))
    if dynamic:
        dynamic_law(DES, E, S, RS, TRIG, Z, dyn, mass, inertia, D, HELD)
    else:
        kinematic_law(DES, S, TRIG, D, HELD)
    for i in range(n):
        for q in range(k_state):
            dy[i * k_state + q] = D[q, i]
    vc_derivative(dy, n_rob, n_vc, v, c, s, w)
    if not want_jac:
        return
    # ---- Jacobian, by the chain rule: df_i/dy = sum_j (df_i/de_j, df_i/dr_j) (de_j/dy, dr_j/dy).
    # The named exception to the single source (module docstring): the derivatives of (14), (15)/(33),
    # (16)/(30)-(36) and (10)/(29), by hand; pinned by the finite-difference tests.
    n_loc = k_state + n_vc
    Le = np.zeros((n, 3, n_loc))  # d e_j / d (own state, VC state)
    Lr = np.zeros((n, 3, n_loc))  # d r_j / d (own state, VC state)   (dynamic)
    for j in range(n):
        sj = TRIG[0, j]
        cj = TRIG[1, j]
        xe = E[0, j]
        ye = E[1, j]
        Le[j, 0, 0] = -cj
        Le[j, 0, 1] = -sj
        Le[j, 0, 2] = ye
        Le[j, 1, 0] = sj
        Le[j, 1, 1] = -cj
        Le[j, 1, 2] = -xe
        Le[j, 2, 2] = -1.0
        if n_vc > 0:
            Le[j, 0, k_state] = cj
            Le[j, 1, k_state] = -sj
            Le[j, 0, k_state + 1] = sj
            Le[j, 1, k_state + 1] = cj
            if n_vc == 3:
                rx = c * P[0, j] - s * P[1, j]
                ry = s * P[0, j] + c * P[1, j]
                Le[j, 0, k_state + 2] = cj * (-ry) + sj * rx
                Le[j, 1, k_state + 2] = sj * ry + cj * rx
                Le[j, 2, k_state + 2] = 1.0
        if dynamic:
            se, ce = sincos(E[2, j])
            wj = Z[4, j]
            v_d = DES[0, j]
            for q in range(n_loc):
                Lr[j, 0, q] = wj * Le[j, 1, q] - v_d * se * Le[j, 2, q]
                Lr[j, 1, q] = -wj * Le[j, 0, q] + v_d * ce * Le[j, 2, q]
            Lr[j, 0, 3] += -1.0
            Lr[j, 0, 4] += ye
            Lr[j, 1, 4] += -xe
            Lr[j, 2, 4] = -1.0
    n_all = n_rob + n_vc
    for a in range(n_all):
        for b in range(n_all):
            jac[a, b] = 0.0
    for i in range(n):
        row = i * k_state
        s_i = TRIG[0, i]
        c_i = TRIG[1, i]
        w_d = DES[1, i]
        dw_d = DES[3, i]
        for kk in range(indptr[i], indptr[i + 1]):
            j = indices[kk]
            cx = C[0, kk]
            cy = C[1, kk]
            ct = C[2, kk]
            for q in range(n_loc):
                col = j * k_state + q if q < k_state else n_rob + (q - k_state)
                dv_bar = cx * Le[j, 0, q] - w_d * cy * Le[j, 1, q]
                dw_bar = ct * Le[j, 2, q]
                if dynamic:
                    ddv_bar = cx * Lr[j, 0, q] - dw_d * cy * Le[j, 1, q] - w_d * cy * Lr[j, 1, q]
                    ddw_bar = ct * Lr[j, 2, q]
                    jac[row + 3, col] += ddv_bar + dyn[1, i] * dv_bar
                    jac[row + 4, col] += ddw_bar + dyn[2, i] * dw_bar
                else:
                    jac[row + 0, col] += c_i * dv_bar
                    jac[row + 1, col] += s_i * dv_bar
                    jac[row + 2, col] += dw_bar
        if dynamic:
            v_i = Z[3, i]
            for q in range(n_loc):
                col = row + q if q < k_state else n_rob + (q - k_state)
                jac[row + 3, col] += dyn[0, i] * Le[i, 0, q]
            jac[row + 3, row + 3] += -dyn[1, i]
            jac[row + 4, row + 4] += -dyn[2, i]
            jac[row + 0, row + 2] += -v_i * s_i
            jac[row + 0, row + 3] += c_i
            jac[row + 1, row + 2] += v_i * c_i
            jac[row + 1, row + 3] += s_i
            jac[row + 2, row + 4] += 1.0
        else:
            v_i = HELD[0, i]
            jac[row + 0, row + 2] += -v_i * s_i
            jac[row + 1, row + 2] += v_i * c_i
    if n_vc == 3:
        jac[n_rob, n_rob + 2] = -v * s
        jac[n_rob + 1, n_rob + 2] = v * c


_USER_KERNELS: dict[object, object] = {}


def user_kernel(pointwise: object) -> object:
    """The compiled right-hand side of the closed loop with a user's kinematic law in place of (16).

    ``pointwise(p, v_d, omega_d, sx, sy, st, xe, ye, the) -> (v, omega)`` is the law's own plain
    arithmetic for one robot (the form of :func:`vsform.core.arith.formation_velocities`): ``p`` its
    parameters (a float array), (sx, sy, st) its coupled sums (18)-(20), (xe, ye, the) its error (14).
    Everything else -- centre, desired motion, errors, sums, the model (10) -- is :func:`closed_loop_stage`,
    the paper path's own. Compiled once per law function (not cached on disk: a closure over it).
    """
    kernel = _USER_KERNELS.get(pointwise)
    if kernel is not None:
        return kernel
    law = njit_inline(pointwise)  # type: ignore[arg-type]

    @njit_nocache
    def rhs(t: float, y: np.ndarray, fp: np.ndarray, ip: np.ndarray, p: np.ndarray, dy: np.ndarray) -> None:
        n = ip[_H_N]
        n_vc = ip[_H_NVC]
        _P, _Z, DES, TRIG, E, _R, S, _RS, v, c, s, w = closed_loop_stage(t, y, fp, ip)
        for i in range(n):
            vi, wi = law(p, DES[0, i], DES[1, i], S[0, i], S[1, i], S[2, i], E[0, i], E[1, i], E[2, i])
            dy[3 * i] = vi * TRIG[1, i]
            dy[3 * i + 1] = vi * TRIG[0, i]
            dy[3 * i + 2] = wi
        vc_derivative(dy, 3 * n, n_vc, v, c, s, w)

    _USER_KERNELS[pointwise] = rhs
    return rhs


def compilable_law(system: System) -> tuple[object, np.ndarray] | None:
    """(the law's ``pointwise`` function, its parameters) when the compiled loop can run a system's user law:
    a kinematic :class:`~vsform.core.extension.Law` with a ``pointwise`` form, on the unicycle (10), with
    :meth:`System.evaluate` not overridden; None otherwise."""
    law = system.control
    if (law is None or system.plant is not None or system.law != "kinematic" or type(system).evaluate is not
            System.evaluate):
        return None
    pointwise = getattr(law, "pointwise", None)
    if pointwise is None:
        return None
    params = np.asarray(law.pointwise_parameters() if hasattr(law, "pointwise_parameters") else (), dtype=float)
    return pointwise, params.reshape(-1)


@dataclass(frozen=True)
class FusedClosedLoop:
    """The closed loop of a :class:`~vsform.core.closed_loop.System` as one compiled function of (t, y).

    Build it with :meth:`build` (None where numba is missing or an expression cannot be compiled).
    y = (robot states (N, K) flattened, then ``n_vc`` virtual-centre states: 0, or 3 for a unicycle
    virtual centre whose heading has no closed form).
    """

    n_robots: int
    state_size: int
    n_vc: int
    fp: np.ndarray
    ip: np.ndarray
    user: object = None  # a user's compiled kinematic law (:func:`user_kernel`), else (16)
    user_parameters: np.ndarray | None = None

    @property
    def has_jacobian(self) -> bool:
        """The exact Jacobian is that of (16)/(36): a user's law has none (the solver estimates its own)."""
        return self.user is None

    @property
    def size(self) -> int:
        return self.n_robots * self.state_size + self.n_vc

    @classmethod
    def build(cls, system: object, duration: float) -> FusedClosedLoop | None:
        """Pack a system (``vsform.core.closed_loop.System``) for :func:`fused_closed_loop`, covering [0, duration]."""
        if not HAVE_NUMBA:
            return None

        assert isinstance(system, System)
        user = compilable_law(system)
        if not system.is_paper and user is None:
            return None
        f = system.formation
        ref = f.reference
        n = system.n_robots
        exprs: list = []
        if isinstance(ref, UnicycleReference):
            kind = 0
            exprs += list(ref.v.derivatives[:3]) + list(ref.omega.derivatives[:3])
            closed = ref._theta_closed is not None
            if closed:
                exprs.append(ref._theta_closed.expr)  # type: ignore[union-attr]
            n_vc = 0 if closed else 3  # closed form: the VC position by the reference's own quadrature
            start = ref.start
        elif isinstance(ref, PathReference):
            kind, closed, n_vc, start = 1, False, 0, (0.0, 0.0, 0.0)
            exprs += list(ref.x.derivatives[:4]) + list(ref.y.derivatives[:4]) + list(ref.omega.derivatives[:3])
        else:
            return None
        const_place = f.shape.is_constant
        if not const_place:
            for fx, fy in f.shape.funcs:
                for order in range(4):
                    exprs += [fx.derivatives[order], fy.derivatives[order]]
        try:
            prog = compile_program(exprs)
            prog_q = compile_program([ref.v.expr, ref._theta_closed.expr]) if kind == 0 and closed else None  # type: ignore[union-attr]
        except UnsupportedExpressionError:
            return None
        if prog_q is not None:
            panel, cumulative = ref.quadrature_table(duration)  # type: ignore[union-attr,misc]
            quad = np.concatenate([[panel], np.asarray(cumulative, dtype=float).ravel()])
            nodes, weights = np.polynomial.legendre.leggauss(16)
            gauss = np.concatenate([nodes, weights])
        else:
            prog_q = compile_program([0.0])
            quad, gauss = np.zeros(1), np.zeros(2)
        grid_f, table_f = f.continuation_table(duration)
        if kind == 1:
            grid_r, table_r = ref.continuation_table(duration)  # type: ignore[union-attr]
        else:
            grid_r, table_r = np.zeros(2), np.zeros(2)

        indptr, indices = csr_pattern(system.graph)
        coupling = pattern_values(system.matrices, indptr, indices)
        dg = system.dynamic_gains
        places = np.array(f.shape(np.zeros(1))[0, 0]).ravel() if const_place else np.zeros(1)
        iblocks = [indptr, indices, prog.code.ravel(), prog.outputs, prog_q.code.ravel(), prog_q.outputs]
        fblocks = [coupling.ravel(), np.concatenate([dg.c_vx, dg.c_vv, dg.c_omega]).astype(float),
                   np.asarray(system.mass, dtype=float), np.asarray(system.inertia, dtype=float), places,
                   prog.consts, np.asarray(grid_f, dtype=float), np.asarray(table_f, dtype=float).ravel(),
                   np.asarray(grid_r, dtype=float), np.asarray(table_r, dtype=float).ravel(),
                   np.array([start[2], f.min_speed]), prog_q.consts, quad, gauss]
        header = np.zeros(_HEADER, dtype=np.int64)
        header[:8] = (n, system.state_size, n_vc, kind, int(closed), int(const_place),
                      int(system.law == "dynamic"), max(prog.n_registers, prog_q.n_registers, 1))
        pos = _HEADER
        for k, blk in enumerate(iblocks):
            header[8 + 2 * k], header[9 + 2 * k] = pos, blk.size
            pos += blk.size
        ip = np.concatenate([header] + [b.astype(np.int64) for b in iblocks])
        fpos = 0
        for k, blk in enumerate(fblocks):
            slot = 8 + 2 * len(_IBLOCKS) + 2 * k
            ip[slot], ip[slot + 1] = fpos, blk.size
            fpos += blk.size
        fp = np.concatenate(fblocks).astype(float)
        if user is not None:
            return cls(n, system.state_size, n_vc, fp, ip, user_kernel(user[0]), user[1])
        return cls(n, system.state_size, n_vc, fp, ip)

    def initial(self, system: object, state: np.ndarray) -> np.ndarray:
        """The ODE state at t = 0: robot states (N, K) and the VC's start (x, y[, theta])."""

        assert isinstance(system, System)
        vc = np.array(system.formation.reference.start[: self.n_vc]) if self.n_vc else np.zeros(0)  # type: ignore[attr-defined]
        return np.concatenate([np.asarray(state, dtype=float).ravel(), vc])

    def rhs(self, t: float, y: np.ndarray) -> np.ndarray:
        """dy/dt at (t, y)."""
        out = np.empty(self.size)
        if self.user is not None:
            self.user(float(t), y, self.fp, self.ip, self.user_parameters, out)  # type: ignore[operator]
            return out
        fused_closed_loop(float(t), y, self.fp, self.ip, out, _NO_JAC, False)
        return out

    def jacobian(self, t: float, y: np.ndarray) -> np.ndarray:
        """The exact Jacobian df/dy at (t, y), dense (size, size) -- of (16)/(36) only (:attr:`has_jacobian`)."""
        if self.user is not None:
            raise NotImplementedError("a user's compiled law has no exact Jacobian; the solver estimates its own")
        out = np.empty(self.size)
        jac = np.empty((self.size, self.size))
        fused_closed_loop(float(t), y, self.fp, self.ip, out, jac, True)
        return jac


_NO_JAC = np.zeros((1, 1))
