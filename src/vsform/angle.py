"""Continuous (unwrapped) angles of time.

``atan2`` returns angles in (-pi, pi]; the paper's error coordinates need headings continued in time
(equations.md, Note on (14)). :class:`AngleContinuation` turns a wrapped angle function of time into a
continuous one: it keeps an unwrapped table on a fine grid (extended on demand) and adds to each
pointwise ``atan2`` value the multiple of 2*pi that brings it next to the table. The returned value is
the exact ``atan2`` value plus an integer multiple of 2*pi; the table only chooses the integer.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from vsform.errors import SimulationError

TWO_PI = 2.0 * np.pi
_CHUNK = 20_000  # grid points evaluated at once when the table is extended
MIN_STEP = 1e-5
"""Finest grid step [s]: an angle that still turns by more than 1 rad within it is singular."""


class AngleContinuation:
    """Continue wrapped angles ``wrapped(t)`` of shape ``t.shape + extra`` continuously in t >= t0.

    Parameters
    ----------
    wrapped : callable
        ``wrapped(t)`` for a 1-D array t returns angles of shape ``(len(t),) + extra`` in (-pi, pi].
    t0 : float
        Start of time; the angle at t0 is the branch of ``atan2`` itself.
    step : float
        Grid step [s] of the continuation table. It must be small enough that the angle changes by
        less than pi between grid points; the table is refined automatically where it does not.
    """

    def __init__(
        self,
        wrapped: Callable[[np.ndarray], np.ndarray],
        t0: float = 0.0,
        step: float = 0.01,
        label: str = "the angle",
    ) -> None:
        self._wrapped = wrapped
        self._t0 = float(t0)
        self._base_step = self._step = float(step)
        self._label = label
        first = np.asarray(wrapped(np.array([self._t0])), dtype=float)
        self._n = 1
        self._gbuf = np.array([self._t0])
        self._tbuf = first.astype(np.float32)
        self._extend(self._t0 + 100.0 * self._step)

    def _extend(self, t_max: float) -> None:
        """Extend the table past ``t_max`` (with a 25 % margin), in chunks to bound memory.

        Where the angle turns by more than 1 rad between grid points the stretch is refined (step / 8,
        coarsened again afterwards). An angle that still jumps at a step of ``MIN_STEP`` is the direction
        of a velocity passing through zero: a ``SimulationError`` names the time (and the robot, for a
        table with one column per robot), instead of tabulating the rest of the run ever more finely.
        """
        target = t_max + 0.25 * (t_max - self._grid[-1]) + 16 * self._step
        while self._grid[-1] < target:
            n_new = min(_CHUNK, int(np.ceil((target - self._grid[-1]) / self._step)) + 1)
            grid = self._grid[-1] + self._step * np.arange(1, n_new + 1)
            with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
                raw = np.asarray(self._wrapped(grid), dtype=float)
            finite = np.all(np.isfinite(raw.reshape(n_new, -1)), axis=1)
            if not finite.all():
                k = int(np.argmin(finite))
                if grid[k] > t_max:  # beyond what was asked for: tabulate up to there, no further
                    self._append(grid[:k], np.unwrap(np.concatenate([self._table[-1:].astype(float), raw[:k]], axis=0),
                                                     axis=0)[1:])
                    return
                col = int(np.argmin(np.isfinite(raw.reshape(n_new, -1)[k])))
                who = f" for robot {col + 1}" if self._table.ndim == 2 else ""
                raise SimulationError(
                    f"{self._label}{who} is not finite at t = {grid[k]:.6g} s: the motion it is the direction "
                    "of blows up there (is every expression of the scenario finite over the run?)",
                    time=float(grid[k]), robot=col + 1 if self._table.ndim == 2 else None,
                )
            seq = np.unwrap(np.concatenate([self._table[-1:].astype(float), raw], axis=0), axis=0)
            jumps = np.abs(np.diff(seq, axis=0)).reshape(n_new, -1)
            bad = np.nonzero(np.nanmax(jumps, axis=1, initial=0.0) > 1.0)[0]
            if bad.size == 0:
                self._append(grid, seq[1:])
                self._step = min(8.0 * self._step, self._base_step)
                continue
            k = int(bad[0])
            self._append(grid[:k], seq[1 : k + 1])  # the good stretch before the jump
            if self._step <= MIN_STEP:
                col = int(np.nanargmax(jumps[k]))
                who = f" for robot {col + 1}" if self._table.ndim == 2 else ""
                raise SimulationError(
                    f"{self._label}{who} turns by {jumps[k, col]:.3g} rad within {self._step:.2g} s near "
                    f"t = {grid[k]:.6g} s: the velocity it is the direction of passes through zero there "
                    "(Eq. (13) is singular; the theorems assume v_d != 0)",
                    time=float(grid[k]), robot=col + 1 if self._table.ndim == 2 else None,
                )
            self._step /= 8.0

    @property
    def _grid(self) -> np.ndarray:
        return self._gbuf[: self._n]

    @property
    def _table(self) -> np.ndarray:
        return self._tbuf[: self._n]

    def _append(self, grid: np.ndarray, values: np.ndarray) -> None:
        """Append rows in place (capacity grown by a quarter: one table's worth of memory, not two copies).

        The table is float32: it only chooses the branch ``2 pi k`` of a wrapped angle (the angle itself
        is returned exactly, in float64, from its wrapped value), and the continuation keeps neighbouring
        grid values within 1 rad -- far from the pi at which a rounding of 1e-7 relative could change k.
        """
        m = grid.size
        if not m:
            return
        n = self._n
        if n + m > self._gbuf.size:
            cap = max(n + m, int(1.25 * self._gbuf.size) + 64)
            gbuf = np.empty(cap)
            gbuf[:n] = self._gbuf[:n]
            tbuf = np.empty((cap, *self._tbuf.shape[1:]), dtype=np.float32)
            tbuf[:n] = self._tbuf[:n]
            self._gbuf, self._tbuf = gbuf, tbuf
        self._gbuf[n : n + m] = grid
        self._tbuf[n : n + m] = values
        self._n = n + m

    def table(self, t_max: float) -> tuple[np.ndarray, np.ndarray]:
        """The continuation table, extended to cover [t0, t_max]: (grid (n_g,), unwrapped angles (n_g, ...))."""
        if t_max > self._grid[-1]:
            self._extend(float(t_max))
        return self._grid, self._table

    def __call__(self, t: np.ndarray, wrapped_values: np.ndarray) -> np.ndarray:
        """Continuous angles at times ``t`` (1-D) given their wrapped values there."""
        t = np.asarray(t, dtype=float)
        if t.size and np.max(t) > self._grid[-1]:
            self._extend(float(np.max(t)))
        idx = np.clip(np.searchsorted(self._grid, t), 1, len(self._grid) - 1)
        t_a, t_b = self._grid[idx - 1], self._grid[idx]
        w = ((t - t_a) / (t_b - t_a)).reshape((-1,) + (1,) * (self._table.ndim - 1))
        approx = (1.0 - w) * self._table[idx - 1].astype(float) + w * self._table[idx].astype(float)
        k = np.round((approx - wrapped_values) / TWO_PI)
        return wrapped_values + TWO_PI * k
