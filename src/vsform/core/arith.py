"""The paper's pointwise arithmetic, written once: desired motion (12)-(13), errors (14), error rates
(15)/(33), the kinematic law (16) and the dynamic law (30)-(36).

Every function here is elementwise and plain: numpy evaluates it on arrays (the simulator,
:mod:`vsform.core.formation`, :mod:`vsform.core.law`), and the engine has numba compile the very same
function objects into its kernels (:func:`vsform.engine._jit.jitable`, inlined). So that one text serves
both, a function here

* takes and returns floats, or numpy arrays that broadcast (one robot, or all robots and times);
* uses only ``+ - * /``, ``np.sqrt`` and calls to the other functions of this module: no Python objects,
  no containers, no branches on values (a ``bool`` flag known at the call site is allowed: it selects
  what is computed, and the compiler folds it away; it returns early rather than reassigning a
  variable in a branch, which numba's inliner warns about);
* receives every sine, cosine and ``atan2`` from its caller, as arguments or by returning the vector
  whose ``atan2`` is wanted: the simulator takes them from numpy, the compiled engine from
  :mod:`vsform.engine.fastmath` (branch-free, so that its loops over robots vectorise).

Operations are written in the order that fixes the rounding; callers must not reassociate them.
Symbols as in equations.md: ``w = omega_vc``, ``dw``, ``ddw`` its derivatives; ``c, s = cos, sin
theta_vc``; ``p0..p3`` a place p_i(t) and its derivatives of orders 1..3, in the VC body frame.

This module imports nothing but numpy, and nothing of vsform, so that every layer may use it.
"""

from __future__ import annotations

from typing import TypeVar

import numpy as np

#: A float (one robot, compiled) or a numpy array (many, numpy): every function is elementwise.
F = TypeVar("F", float, np.ndarray)

# ---------------------------------------------------------------------------------------------------
# Desired motion of robot i, Eqs. (12)-(13).


def rotated_place_rates(
    w: F, dw: F, ddw: F, p0x: F, p0y: F, p1x: F, p1y: F, p2x: F, p2y: F, p3x: F, p3y: F, third: bool
) -> tuple[F, F, F, F, F, F]:
    """Derivatives of the rotated place, Eq. (12) differentiated: q_k with R(theta_vc) q_k = d^k/dt^k (R p_i).

    From d/dt (R q) = R (dq/dt + omega_vc J q), J = [[0, -1], [1, 0]]:
    q1 = p1 + w J p0,  q2 = dq1 + w J q1,  q3 = dq2 + w J q2, with dq1, ddq1, dq2 by the product rule.

    Parameters
    ----------
    w, dw, ddw : omega_vc [rad/s] and its derivatives of orders 1, 2
    p0x .. p3y : p_i and its derivatives of orders 1..3 [m, m/s, ...], VC body frame
    third : also q3 (for the third derivative, which the dynamic law needs); else q3 = (0.0, 0.0)

    Returns
    -------
    (q1x, q1y, q2x, q2y, q3x, q3y) in the VC body frame [m/s, m/s^2, m/s^3].
    """
    q1x = p1x + w * (-p0y)
    q1y = p1y + w * p0x
    dq1x = p2x + dw * (-p0y) + w * (-p1y)
    dq1y = p2y + dw * p0x + w * p1x
    q2x = dq1x + w * (-q1y)
    q2y = dq1y + w * q1x
    if not third:
        return q1x, q1y, q2x, q2y, 0.0, 0.0  # type: ignore[return-value]  # 0.0: zeros of any shape
    ddq1x = p3x + ddw * (-p0y) + 2.0 * dw * (-p1y) + w * (-p2y)
    ddq1y = p3y + ddw * p0x + 2.0 * dw * p1x + w * p2x
    dq2x = ddq1x + dw * (-q1y) + w * (-dq1y)
    dq2y = ddq1y + dw * q1x + w * dq1x
    q3x = dq2x + w * (-q2y)
    q3y = dq2y + w * q2x
    return q1x, q1y, q2x, q2y, q3x, q3y


def desired_point(ax: F, ay: F, c: F, s: F, qx: F, qy: F) -> tuple[F, F]:
    """Eq. (12) and each of its derivatives: a + R(theta_vc) q.

    With a = r_vc and q = p_i it is the desired position r_di; with a = d^k r_vc/dt^k and q = q_k of
    :func:`rotated_place_rates` it is d^k r_di/dt^k.

    Parameters
    ----------
    ax, ay : the VC's position or one of its derivatives [m, m/s, ...], world frame
    c, s : cos theta_vc, sin theta_vc
    qx, qy : the matching vector in the VC body frame

    Returns
    -------
    (x, y), world frame.
    """
    return ax + (c * qx - s * qy), ay + (s * qx + c * qy)


