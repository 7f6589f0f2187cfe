"""The formation control laws: kinematic, Eq. (16), and dynamic, Eqs. (30)-(36).

The law is written once, in terms of *coupled sums* s_i = c_i e_i + sum_{j in N_i} ct_ij (e_i - e_j),
which are the rows of C e with the matrices (18)-(20). :func:`coupled_sums` computes them for all robots
at once with the sparse matrices (the simulator); :func:`coupled_sum_local` computes one robot's from its
own error and its neighbours' (an agent on the network). Both feed the same formulas
:func:`kinematic_inputs` and :func:`dynamic_inputs`, composed once in :func:`formation_law`.

The arithmetic of (16), (30), (31), the exact rates of (30) and (36) is written once, pointwise, in
:mod:`vsform.core.arith`; the functions here apply it to the stacked arrays of the simulator, and the
compiled engine has numba compile the same functions (:mod:`vsform.engine.kernels`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sps

from vsform.core import arith
from vsform.core.graph import Graph


@dataclass(frozen=True)
class TrackingGains:
    """Tracking gains c^x_i, c^y_i, c^theta_i of Eq. (16) (Table 1), each (N,)."""

    c_x: np.ndarray
    c_y: np.ndarray
    c_theta: np.ndarray


@dataclass(frozen=True)
class DynamicGains:
    """Gains c^vx_i, c^vv_i, c^omega_i of Eq. (36) (Table 2), each (N,)."""

    c_vx: np.ndarray
    c_vv: np.ndarray
    c_omega: np.ndarray


@dataclass(frozen=True)
class GainMatrices:
    """The matrices C^x, C^y, C^theta of Eqs. (18)-(20), sparse (N, N)."""

    C_x: sps.csr_matrix
    C_y: sps.csr_matrix
    C_theta: sps.csr_matrix

    @classmethod
    def build(cls, gains: TrackingGains, graph: Graph) -> GainMatrices:
        return cls(
            graph.gain_matrix(gains.c_x, "x"),
            graph.gain_matrix(gains.c_y, "y"),
            graph.gain_matrix(gains.c_theta, "theta"),
        )


def _matmul(C: sps.csr_matrix, e: np.ndarray) -> np.ndarray:
    """C e over the robot axis (last axis) of e of shape (..., N)."""
    if e.ndim == 1:
        return C @ e
    flat = e.reshape(-1, e.shape[-1])
    return (C @ flat.T).T.reshape(e.shape)


def coupled_sums(C: GainMatrices, error: np.ndarray) -> np.ndarray:
    """Coupled sums of all robots: (C^x Xe, C^y Ye, C^theta Thetae), shape (..., N, 3)."""
    return np.stack(
        [_matmul(C.C_x, error[..., 0]), _matmul(C.C_y, error[..., 1]), _matmul(C.C_theta, error[..., 2])],
        axis=-1,
    )


def coupled_sum_local(
    c: np.ndarray, ct: np.ndarray, error_i: np.ndarray, errors_j: np.ndarray
) -> np.ndarray:
    """One robot's coupled sums from its own error and its neighbours' (rows of (18)-(20)).

    Parameters
    ----------
    c : (3,) its tracking gains (c^x_i, c^y_i, c^theta_i)
    ct : (M, 3) coupling gains (ct^x_ij, ct^y_ij, ct^theta_ij) to its M neighbours
    error_i : (3,) its error (xe, ye, thetae) (or any per-coordinate quantity, e.g. error rates)
    errors_j : (M, 3) its neighbours' errors, same order as ``ct``

    Returns
    -------
    (3,) c_i e_i + sum_j ct_ij (e_i - e_j) for each coordinate.
    """
    errors_j = np.asarray(errors_j, dtype=float).reshape(-1, 3)
    ct = np.asarray(ct, dtype=float).reshape(-1, 3)
    return c * error_i + np.sum(ct * (error_i[None, :] - errors_j), axis=0)


def kinematic_inputs(
    v_d: np.ndarray, omega_d: np.ndarray, sums: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Kinematic formation law, Eq. (16) (also the nominal velocities (30) of the dynamic law).

    v_i = v_di + (C^x Xe)_i - omega_di (C^y Ye)_i,  omega_i = omega_di + (C^theta Thetae)_i.

    Expanded, (C^x Xe)_i = c^x_i xe_i + sum_j ct^x_ij (xe_i - xe_j), and likewise for y, theta: this is
    (16) term by term. Note the plain v_di feed-forward (not v_di cos thetae), as the closed loop (17)
    requires.

    Parameters
    ----------
    v_d, omega_d : (..., N) desired speed and turn rate
    sums : (..., N, 3) coupled sums of the errors (:func:`coupled_sums` or :func:`coupled_sum_local`)

    Returns
    -------
    (v, omega), each (..., N): :func:`vsform.core.arith.formation_velocities` on the arrays.
    """
    return arith.formation_velocities(v_d, omega_d, sums[..., 0], sums[..., 1], sums[..., 2])


