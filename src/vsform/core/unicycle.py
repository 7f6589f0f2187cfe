"""Robot models: the kinematic unicycle, Eq. (10), and the dynamic unicycle, Eq. (29), with their exact
steps under a zero-order hold (the sampled-data loop and the runtime's world advance robots with them).

State layouts are robot-first: kinematic ``(N, 3)`` = (x, y, theta); dynamic ``(N, 5)`` =
(x, y, theta, v, omega). Headings are integrated, never wrapped.
"""

from __future__ import annotations

import math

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


def advance_kinematic(pose: np.ndarray, v: np.ndarray, omega: np.ndarray, dt: float) -> np.ndarray:
    """Exact solution of the kinematic unicycle (10) over ``dt`` at constant (v, omega).

    x(dt) = x + v dt sinc(omega dt / 2) cos(theta + omega dt / 2), likewise y with sin, and
    theta(dt) = theta + omega dt; sinc(u) = sin(u)/u is evaluated stably, so omega -> 0 is the line.

    Parameters
    ----------
    pose : (N, 3); v, omega : (N,); dt [s]. Returns the new (N, 3).
    """
    half = 0.5 * omega * dt
    mid = pose[:, 2] + half
    s = v * dt * np.sinc(half / np.pi)
    return np.stack([pose[:, 0] + s * np.cos(mid), pose[:, 1] + s * np.sin(mid), pose[:, 2] + 2.0 * half], axis=-1)


_GL_X, _GL_W = np.polynomial.legendre.leggauss(8)


def advance_dynamic(
    state: np.ndarray, force: np.ndarray, torque: np.ndarray, mass: np.ndarray, inertia: np.ndarray, dt: float
) -> np.ndarray:
    """Solution of the dynamic unicycle (29) over ``dt`` at constant (F, tau).

    v and omega are linear in time and theta quadratic (exact); x and y are the integrals of
    v cos(theta), v sin(theta), by composite 8-point Gauss-Legendre quadrature on panels over which the
    heading turns by at most 0.25 rad (error far below 1e-14 relative).

    Parameters
    ----------
    state : (N, 5) (x, y, theta, v, omega); force, torque, mass, inertia : (N,); dt [s].
    """
    a = force / mass
    alpha = torque / inertia
    v0, w0, th0 = state[:, 3], state[:, 4], state[:, 2]
    turn = float(np.max(np.abs(w0) * dt + 0.5 * np.abs(alpha) * dt * dt, initial=0.0))
    panels = max(1, math.ceil(turn / 0.25))
    edges = np.linspace(0.0, dt, panels + 1)
    half = 0.5 * (edges[1:] - edges[:-1])
    s = ((edges[:-1] + half)[:, None] + half[:, None] * _GL_X[None, :]).ravel()[:, None]  # (nodes, 1)
    w = (half[:, None] * _GL_W[None, :]).ravel()[:, None]
    v = v0 + a * s
    th = th0 + w0 * s + 0.5 * alpha * s * s
    dx = np.sum(w * v * np.cos(th), axis=0)
    dy = np.sum(w * v * np.sin(th), axis=0)
    return np.stack(
        [state[:, 0] + dx, state[:, 1] + dy, th0 + w0 * dt + 0.5 * alpha * dt * dt, v0 + a * dt, w0 + alpha * dt],
        axis=-1,
    )