def body_frame(ax: F, ay: F, c: F, s: F) -> tuple[F, F]:
    """A world-frame vector in a body frame of heading theta: R(theta)^T a.

    The VC's velocity in its own frame (the heading (13) needs it, :func:`heading_vector`), and each
    robot's position error in its own frame (14).

    Parameters
    ----------
    ax, ay : the vector, world frame
    c, s : cos theta, sin theta

    Returns
    -------
    (c ax + s ay, -s ax + c ay).
    """
    return c * ax + s * ay, -s * ax + c * ay


def heading_vector(ux: F, uy: F, q1x: F, q1y: F) -> tuple[F, F]:
    """Robot i's desired velocity in the VC body frame, R^T dr_di/dt = R^T dr_vc/dt + q1 (Eq. (12)).

    Its atan2 is theta_di - theta_vc, the heading of the no-side-slip constraint (13), wrapped;
    the caller takes the atan2 and continues it in time.

    Parameters
    ----------
    ux, uy : R(theta_vc)^T dr_vc/dt [m/s]
    q1x, q1y : q1 of :func:`rotated_place_rates` [m/s]

    Returns
    -------
    (hx, hy) [m/s]; theta_di = theta_vc + atan2(hy, hx) + 2 pi k.
    """
    return ux + q1x, uy + q1y


def desired_motion(
    x_vc: F, y_vc: F, dx_vc: F, dy_vc: F, ddx_vc: F, ddy_vc: F, dddx_vc: F, dddy_vc: F,
    w: F, dw: F, ddw: F, c: F, s: F, ux: F, uy: F,
    p0x: F, p0y: F, p1x: F, p1y: F, p2x: F, p2y: F, p3x: F, p3y: F, third: bool,
) -> tuple[F, F, F, F, F, F, F, F, F, F]:
    """Desired position of robot i and its derivatives to order 3, Eq. (12), and its heading vector (13).

    Parameters
    ----------
    x_vc .. dddy_vc : r_vc and its derivatives of orders 1..3, world frame [m, m/s, m/s^2, m/s^3]
    w, dw, ddw : omega_vc and its derivatives of orders 1, 2
    c, s : cos theta_vc, sin theta_vc
    ux, uy : R(theta_vc)^T dr_vc/dt [m/s]
    p0x .. p3y : the place p_i and its derivatives of orders 1..3, VC body frame
    third : also the third derivative (the dynamic law); else it is returned as (0.0, 0.0)

    Returns
    -------
    (x_d, y_d, dx_d, dy_d, ddx_d, ddy_d, dddx_d, dddy_d, hx, hy): r_di, its derivatives of orders
    1..3, and the heading vector of :func:`heading_vector`.
    """
    q1x, q1y, q2x, q2y, q3x, q3y = rotated_place_rates(w, dw, ddw, p0x, p0y, p1x, p1y, p2x, p2y, p3x, p3y, third)
    x_d, y_d = desired_point(x_vc, y_vc, c, s, p0x, p0y)
    dx, dy = desired_point(dx_vc, dy_vc, c, s, q1x, q1y)
    ddx, ddy = desired_point(ddx_vc, ddy_vc, c, s, q2x, q2y)
    hx, hy = heading_vector(ux, uy, q1x, q1y)
    if not third:
        return x_d, y_d, dx, dy, ddx, ddy, 0.0, 0.0, hx, hy  # type: ignore[return-value]  # as above
    dddx, dddy = desired_point(dddx_vc, dddy_vc, c, s, q3x, q3y)
    return x_d, y_d, dx, dy, ddx, ddy, dddx, dddy, hx, hy