def nominal_velocity_rates(
    dv_d: np.ndarray, omega_d: np.ndarray, domega_d: np.ndarray, sums: np.ndarray, rate_sums: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Exact time derivatives of the nominal velocities (30), by the chain rule along (33).

    dv_bar_i/dt = dv_di + (C^x dXe)_i - domega_di (C^y Ye)_i - omega_di (C^y dYe)_i,
    domega_bar_i/dt = domega_di + (C^theta dThetae)_i.

    ``rate_sums`` are the coupled sums of the error *rates* (15)/(33): each robot needs its neighbours'
    error rates too.

    Parameters
    ----------
    dv_d, omega_d, domega_d : (..., N) dv_di/dt, omega_di, domega_di/dt (13)
    sums, rate_sums : (..., N, 3) coupled sums of the errors (14) and of their rates (33)

    Returns
    -------
    (dv_bar/dt, domega_bar/dt), each (..., N): :func:`vsform.core.arith.formation_velocity_rates`.
    """
    return arith.formation_velocity_rates(
        dv_d, omega_d, domega_d, sums[..., 1], rate_sums[..., 0], rate_sums[..., 1], rate_sums[..., 2])


def dynamic_inputs(
    dv_bar: np.ndarray,
    domega_bar: np.ndarray,
    xe: np.ndarray,
    ve: np.ndarray,
    omegae: np.ndarray,
    gains: DynamicGains,
    mass: np.ndarray,
    inertia: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Dynamic formation law, Eq. (36).

    F_i = m_i (dv_bar_i/dt + c^vx_i xe_i - c^vv_i ve_i),  tau_i = J_i (domega_bar_i/dt - c^omega_i omegae_i),
    with the velocity errors (31) ve = v - v_bar, omegae = omega - omega_bar.

    Parameters
    ----------
    dv_bar, domega_bar, xe, ve, omegae : (..., N)
    gains : c^vx, c^vv, c^omega, each (N,)
    mass, inertia : (N,) m_i [kg], J_i [kg m^2]

    Returns
    -------
    (F, tau), each (..., N): :func:`vsform.core.arith.formation_forces` on the arrays.
    """
    return arith.formation_forces(
        dv_bar, domega_bar, xe, ve, omegae, gains.c_vx, gains.c_vv, gains.c_omega, mass, inertia)


def formation_law(
    v_d: np.ndarray,
    omega_d: np.ndarray,
    sums: np.ndarray,
    *,
    dv_d: np.ndarray | None = None,
    domega_d: np.ndarray | None = None,
    rate_sums: np.ndarray | None = None,
    xe: np.ndarray | None = None,
    v: np.ndarray | None = None,
    omega: np.ndarray | None = None,
    gains: DynamicGains | None = None,
    mass: np.ndarray | None = None,
    inertia: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]:
    """The whole law from the coupled sums: (16) alone, or (30), (31), the exact rates and (36).

    The simulator (all robots, sums by :func:`coupled_sums`), the network model and each runtime agent
    (sums by :func:`coupled_sum_local`) evaluate it; it is :func:`vsform.core.arith.formation_velocities`
    or :func:`vsform.core.arith.dynamic_formation_law` on their arrays, the functions the compiled engine
    evaluates too.

    Kinematic: pass ``v_d, omega_d, sums``; returns (v_bar, omega_bar, None, None), the robot's inputs
    v, omega of (16). Dynamic: pass also ``rate_sums`` (coupled sums of the error rates (33)), ``dv_d``,
    ``domega_d``, ``xe``, the measured velocities ``v``, ``omega``, the gains and m, J; returns
    (v_bar, omega_bar, F, tau) of (30) and (36).
    """
    if rate_sums is None:
        v_bar, omega_bar = kinematic_inputs(v_d, omega_d, sums)
        return v_bar, omega_bar, None, None
    parts = {"dv_d": dv_d, "domega_d": domega_d, "xe": xe, "v": v, "omega": omega, "gains": gains,
             "mass": mass, "inertia": inertia}
    missing = [k for k, val in parts.items() if val is None]
    if missing:
        raise ValueError(f"formation_law: the dynamic law (36) also needs {', '.join(missing)}")
    assert dv_d is not None and domega_d is not None and xe is not None and v is not None
    assert omega is not None and gains is not None and mass is not None and inertia is not None
    return arith.dynamic_formation_law(
        v_d, omega_d, dv_d, domega_d, sums[..., 0], sums[..., 1], sums[..., 2],
        rate_sums[..., 0], rate_sums[..., 1], rate_sums[..., 2], xe, v, omega,
        gains.c_vx, gains.c_vv, gains.c_omega, mass, inertia)
