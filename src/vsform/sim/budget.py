"""How much memory a run will take, estimated before it starts, and the refusal of a run that cannot fit.

:func:`estimate` sizes a scenario from its numbers alone (robots, output samples, law, solver), without
building anything; :func:`check_fits`, which :func:`vsform.sim.run.simulate` calls first, raises
:class:`TooLargeError` -- with the numbers -- when that exceeds the memory this process can still get
(:func:`available_memory`), instead of failing after the work (a run of 10^4 robots used to simulate for
minutes, then die computing its formation index).

What a run holds is proportional to robots x output samples: the integrator's states, the
:class:`~vsform.result.Result` recorded from them (pose, velocities, desired motion, errors, places, and
forces for the dynamic law: 15-19 float64), the closed-loop evaluation that records it, and the copies made
when the outputs are written (result.nc, trajectory.csv). Measured peaks (a 400-robot ring, 1001 samples,
peak resident size of ``simulate`` then ``save`` and ``write_csv``): 520-620 bytes per robot-sample for
``simulate`` alone, 680-930 with the files; :data:`BYTES_PER_ROBOT_SAMPLE` takes 1 KiB. On top: the
implicit solvers' dense Jacobian and its LU factors (``Radau``, ``BDF``: 3 x state^2 float64) and the
bounded work space of the pairwise metrics (:data:`vsform.core.metrics.INDEX_CHUNK`). The formation
index (43) itself no longer grows with N^2 in memory, only in time (:func:`vsform.core.metrics.index_seconds`,
reported in :class:`Estimate`).

The shipped scenarios need at most 18 MiB beside :data:`BASE_BYTES` (130 MiB in all); only a machine with
almost no memory left would refuse them.
"""

from __future__ import annotations

import math
import os
import resource
from dataclasses import dataclass
from pathlib import Path

from vsform.config.scenario import Scenario
from vsform.core.formation import HEADING_STEP
from vsform.core.metrics import INDEX_CHUNK, index_seconds, pair_count
from vsform.errors import ScenarioError

BYTES_PER_ROBOT_SAMPLE = 1024
"""What a run holds per robot and output sample, its output files included (measured 520-930 B)."""

ENGINE_BYTES_PER_ROBOT_SAMPLE = 512
"""The same for a run on the fixed-step engine (:func:`vsform.sim.run.engine_step`): its states (24-40 B), the
result (120-152 B) and what the outputs derive from it (errors, bands), recorded in blocks and written streamed
(measured about 340 B at 10^5 robots x 11 samples: benchmarks/bench_run_large.py)."""

BASE_BYTES = 64 * 2**20 + 8 * 6 * INDEX_CHUNK
"""Held whatever the size: working arrays of the solver and of the pairwise metrics."""

HEADING_TABLE_BYTES = 16
"""Bytes per robot and grid point of the desired headings' continuation table (float64, held twice while it is
extended: :class:`vsform.angle.AngleContinuation`)."""

IMPLICIT = ("Radau", "BDF")
"""Solvers that always form a dense Jacobian of the whole state (finite differences) and factor it."""


class TooLargeError(ScenarioError):
    """A run that cannot fit in the memory available, refused before it starts (the numbers are in the
    message and as attributes)."""

    def __init__(self, message: str, estimate: Estimate, available: int) -> None:
        super().__init__(message)
        self.estimate = estimate
        self.available = available


@dataclass(frozen=True)
class Estimate:
    """The size of a run, before it starts.

    Attributes
    ----------
    robots, samples : N and the output samples n_t
    state : the integrator's state size (N x 3 or N x 5)
    per_sample_bytes : robots x samples x :data:`BYTES_PER_ROBOT_SAMPLE` (on the engine
        :data:`ENGINE_BYTES_PER_ROBOT_SAMPLE`)
    solver_bytes : the dense Jacobian and LU of an implicit solver (0 for the others)
    total_bytes : all of it, with :data:`BASE_BYTES`
    index_pairs : N(N-1)/2, the pairs of index (43)
    index_seconds : about how long (43) takes on one core, compiled (numba) and with numpy [s]
    """

    robots: int
    samples: int
    state: int
    per_sample_bytes: int
    solver_bytes: int
    total_bytes: int
    index_pairs: int
    index_seconds: tuple[float, float]


def output_samples(duration: float, step: float) -> int:
    """The number of times of :func:`vsform.timebase.output_grid`, without building the grid."""
    n = int(math.floor(duration / step + 1e-9))
    return n + 1 + (1 if duration - step * n > 1e-9 * max(1.0, duration) else 0)


