"""Tracking errors in each robot's body frame (Kanayama), Eq. (14), and their rates, Eqs. (15)/(33)."""

from __future__ import annotations

import numpy as np

from vsform.core import arith


def tracking_error(
    pose: np.ndarray, x_d: np.ndarray, y_d: np.ndarray, theta_d: np.ndarray
) -> np.ndarray:
    """Error coordinates, Eq. (14).

    xe = cos(theta) (x_d - x) + sin(theta) (y_d - y),
    ye = -sin(theta) (x_d - x) + cos(theta) (y_d - y),
    thetae = theta_d - theta (NOT wrapped: both headings are continuous in t).

    Parameters
    ----------
    pose : (..., N, 3) robot poses
    x_d, y_d, theta_d : (..., N) desired pose

    Returns
    -------
    (..., N, 3) (xe, ye, thetae) [m, m, rad].
    """
    th = pose[..., 2]
    return np.stack(arith.body_error(x_d, y_d, theta_d, pose[..., 0], pose[..., 1], th, np.cos(th), np.sin(th)),
                    axis=-1)


def tracking_error_rate(
    error: np.ndarray, v: np.ndarray, omega: np.ndarray, v_d: np.ndarray, omega_d: np.ndarray
) -> np.ndarray:
    """Open-loop error dynamics, Eq. (15) (equivalently (33) with v = v_bar + ve, omega = omega_bar + omegae).

    dxe = omega ye - v + v_d cos(thetae), dye = -omega xe + v_d sin(thetae), dthetae = omega_d - omega.

    Parameters
    ----------
    error : (..., N, 3) (xe, ye, thetae)
    v, omega : (..., N) the robots' actual speed and turn rate
    v_d, omega_d : (..., N) desired speed and turn rate

    Returns
    -------
    (..., N, 3) time derivative of the error.
    """
    the = error[..., 2]
    return np.stack(
        arith.error_rate(error[..., 0], error[..., 1], np.cos(the), np.sin(the), v, omega, v_d, omega_d), axis=-1
    )
