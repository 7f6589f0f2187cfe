"""A :class:`~vsform.result.Result` from the states of a run: the closed loop evaluated along them.

Every driver (the adaptive simulator, the fixed-step engines) records through :func:`record`, so the
velocities, errors and forces of a result are those of the same :meth:`System.evaluate` that the laws
(16)/(36) define.
"""

from __future__ import annotations

import numpy as np

from vsform.core.closed_loop import System
from vsform.result import Result


def record(system: System, t: np.ndarray, states: np.ndarray, scenario: dict, info: dict) -> Result:
    """Evaluate the closed loop along recorded states and pack a :class:`Result`."""
    ev = system.evaluate(t, states)
    d = ev.desired
    dynamic = system.law == "dynamic"
    return Result(
        t=t,
        pose=states[..., :3].copy(),
        velocity=np.stack([ev.v, ev.omega], axis=-1),
        desired=np.stack([d.x, d.y, d.theta], axis=-1),
        desired_velocity=np.stack([d.v, d.omega], axis=-1),
        error=ev.error,
        place=np.ascontiguousarray(d.place),
        force=np.stack([ev.force, ev.torque], axis=-1) if dynamic else None,  # type: ignore[list-item]
        velocity_error=np.stack([ev.v - ev.v_bar, ev.omega - ev.omega_bar], axis=-1) if dynamic else None,
        names=system.names,
        law=system.law,
        scenario=scenario,
        info=info,
    )