def desired_velocity(dx: F, dy: F, ddx: F, ddy: F, dddx: F, dddy: F, rates: bool) -> tuple[F, F, F, F]:
    """Desired speed and turn rate, Eq. (13), and, with ``rates``, their exact time derivatives.

    v_di = sqrt(dx^2 + dy^2),  omega_di = (ddy dx - ddx dy) / (dx^2 + dy^2),
    dv_di = (dx ddx + dy ddy) / v_di,
    domega_di = [(dddy dx - dddx dy)(dx^2 + dy^2) - 2 (ddy dx - ddx dy)(dx ddx + dy ddy)] / (dx^2 + dy^2)^2.

    Singular where v_di = 0 (the theorems assume v_di != 0): the caller checks v_di first.

    Parameters
    ----------
    dx .. dddy : derivatives of orders 1..3 of (x_di, y_di) (:func:`desired_motion`)
    rates : compute dv_di, domega_di (the dynamic law); else they are returned as 0.0

    Returns
    -------
    (v_d, omega_d, dv_d, domega_d) [m/s, rad/s, m/s^2, rad/s^2].
    """
    speed2 = dx * dx + dy * dy
    v = np.sqrt(speed2)
    cross = ddy * dx - ddx * dy
    omega = cross / speed2
    if not rates:
        return v, omega, 0.0, 0.0  # type: ignore[return-value]  # as above
    dot = dx * ddx + dy * ddy
    dv = dot / v
    domega = ((dddy * dx - dddx * dy) * speed2 - 2.0 * cross * dot) / (speed2 * speed2)
    return v, omega, dv, domega


# ---------------------------------------------------------------------------------------------------
# Errors (14) and their rates (15)/(33).


def body_error(x_d: F, y_d: F, theta_d: F, x: F, y: F, theta: F, c: F, s: F) -> tuple[F, F, F]:
    """Error coordinates in the robot's body frame, Eq. (14).

    xe = cos(theta) (x_d - x) + sin(theta) (y_d - y),  ye = -sin(theta) (x_d - x) + cos(theta) (y_d - y),
    thetae = theta_d - theta (not wrapped: both headings are continuous in t).

    Parameters
    ----------
    x_d, y_d, theta_d : desired pose [m, m, rad]
    x, y, theta : pose [m, m, rad]
    c, s : cos theta, sin theta

    Returns
    -------
    (xe, ye, thetae) [m, m, rad].
    """
    xe, ye = body_frame(x_d - x, y_d - y, c, s)
    return xe, ye, theta_d - theta


def error_rate(xe: F, ye: F, ce: F, se: F, v: F, omega: F, v_d: F, omega_d: F) -> tuple[F, F, F]:
    """Open-loop error dynamics, Eq. (15); equally (33), with v = v_bar + ve and omega = omega_bar + omegae.

    dxe = omega ye - v + v_d cos(thetae),  dye = -omega xe + v_d sin(thetae),  dthetae = omega_d - omega.

    Parameters
    ----------
    xe, ye : errors (14) [m]
    ce, se : cos thetae, sin thetae
    v, omega : the robot's actual speed and turn rate [m/s, rad/s]
    v_d, omega_d : desired speed and turn rate (13)

    Returns
    -------
    (dxe, dye, dthetae) [m/s, m/s, rad/s].
    """
    return omega * ye - v + v_d * ce, -omega * xe + v_d * se, omega_d - omega


# ---------------------------------------------------------------------------------------------------
# The laws, from the coupled sums s_i = (C e)_i = c_i e_i + sum_{j in N_i} ct_ij (e_i - e_j), (18)-(20).


def formation_velocities(v_d: F, omega_d: F, s_x: F, s_y: F, s_theta: F) -> tuple[F, F]:
    """Kinematic formation law, Eq. (16); the nominal velocities v_bar, omega_bar of the dynamic law, Eq. (30).

    v_i = v_di + (C^x Xe)_i - omega_di (C^y Ye)_i,  omega_i = omega_di + (C^theta Thetae)_i,
    which, with (C^x Xe)_i = c^x_i xe_i + sum_j ct^x_ij (xe_i - xe_j) and likewise for y, theta, is
    (16) term by term. The feed-forward is the plain v_di (not v_di cos thetae), as the closed loop
    (17) requires.

    Parameters
    ----------
    v_d, omega_d : desired speed and turn rate (13)
    s_x, s_y, s_theta : coupled sums of the errors (14), rows of (18)-(20) times Xe, Ye, Thetae

    Returns
    -------
    (v, omega) [m/s, rad/s].
    """
    return v_d + s_x - omega_d * s_y, omega_d + s_theta


