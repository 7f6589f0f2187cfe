"""The time base: the output grid of every run, the control instants of the sampled loops and the event-time key
they are compared by.

The sampled-data loop (:mod:`vsform.sim.sampled`), the network model (:mod:`vsform.sim.network`) and the
distributed runtime (:mod:`vsform.runtime`) all decide "has this frame / message arrived by control
instant k?" by comparing times. Floating-point sums such as ``k * h`` and ``j * T_s + latency`` that are
equal on paper differ in the last bits, so every comparison goes through :func:`time_key` (times rounded
to 1 ns), and every control grid comes from :func:`instants`: one definition for all three.
"""

from __future__ import annotations

import math

import numpy as np


def time_key(t: np.ndarray | float) -> np.ndarray:
    """Event times rounded to 1 ns, so that k*h and j*T_s + latency meet exactly when they should."""
    return np.round(np.asarray(t, dtype=float), 9)


def instants(period: float, duration: float) -> np.ndarray:
    """The sample instants 0, T, 2T, ... up to and including ``duration`` (to 1e-9 of a period)."""
    if not period > 0.0:
        raise ValueError(f"instants: the period must be > 0; got {period}")
    return period * np.arange(int(math.floor(duration / period + 1e-9)) + 1)


def output_grid(duration: float, step: float) -> np.ndarray:
    """Times 0, step, 2 step, ... up to ``duration`` (included when it is a multiple of step)."""
    n = int(np.floor(duration / step + 1e-9))
    grid = step * np.arange(n + 1)
    if duration - grid[-1] > 1e-9 * max(1.0, duration):
        grid = np.append(grid, duration)
    return grid
