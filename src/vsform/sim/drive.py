"""Differential drive: (v, omega) <-> wheel speeds, (F, tau) <-> wheel torques, limits, quantisation.

A differential-drive robot with wheel radius r and axle length L moves as the unicycle (10) with

    v = r (w_R + w_L) / 2,        omega = r (w_R - w_L) / L,
    w_R = (v + omega L / 2) / r,  w_L = (v - omega L / 2) / r,

(w_R, w_L the right and left wheel speeds [rad/s]); the dynamic unicycle (29) with wheel torques
T_R, T_L has F = (T_R + T_L) / r and tau = (T_R - T_L) L / (2 r). Arrays broadcast: per-robot
parameters of shape (N,) against commands of shape (..., N).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vsform.config.profiles import RobotProfile
from vsform.config.realistic import SaturationPolicy


def wheel_speeds(v: np.ndarray, omega: np.ndarray, r: np.ndarray, L: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Right and left wheel speeds [rad/s] giving the unicycle velocities (v, omega) [m/s, rad/s]."""
    half = 0.5 * omega * L
    return (v + half) / r, (v - half) / r


def body_velocity(right: np.ndarray, left: np.ndarray, r: np.ndarray, L: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unicycle velocities (v, omega) of wheel speeds (right, left): the inverse of :func:`wheel_speeds`."""
    return 0.5 * r * (right + left), r * (right - left) / L


def wheel_torques(force: np.ndarray, torque: np.ndarray, r: np.ndarray, L: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Right and left wheel torques [N m] giving the force F [N] and torque tau [N m] of (29)."""
    return r * (0.5 * force + torque / L), r * (0.5 * force - torque / L)


def body_force(right: np.ndarray, left: np.ndarray, r: np.ndarray, L: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(F, tau) of wheel torques (right, left): the inverse of :func:`wheel_torques`."""
    return (right + left) / r, 0.5 * L * (right - left) / r


def saturate(
    right: np.ndarray, left: np.ndarray, limit: np.ndarray, policy: SaturationPolicy
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Keep both wheels within ``|w| <= limit`` by the rule ``policy``.

    Parameters
    ----------
    right, left : (..., N) wheel speeds (or torques)
    limit : (N,) per-robot limit, ``inf`` where none binds
    policy : ``"scale"`` keeps the ratio right/left (so the curvature omega/v); ``"clip"`` clips each
        wheel alone; ``"turn_first"`` keeps the difference right - left (so omega, or tau) while it fits,
        reducing the common part (v, or F).

    Returns
    -------
    right, left, saturated : the limited values and a boolean array, True where a limit was binding.
    """
    right = np.asarray(right, dtype=float)
    left = np.asarray(left, dtype=float)
    peak = np.maximum(np.abs(right), np.abs(left))
    saturated = peak > limit
    if policy == "scale":
        factor = np.where(saturated, limit / np.where(saturated, peak, 1.0), 1.0)
        return right * factor, left * factor, saturated
    if policy == "clip":
        return np.clip(right, -limit, limit), np.clip(left, -limit, limit), saturated
    if policy == "turn_first":
        mean = 0.5 * (right + left)
        diff = 0.5 * (right - left)
        diff_s = np.clip(diff, -limit, limit)
        room = limit - np.abs(diff_s)
        mean_s = np.clip(mean, -room, room)
        out_r = np.where(saturated, mean_s + diff_s, right)
        out_l = np.where(saturated, mean_s - diff_s, left)
        return out_r, out_l, saturated
    raise ValueError(f"unknown saturation policy {policy!r}; expected scale, clip or turn_first")


def quantise(speed: np.ndarray, step: np.ndarray, limit: np.ndarray) -> np.ndarray:
    """Stepper quantisation: round wheel speeds to integer multiples of ``step`` (one step/s) [rad/s],
    then keep them within ``limit`` (the largest whole number of steps/s not above it).

    ``step`` (N,) may be ``nan`` for robots without steppers (left unchanged).
    """
    has = np.isfinite(step)
    safe = np.where(has, step, 1.0)
    cap = np.floor(limit / safe + 1e-9)
    n = np.clip(np.rint(speed / safe), -cap, cap)
    return np.where(has, n * safe, speed)


@dataclass(frozen=True)
class WheelModel:
    """Per-robot wheel parameters, as arrays (N,); robots without a profile pass commands unchanged.

    Build with :meth:`from_profiles`.
    """

    has_profile: np.ndarray  # bool (N,)
    r: np.ndarray
    L: np.ndarray
    speed_limit: np.ndarray  # inf: none
    torque_limit: np.ndarray
    step: np.ndarray  # nan: continuous

    @classmethod
    def from_profiles(cls, profiles: list[RobotProfile | None]) -> WheelModel:
        def arr(f, default: float) -> np.ndarray:
            return np.array([default if p is None or f(p) is None else f(p) for p in profiles], dtype=float)

        return cls(
            has_profile=np.array([p is not None for p in profiles]),
            r=arr(lambda p: p.wheel_radius, 1.0),
            L=arr(lambda p: p.axle_length, 1.0),
            speed_limit=arr(lambda p: p.max_wheel_speed, np.inf),
            torque_limit=arr(lambda p: p.max_wheel_torque, np.inf),
            step=arr(lambda p: p.wheel_step, np.nan),
        )

    def velocity_command(
        self, v: np.ndarray, omega: np.ndarray, policy: SaturationPolicy, quantised: bool
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """What the wheels do with a commanded (v, omega) (N,): wheel speeds (N, 2) (right, left),
        the resulting (v, omega) (N, 2), and where a limit bound (N,)."""
        right, left = wheel_speeds(v, omega, self.r, self.L)
        right, left, sat = saturate(right, left, self.speed_limit, policy)
        if quantised:
            right = quantise(right, self.step, self.speed_limit)
            left = quantise(left, self.step, self.speed_limit)
        v_out, w_out = body_velocity(right, left, self.r, self.L)
        p = self.has_profile
        body = np.stack([np.where(p, v_out, v), np.where(p, w_out, omega)], axis=-1)
        return np.stack([right, left], axis=-1), body, sat & p

    def force_command(
        self, force: np.ndarray, torque: np.ndarray, policy: SaturationPolicy
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """What the wheels do with a commanded (F, tau) (N,): wheel torques (N, 2), the resulting
        (F, tau) (N, 2), and where a limit bound (N,). No quantisation (steppers quantise speed)."""
        right, left = wheel_torques(force, torque, self.r, self.L)
        right, left, sat = saturate(right, left, self.torque_limit, policy)
        f_out, t_out = body_force(right, left, self.r, self.L)
        p = self.has_profile
        body = np.stack([np.where(p, f_out, force), np.where(p, t_out, torque)], axis=-1)
        return np.stack([right, left], axis=-1), body, sat & p
