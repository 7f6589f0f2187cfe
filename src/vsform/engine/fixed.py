"""The fixed-step driver: chunks of RK4 steps of an :class:`~vsform.engine.ensemble.Ensemble`, perturbations
at step boundaries, decimated output held in memory or streamed to a ``.npy`` file.

Memory is O(B (N + E)) for the state, the gains and the work arrays, plus O(n_out B N K) for the
output when it is held in memory (nothing of it when it is streamed), plus the virtual-centre signals
of one chunk of steps (O(steps per chunk), independent of N).
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal, Protocol

import numpy as np

from vsform.core import arith
from vsform.engine import kernels, member_blocks, stencil
from vsform.engine import order as memory_order
from vsform.engine._jit import HAVE_NUMBA, max_threads, threads
from vsform.engine.ensemble import Ensemble
from vsform.engine.kernels import SIGNALS
from vsform.engine.numpy_path import NumpyStepper
from vsform.errors import ScenarioError, SimulationError
from vsform.timebase import output_grid

Backend = Literal["auto", "numpy", "numba"]


@dataclass(frozen=True)
class EngineOptions:
    """Settings of the fixed-step engine.

    Attributes
    ----------
    step : float
        RK4 step h [s]. The duration, the output step and every perturbation time must be multiples of it.
    law_evaluation : 'stage' or 'hold'
        'stage': the law is evaluated at every RK4 stage (the continuous closed loop, 4th order);
        'hold': once per step and held over it (a sampled-data controller of period h).
    backend : 'auto', 'numpy' or 'numba'
        'auto' is numba when installed (extra ``[fast]``), else numpy.
    output_step : float or None
        Decimation of the output [s] (a multiple of ``step``); None: the ensemble's output step.
    chunk_steps : int
        Most RK4 steps per call of the hot loop (bounds the memory of the virtual-centre signals).
    max_output_bytes : int
        Most bytes of output buffered between writes to the sink.
    threads : int or None
        Threads of the compiled engine (None: all of numba's, ``NUMBA_NUM_THREADS``, by default every
        core). An ensemble of at least as many members as threads is split by members (by blocks of
        members with ``inner_loop`` 'members'), a big formation by robots (:func:`thread_plan`); too
        little work runs on one thread. The results are bit for bit the same for any number of threads.
        The numpy backend runs on one thread whatever this says.
    order : 'auto', 'rcm', 'hilbert' or 'none'
        The robots' internal numbering (memory order, :mod:`vsform.engine.order`): reverse
        Cuthill-McKee of the graph, a Hilbert curve through the places at t = 0, or the user's own.
        'auto': the user's below 4096 robots or where it is already local (rings, grids), else RCM.
        Internal only: inputs are permuted before the kernels and the states back after them, and the
        results are bit for bit those of 'none'.
    inner_loop : 'auto', 'members' or 'robots'
        What the compiled engine's innermost loops run across: 'robots', one member at a time (the general
        path, :mod:`vsform.engine.kernels`); 'members', blocks of members of one formation laid out
        structure-of-arrays (:mod:`vsform.engine.member_blocks`: for ensembles of small formations, where
        a loop over a few robots is too short to vectorise). 'auto': 'members' for ensembles of at most
        :data:`BLOCK_MAX_ROBOTS` robots whose blocks are well filled (:func:`inner_loop_of`), else
        'robots'. Bit for bit the same results either way. The numpy backend ignores it.
    coupling_rows : 'auto' or 'csr'
        How the compiled engine walks the rows of (18)-(20) one member at a time: 'auto' runs rows that
        form a stencil -- the neighbours of robot i at fixed offsets, as in rings, paths and grids in
        their own numbering -- in loops without gathers that vectorise (:mod:`vsform.engine.stencil`),
        for formations of at least :data:`vsform.engine.stencil.MIN_ROBOTS` robots, and the others
        through the CSR loop; 'csr': every row through the CSR loop. Bit for bit the same results either
        way. The numpy backend and blocks of members ignore it.
    """

    step: float = 0.01
    law_evaluation: Literal["stage", "hold"] = "stage"
    backend: Backend = "auto"
    output_step: float | None = None
    chunk_steps: int = 2048
    max_output_bytes: int = 32 * 2**20
    threads: int | None = None
    order: memory_order.Order = "auto"
    inner_loop: Literal["auto", "members", "robots"] = "auto"
    coupling_rows: Literal["auto", "csr"] = "auto"

    def resolved_threads(self) -> int:
        """The threads asked for: ``threads``, or all of numba's pool; checked against the pool."""
        most = max_threads()
        if self.threads is None:
            return most
        if isinstance(self.threads, bool) or not isinstance(self.threads, int | np.integer) or self.threads < 1:
            raise ScenarioError(f"engine.threads: expected a positive integer or None; got {self.threads!r}")
        if int(self.threads) > most:
            raise ScenarioError(
                f"engine.threads: {self.threads} threads asked for, numba's pool has {most} "
                "(NUMBA_NUM_THREADS; set it before numba is imported to have more)")
        return int(self.threads)

    def resolved_backend(self) -> str:
        if self.backend == "auto":
            return "numba" if HAVE_NUMBA else "numpy"
        if self.backend == "numba" and not HAVE_NUMBA:
            raise ScenarioError("engine.backend: 'numba' needs the extra [fast] (pip install 'vsform[fast]')")
        if self.backend not in ("numpy", "numba"):
            raise ScenarioError(f"engine.backend: expected auto, numpy or numba; got {self.backend!r}")
        return self.backend