def formation_velocity_rates(
    dv_d: F, omega_d: F, domega_d: F, s_y: F, r_x: F, r_y: F, r_theta: F
) -> tuple[F, F]:
    """Exact time derivatives of the nominal velocities (30), by the chain rule along (33).

    dv_bar_i/dt = dv_di + (C^x dXe)_i - domega_di (C^y Ye)_i - omega_di (C^y dYe)_i,
    domega_bar_i/dt = domega_di + (C^theta dThetae)_i.

    Parameters
    ----------
    dv_d, omega_d, domega_d : dv_di/dt, omega_di, domega_di/dt (13)
    s_y : coupled sum of the errors ye, (C^y Ye)_i
    r_x, r_y, r_theta : coupled sums of the error *rates* (33) (each robot needs its neighbours' rates)

    Returns
    -------
    (dv_bar/dt, domega_bar/dt) [m/s^2, rad/s^2].
    """
    return dv_d + r_x - domega_d * s_y - omega_d * r_y, domega_d + r_theta


def velocity_errors(v: F, omega: F, v_bar: F, omega_bar: F) -> tuple[F, F]:
    """Velocity errors, Eq. (31): ve = v - v_bar, omegae = omega - omega_bar.

    Parameters
    ----------
    v, omega : the robot's speed and turn rate, states of (29)
    v_bar, omega_bar : nominal velocities (30)

    Returns
    -------
    (ve, omegae) [m/s, rad/s].
    """
    return v - v_bar, omega - omega_bar


def formation_forces(
    dv_bar: F, domega_bar: F, xe: F, ve: F, omegae: F, c_vx: F, c_vv: F, c_omega: F, mass: F, inertia: F
) -> tuple[F, F]:
    """Dynamic formation law, Eq. (36).

    F_i = m_i (dv_bar_i/dt + c^vx_i xe_i - c^vv_i ve_i),  tau_i = J_i (domega_bar_i/dt - c^omega_i omegae_i).

    Parameters
    ----------
    dv_bar, domega_bar : time derivatives of the nominal velocities (:func:`formation_velocity_rates`)
    xe : error (14) [m]
    ve, omegae : velocity errors (31)
    c_vx, c_vv, c_omega : gains of (36) (Table 2)
    mass, inertia : m_i [kg], J_i [kg m^2]

    Returns
    -------
    (F, tau) [N, N m].
    """
    return mass * (dv_bar + c_vx * xe - c_vv * ve), inertia * (domega_bar - c_omega * omegae)


def dynamic_formation_law(
    v_d: F, omega_d: F, dv_d: F, domega_d: F, s_x: F, s_y: F, s_theta: F, r_x: F, r_y: F, r_theta: F,
    xe: F, v: F, omega: F, c_vx: F, c_vv: F, c_omega: F, mass: F, inertia: F,
) -> tuple[F, F, F, F]:
    """The dynamic formation law from the coupled sums: (30), the exact rates of (30), (31) and (36).

    :func:`formation_velocities` gives v_bar, omega_bar (30); :func:`formation_velocity_rates` their
    exact rates; :func:`velocity_errors` ve, omegae (31); :func:`formation_forces` F, tau (36).

    Parameters
    ----------
    v_d, omega_d, dv_d, domega_d : desired speed, turn rate and their rates (13)
    s_x, s_y, s_theta : coupled sums of the errors (14)
    r_x, r_y, r_theta : coupled sums of the error rates (33)
    xe : error (14) [m]
    v, omega : the robot's speed and turn rate, states of (29)
    c_vx, c_vv, c_omega : gains of (36)
    mass, inertia : m_i [kg], J_i [kg m^2]

    Returns
    -------
    (v_bar, omega_bar, F, tau) [m/s, rad/s, N, N m].
    """
    v_bar, omega_bar = formation_velocities(v_d, omega_d, s_x, s_y, s_theta)
    dv_bar, domega_bar = formation_velocity_rates(dv_d, omega_d, domega_d, s_y, r_x, r_y, r_theta)
    ve, omegae = velocity_errors(v, omega, v_bar, omega_bar)
    force, torque = formation_forces(dv_bar, domega_bar, xe, ve, omegae, c_vx, c_vv, c_omega, mass, inertia)
    return v_bar, omega_bar, force, torque


#: Every function of this module: the engine has numba compile each of them (:func:`vsform.engine._jit.jitable`).
FUNCTIONS = (
    rotated_place_rates, desired_point, body_frame, heading_vector, desired_motion, desired_velocity,
    body_error, error_rate,
    formation_velocities, formation_velocity_rates, velocity_errors, formation_forces, dynamic_formation_law,
)
