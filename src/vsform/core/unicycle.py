"""Robot models: the kinematic unicycle, Eq. (10), and the dynamic unicycle, Eq. (29).

State layouts are robot-first: kinematic ``(N, 3)`` = (x, y, theta); dynamic ``(N, 5)`` =
(x, y, theta, v, omega). Headings are integrated, never wrapped.
"""

from __future__ import annotations

import numpy as np


def kinematic_unicycle(pose: np.ndarray, v: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """Kinematic unicycle, Eq. (10): dx = v cos(theta), dy = v sin(theta), dtheta = omega.

    Parameters
    ----------
    pose : (..., N, 3) poses (x, y, theta) [m, m, rad]
    v, omega : (..., N) forward speed [m/s] and turn rate [rad/s]

    Returns
    -------
    (..., N, 3) time derivative of the pose.
    """
    theta = pose[..., 2]
    return np.stack([v * np.cos(theta), v * np.sin(theta), omega], axis=-1)


def dynamic_unicycle(
    state: np.ndarray, force: np.ndarray, torque: np.ndarray, mass: np.ndarray, inertia: np.ndarray
) -> np.ndarray:
    """Dynamic unicycle, Eq. (29): Eq. (10) plus dv = F / m, domega = tau / J.

    Parameters
    ----------
    state : (..., N, 5) (x, y, theta, v, omega)
    force, torque : (..., N) inputs F [N] and tau [N m]
    mass, inertia : (N,) m_i [kg] and J_i [kg m^2]

    Returns
    -------
    (..., N, 5) time derivative of the state.
    """
    v, omega = state[..., 3], state[..., 4]
    kin = kinematic_unicycle(state[..., :3], v, omega)
    return np.concatenate([kin, (force / mass)[..., None], (torque / inertia)[..., None]], axis=-1)


def unicycle_closed_form(pose0: np.ndarray, v: float, omega: float, t: np.ndarray) -> np.ndarray:
    """Exact pose of a unicycle driven at constant (v, omega) from ``pose0``: a circle of radius v/omega.

    Returns an array of shape ``t.shape + (3,)``; for omega = 0 the straight line.
    """
    x0, y0, th0 = pose0
    t = np.asarray(t, dtype=float)
    th = th0 + omega * t
    if omega == 0.0:
        return np.stack([x0 + v * t * np.cos(th0), y0 + v * t * np.sin(th0), th], axis=-1)
    r = v / omega
    return np.stack([x0 + r * (np.sin(th) - np.sin(th0)), y0 - r * (np.cos(th) - np.cos(th0)), th], axis=-1)