class Sink(Protocol):
    """Where the decimated states go: ``open`` once, ``write`` blocks in time order, ``close``."""

    def open(self, n_out: int, shape: tuple[int, int, int]) -> None: ...
    def write(self, start: int, block: np.ndarray) -> None: ...
    def close(self, ok: bool) -> np.ndarray | None: ...


@dataclass
class MemorySink:
    """Holds all output states in one array (n_out, B, N, K)."""

    array: np.ndarray | None = None

    def open(self, n_out: int, shape: tuple[int, int, int]) -> None:
        self.array = np.empty((n_out, *shape))

    def write(self, start: int, block: np.ndarray) -> None:
        self.array[start : start + len(block)] = block  # type: ignore[index]

    def close(self, ok: bool) -> np.ndarray | None:
        return self.array


@dataclass
class NpySink:
    """Streams the output states to a ``.npy`` file (n_out, B, N, K), written beside it and renamed onto
    ``path`` only when the run completes (nothing half-written). ``close`` returns a read-only memmap."""

    path: Path
    _tmp: Path | None = field(default=None, repr=False)
    _map: np.memmap | None = field(default=None, repr=False)

    def open(self, n_out: int, shape: tuple[int, int, int]) -> None:
        self.path = Path(self.path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, name = tempfile.mkstemp(prefix=f".{self.path.name}.", suffix=".tmp", dir=self.path.parent)
        os.close(fd)
        self._tmp = Path(name)
        self._map = np.lib.format.open_memmap(self._tmp, mode="w+", dtype=np.float64, shape=(n_out, *shape))

    def write(self, start: int, block: np.ndarray) -> None:
        self._map[start : start + len(block)] = block  # type: ignore[index]

    def close(self, ok: bool) -> np.ndarray | None:
        assert self._map is not None and self._tmp is not None
        self._map.flush()
        del self._map
        self._map = None
        if not ok:
            self._tmp.unlink(missing_ok=True)
            return None
        os.replace(self._tmp, self.path)
        return np.load(self.path, mmap_mode="r")


@dataclass(frozen=True)
class EngineOutput:
    """Decimated states of an ensemble: ``t`` (n_out,) [s], ``state`` (n_out, B, N, K) (robot-first, time-first)."""

    t: np.ndarray
    state: np.ndarray
    law: str
    info: dict

    def member(self, b: int) -> np.ndarray:
        """States (n_out, N, K) of member b."""
        return np.asarray(self.state[:, b])


#: Least robots per thread for splitting one formation's robots (below it, the per-pass start of the
#: threads costs more than it saves), and least robot-steps of work per step (B N) for any split.
MIN_ROBOTS_PER_PART = 2048
MIN_WORK = 4096


def thread_plan(threads: int, n_members: int, n_robots: int) -> tuple[str, int]:
    """How the compiled engine uses ``threads``: ('serial', 1), ('members', parts) -- members split into
    contiguous parts, one per thread -- or ('robots', parts) -- each member's robots split, one region
    per pass over them. Depends on the sizes only, never on the machine's state; the results do not
    depend on it at all."""
    if threads <= 1 or n_members * n_robots < MIN_WORK:
        return "serial", 1
    if n_members >= threads:
        return "members", threads
    parts = min(threads, n_robots // MIN_ROBOTS_PER_PART)
    if parts >= 2:
        return "robots", parts
    if n_members >= 2:
        return "members", min(threads, n_members)
    return "serial", 1


#: ``inner_loop="auto"`` lays members out across the inner loop (:mod:`vsform.engine.member_blocks`) for
#: formations of at most :data:`BLOCK_MAX_ROBOTS` robots whose blocks hold on average at least
#: :data:`BLOCK_MIN_FILL` members (members of one formation share a block; a study whose every member has a
#: formation of its own gets blocks of one), :data:`BLOCK_MIN_FILL_SMALL` up to :data:`BLOCK_SMALL_ROBOTS`
#: robots. Measured (docs/performance.md): blocks of 32+ members are faster than one member at a time up to
#: N = 3000 (64 against 74 ns per robot-step there, 41 against 98 at N = 100, 31 against 920 at N = 3); blocks
#: of 16 lose from N = 100 on.
BLOCK_MAX_ROBOTS = 512
BLOCK_MIN_FILL = 16
BLOCK_SMALL_ROBOTS = 32
BLOCK_MIN_FILL_SMALL = 4


def inner_loop_of(inner_loop: str, n_members: int, n_robots: int, nnz: int, form_of: np.ndarray) -> str:
    """'members' or 'robots': what :attr:`EngineOptions.inner_loop` means for an ensemble of these sizes
    (compiled engine only; the numpy backend vectorises over members and robots at once anyway).

    Raises
    ------
    ScenarioError
        For a value other than 'auto', 'members' or 'robots'.
    """
    if inner_loop in ("members", "robots"):
        return inner_loop
    if inner_loop != "auto":
        raise ScenarioError(f"engine.inner_loop: expected auto, members or robots; got {inner_loop!r}")
    if n_members < 2 or n_robots > BLOCK_MAX_ROBOTS:
        return "robots"
    width = member_blocks.width_for(n_robots, nnz)
    counts = np.bincount(np.asarray(form_of, dtype=np.int64))
    n_blocks = int(np.sum(-(-counts[counts > 0] // width)))
    fill = BLOCK_MIN_FILL_SMALL if n_robots <= BLOCK_SMALL_ROBOTS else BLOCK_MIN_FILL
    return "members" if n_members >= fill * n_blocks else "robots"


def _multiple(value: float, step: float, what: str) -> int:
    n = round(value / step)
    if n < 0 or abs(n * step - value) > 1e-9 * max(1.0, abs(value)):
        raise ScenarioError(f"engine.step: {what} {value:g} s is not a multiple of the step {step:g} s")
    return int(n)


def output_times(duration: float, output_step: float, n_total: int, every: int, h: float) -> np.ndarray:
    """The engine's output times: :func:`vsform.sim.integrate.output_grid` -- 0, output_step, 2 output_step, ...
    and the duration itself when it is not a multiple of the output step -- checked to fall on the
    engine's steps (multiples of ``every`` steps of ``h``, then step ``n_total``).

    Raises
    ------
    ScenarioError
        If the grid and the steps disagree (an output step within the tolerance of a multiple of h
        whose rounding error would add up over the run); naming the field and the values.
    """

    grid = output_grid(duration, output_step)
    steps = np.arange(0, n_total + 1, every)
    if steps[-1] != n_total:
        steps = np.append(steps, n_total)
    if grid.size != steps.size or np.abs(grid - steps * h).max() > 1e-9 * max(1.0, duration):
        raise ScenarioError(
            f"output_step: the output times of output_step {output_step!r} s over duration {duration!r} s "
            f"({grid.size}) do not fall on the engine's steps of {h!r} s (every {every} steps: {steps.size}); "
            "give an output step that is an exact multiple of the step")
    return grid


def vc_signals(ensemble: Ensemble, t: np.ndarray) -> np.ndarray:
    """Virtual-centre signals (G, n_t, 16) at times t (:data:`~vsform.engine.kernels.SIGNALS`)."""
    out = np.empty((len(ensemble.formations), t.size, len(SIGNALS)))
    for g, f in enumerate(ensemble.formations):
        smp = f.reference.sample(t)
        th = smp.theta
        c, s = np.cos(th[0]), np.sin(th[0])
        dx, dy = smp.pos[1, :, 0], smp.pos[1, :, 1]
        out[g, :, 0:8] = smp.pos.transpose(1, 0, 2).reshape(t.size, 8)
        out[g, :, 8:12] = th.T
        out[g, :, 12], out[g, :, 13] = c, s
        out[g, :, 14], out[g, :, 15] = arith.body_frame(dx, dy, c, s)
    return out


def place_signals(ensemble: Ensemble, t: np.ndarray, order: np.ndarray | None = None) -> tuple[np.ndarray, bool]:
    """Places and their derivatives (G, n_t or 1, 8, N) and whether they vary in time; with ``order``
    (:mod:`vsform.engine.order`), robots in the internal numbering (robot r is the user's ``order[r]``)."""
    varies = any(f.places is None for f in ensemble.formations)
    n = ensemble.n_robots
    out = np.zeros((len(ensemble.formations), t.size if varies else 1, 8, n))
    for g, f in enumerate(ensemble.formations):
        if f.places is not None:
            out[g, :, 0:2] = (f.places if order is None else f.places[order]).T
        else:
            p = f.shape(t)  # type: ignore[misc]  # (4, n_t, N, 2)
            if order is not None:
                p = p[:, :, order]
            out[g] = p.transpose(1, 0, 3, 2).reshape(t.size, 8, n)
    return out, varies


def initial_phase(ensemble: Ensemble) -> np.ndarray:
    """phi_i(0) = atan2 of the desired velocity in the VC frame (the branch at t = 0), (B, N)."""
    t = np.zeros(1)
    sig = vc_signals(ensemble, t)[:, 0]
    place, _ = place_signals(ensemble, t)
    P = place[:, 0]
    q1x, q1y, _, _, _, _ = arith.rotated_place_rates(
        sig[:, 9, None], sig[:, 10, None], sig[:, 11, None], P[:, 0], P[:, 1], P[:, 2], P[:, 3], P[:, 4], P[:, 5],
        P[:, 6], P[:, 7], False)
    hx, hy = arith.heading_vector(sig[:, 14, None], sig[:, 15, None], q1x, q1y)
    return np.arctan2(hy, hx)[ensemble.form_of].copy()


def run_ensemble(ensemble: Ensemble, options: EngineOptions | None = None, sink: Sink | None = None) -> EngineOutput:
    """Integrate every member of ``ensemble`` with fixed-step RK4 from t = 0 to its duration.

    Parameters
    ----------
    ensemble : Ensemble
    options : EngineOptions, optional
    sink : MemorySink or NpySink, optional
        Where the decimated states go (default: memory).

    Returns
    -------
    EngineOutput
        States at the times of :func:`vsform.sim.integrate.output_grid`: t = 0, output_step, ... and the
        duration when it is not a multiple of the output step (a sample at a perturbation time is taken
        just after the jump, as in :func:`vsform.sim.integrate.simulate`).

    Raises
    ------
    SimulationError
        Where a desired speed vanishes or a state becomes non-finite (names the member, time and robot).
    ScenarioError
        Where the duration, output step or a perturbation time is not a multiple of the step.
    """
    opt = options or EngineOptions()
    backend = opt.resolved_backend()
    h = float(opt.step)
    if not h > 0:
        raise ScenarioError(f"engine.step: expected a positive step; got {h!r}")
    # The memory order (vsform.engine.order): `ens` holds every per-robot array in the internal numbering;
    # the user's `ensemble` keeps the formations (its places are permuted where they are evaluated) and
    # the systems. Everything written to the sink or named in an error is in the user's numbering.
    perm = memory_order.choose(ensemble, opt.order)
    lay = memory_order.layout(ensemble, perm) if perm is not None else None
    ens = lay.ensemble if lay is not None else ensemble

    def user(a: np.ndarray, axis: int) -> np.ndarray:
        return a if lay is None else lay.to_user(a, axis)

    n_total = _multiple(ensemble.duration, h, "the duration")
    out_step = opt.output_step if opt.output_step is not None else ensemble.output_step
    every = max(1, _multiple(out_step, h, "the output step"))
    jump_steps: dict[int, list] = {}
    for j in ens.jumps:
        jump_steps.setdefault(_multiple(j.time, h, f"the perturbation time of member {j.member + 1}"), []).append(j)
    t_out = output_times(ensemble.duration, out_step, n_total, every, h)
    n_out = t_out.size
    B, N, K = ens.initial_state.shape
    sink = sink if sink is not None else MemorySink()
    sink.open(n_out, (B, N, K))
    ok = False
    try:
        z = ens.initial_state.astype(float, copy=True)
        phi = initial_phase(ensemble)
        if lay is not None:
            phi = np.ascontiguousarray(lay.to_internal(phi, 1))
        status = np.zeros(B, dtype=np.int64)
        status_info = np.zeros((B, 2))
        for j in jump_steps.get(0, []):
            z[j.member, j.robot, :3] += j.delta
        sink.write(0, user(z[None], 2))
        dynamic, hold = ens.law == "dynamic", opt.law_evaluation == "hold"
        if opt.law_evaluation not in ("stage", "hold"):
            raise ScenarioError(f"engine.law_evaluation: expected stage or hold; got {opt.law_evaluation!r}")
        stepper = None
        if backend == "numpy":
            stepper = NumpyStepper(ens.indptr, ens.indices, ens.coupling, ens.dynamic_gains,
                                   ens.mass, ens.inertia, ens.form_of, dynamic, hold,
                                   ens.min_speed)
        n_threads = opt.resolved_threads() if backend == "numba" else 1
        plan, parts = thread_plan(n_threads, B, N)
        across = inner_loop_of(opt.inner_loop, B, N, ens.nnz, ens.form_of) == "members" and backend == "numba"
        width = member_blocks.width_for(N, ens.nnz)
        if opt.coupling_rows not in ("auto", "csr"):
            raise ScenarioError(f"engine.coupling_rows: expected auto or csr; got {opt.coupling_rows!r}")
        rows = kernels.csr_rows(B, N)
        if stepper is None and not across and opt.coupling_rows == "auto" and N >= stencil.MIN_ROBOTS:
            rows = stencil.row_runs(ens.indptr, ens.indices, ens.coupling)
        per_out = max(1, B * N * K * 8)
        outs_per_chunk = max(1, opt.max_output_bytes // per_out)
        boundaries = sorted(set(jump_steps) | {n_total})
        s0 = 0
        while s0 < n_total:
            s1 = min(b for b in boundaries if b > s0)
            s1 = min(s1, s0 + max(1, opt.chunk_steps), (s0 // every + outs_per_chunk) * every)
            n = s1 - s0
            t = (2 * s0 + np.arange(2 * n + 1)) * (0.5 * h)
            sig = np.ascontiguousarray(vc_signals(ens, t))
            place, varies = place_signals(ensemble, t, None if lay is None else lay.order)
            out_base = s0 // every + 1
            buf = np.empty((s1 // every - s0 // every, B, N, K))
            if stepper is None:
                args = (n, s0, h, every, out_base, sig, place, varies, ens.form_of,
                        ens.indptr, ens.indices, ens.coupling, ens.dynamic_gains,
                        ens.mass, ens.inertia, dynamic, hold, ens.min_speed,
                        z, phi, buf, status, status_info)
                if across:
                    ptr, members = member_blocks.blocks_of(ens.form_of, np.flatnonzero(status == 0), width)
                    n_blocks = ptr.size - 1
                    b_parts = min(n_threads, n_blocks) if B * N >= MIN_WORK else 1
                    if b_parts <= 1:
                        member_blocks.rk4_blocks(1, ptr, members, width, *args)
                    else:
                        with threads(b_parts):
                            member_blocks.rk4_blocks_parallel(b_parts, ptr, members, width, *args)
                elif plan == "serial":
                    kernels.rk4_block(*args, rows)
                else:
                    kernel = kernels.rk4_block_members if plan == "members" else kernels.rk4_block_robots
                    with threads(parts):
                        kernel(parts, *args, rows)
            else:
                stepper.run(n, s0, h, every, out_base, sig, place, varies, z, phi, buf, status, status_info)
            if status.any():
                b = int(np.flatnonzero(status)[0])
                tb, ib = status_info[b]
                robot = int(ib) if lay is None else _first_singular_user(
                    ens, lay.order, b, int(ib), float(tb), s0, h, sig, place, varies)
                who = f"member {b + 1}, " if B > 1 else ""
                raise SimulationError(
                    f"{who}the desired speed v_d of robot {robot + 1} vanishes at t = {tb:g} s: "
                    "Eq. (13) is singular there (the theorems assume v_d != 0)",
                    time=float(tb), robot=robot + 1,
                )
            bad = ~np.isfinite(z)
            if bad.any():
                b, i, _ = np.argwhere(user(bad, 1))[0]
                who = f"member {b + 1}, " if B > 1 else ""
                raise SimulationError(
                    f"{who}the simulation diverged: the state of robot {i + 1} is not finite by t = {s1 * h:g} s",
                    time=float(s1 * h), robot=int(i) + 1,
                )
            for j in jump_steps.get(s1, []):
                z[j.member, j.robot, :3] += j.delta
            if s1 % every == 0 and buf.shape[0]:
                buf[-1] = z
            if buf.shape[0]:
                sink.write(out_base, user(buf, 2))
            s0 = s1
        if n_total % every:  # the duration is not on the decimated grid: its final state is the last sample
            sink.write(n_out - 1, user(z[None], 2))
        ok = True
    finally:
        states = sink.close(ok)
    info = {"engine": backend, "step": h, "law_evaluation": opt.law_evaluation, "steps": n_total,
            "robot_steps": n_total * B * N, "stencil_rows": stencil.stencil_fraction(rows)}
    return EngineOutput(t=t_out, state=states, law=ensemble.law, info=info)  # type: ignore[arg-type]


def _first_singular_user(
    ens: Ensemble, order: np.ndarray, b: int, internal: int, tb: float, s0: int, h: float, sig: np.ndarray,
    place: np.ndarray, varies: bool,
) -> int:
    """The robot (the user's 0-based index) that an unpermuted run names where member b's desired speed
    vanishes at stage time tb: the first *in the user's numbering* whose v_d is below the least speed. The
    kernels name the first in the internal numbering (``internal``); the desired speeds depend on the VC
    and the places only, so they are recomputed here for the stage (:func:`vsform.core.arith.desired_velocity`,
    the kernels' arithmetic, on arrays)."""
    found = int(order[internal])
    ts = round((tb - s0 * h) / (0.5 * h))
    if not 0 <= ts < sig.shape[1]:
        return found
    g = int(ens.form_of[b])
    sg = sig[g, ts]
    P = place[g, ts if varies else 0]
    _, _, dx, dy, ddx, ddy, dddx, dddy, _, _ = arith.desired_motion(
        *(sg[k] for k in (0, 1, 2, 3, 4, 5, 6, 7, 9, 10, 11, 12, 13, 14, 15)), *P, False)
    with np.errstate(all="ignore"):
        v_d = arith.desired_velocity(dx, dy, ddx, ddy, dddx, dddy, False)[0]
    singular = order[np.flatnonzero(~(np.asarray(v_d) >= ens.min_speed))]
    return int(min(found, int(singular.min()))) if singular.size else found