def estimate(scenario: Scenario, *, engine: bool = False) -> Estimate:
    """The memory a run of ``scenario`` will hold, from its numbers alone (see the module's docstring).

    ``engine``: the run goes to the fixed-step engine (:func:`vsform.sim.run.engine_step`): no solver
    Jacobian whatever ``integrator.method`` says; instead the desired headings' continuation table that
    recording reads, N float64 per :data:`vsform.core.formation.HEADING_STEP` of the duration, held twice
    while it grows (:data:`HEADING_TABLE_BYTES`), in ``solver_bytes``; and
    :data:`ENGINE_BYTES_PER_ROBOT_SAMPLE` per robot and sample."""
    n = scenario.n_robots
    samples = output_samples(float(scenario.duration), float(scenario.output_step))
    state = n * (5 if scenario.law == "dynamic" else 3)
    implicit = scenario.integrator.method in IMPLICIT and scenario.sample_period is None and not engine
    solver = 3 * 8 * state * state if implicit else 0
    if engine:
        solver = int(HEADING_TABLE_BYTES * n * (float(scenario.duration) / HEADING_STEP + 200))
    per_sample = n * samples * (ENGINE_BYTES_PER_ROBOT_SAMPLE if engine else BYTES_PER_ROBOT_SAMPLE)
    return Estimate(n, samples, state, per_sample, solver, per_sample + solver + BASE_BYTES, pair_count(n),
                    (index_seconds(n, samples, True), index_seconds(n, samples, False)))


def _meminfo_available(path: Path = Path("/proc/meminfo")) -> int | None:
    try:
        for line in path.read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        return None
    return None


def _cgroup_available() -> int | None:
    """What the memory cgroup (v2, else v1) still allows this process's group, if it sets a limit."""
    v1 = "/sys/fs/cgroup/memory/memory."
    for limit, usage in (("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory.current"),
                         (v1 + "limit_in_bytes", v1 + "usage_in_bytes")):
        try:
            text = Path(limit).read_text().strip()
            if text == "max":
                return None
            cap, used = int(text), int(Path(usage).read_text().strip())
        except (OSError, ValueError):
            continue
        if cap >= 2**60:  # v1's "no limit"
            return None
        return max(0, cap - used)
    return None


def _address_space_available() -> int | None:
    """What RLIMIT_AS (``ulimit -v``) still allows this process, if it is set."""
    soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    if soft == resource.RLIM_INFINITY:
        return None
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmSize:"):
                return max(0, soft - int(line.split()[1]) * 1024)
    except (OSError, ValueError, IndexError):
        pass
    return soft


def available_memory() -> int | None:
    """The memory this process can still get [bytes]: the least of the machine's available memory
    (``MemAvailable``; physical memory where that is unknown), the memory cgroup's remaining allowance and
    RLIMIT_AS's remaining address space. None when none of them is known (then nothing is refused)."""
    known = [v for v in (_meminfo_available(), _cgroup_available(), _address_space_available()) if v is not None]
    if not known:
        try:
            known = [os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")]
        except (OSError, ValueError, AttributeError):
            return None
    return min(known)


def _gib(b: float) -> str:
    return f"{b / 2**30:.1f} GiB" if b >= 2**30 else f"{b / 2**20:.0f} MiB"


def check_fits(scenario: Scenario, available: int | None = None, *, engine: bool = False) -> Estimate:
    """Refuse a run that cannot fit before it starts; returns its :class:`Estimate` otherwise.

    ``available``: the memory to compare with [bytes] (default :func:`available_memory`); ``engine``: as
    for :func:`estimate`.

    Raises
    ------
    TooLargeError
        A ScenarioError naming the run's size (robots, output samples, bytes per robot-sample, the
        solver's Jacobian), what it needs and what is available, and what to change.
    """
    est = estimate(scenario, engine=engine)
    have = available_memory() if available is None else available
    if have is None or est.total_bytes <= have:
        return est
    per = ENGINE_BYTES_PER_ROBOT_SAMPLE if engine else BYTES_PER_ROBOT_SAMPLE
    parts = [f"{est.robots} robots x {est.samples} output samples x about {per} bytes "
             f"({_gib(est.per_sample_bytes)}: the states, the recorded result and its files)"]
    if est.solver_bytes and engine:
        parts.append(f"the desired headings' continuation table, {est.robots} float64 per {HEADING_STEP:g} s of the "
                     f"duration ({_gib(est.solver_bytes)})")
    elif est.solver_bytes:
        parts.append(f"{scenario.integrator.method}'s dense Jacobian and its factors, 3 x {est.state}^2 float64 "
                     f"({_gib(est.solver_bytes)})")
    hint = "fewer output samples (a larger output_step or a shorter duration) or fewer robots"
    if engine:
        hint = "a shorter duration, fewer output samples or fewer robots"
    elif est.solver_bytes > est.per_sample_bytes:
        hint = f"an explicit integrator.method (RK45, DOP853) or LSODA, or {hint}"
    raise TooLargeError(f"{scenario.name}: this run needs about {_gib(est.total_bytes)} of memory ("
                        f"{'; '.join(parts)}) but {_gib(have)} is available; refused before it starts. Use {hint}",
                        est, have)
