"""The optional compiler: numba's ``njit`` when the extra ``[fast]`` is installed, else nothing.

``HAVE_NUMBA`` says which. :func:`njit` compiles with the settings every kernel of the engine uses
(numpy's error model, so that divisions carry no zero checks and loops stay vectorisable; on-disk
cache); without numba it returns the plain Python function, so that modules import either way.
:func:`jitable` lets compiled code call a plain function of the core (:mod:`vsform.core.arith`, the
law written once) as it is: numba compiles that same function object, inlined, where a kernel calls it.

On-disk caches: numba checks a cached kernel against its own source file only, not against the files
of the functions it inlines (:mod:`vsform.core.arith`, :mod:`.fastmath`; numba's documented limitation).
After editing one of those in a checkout, delete ``src/vsform/engine/__pycache__/*.nb[ic]``, or set
``NUMBA_CACHE_DIR`` to a fresh directory, before trusting the compiled engine.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])

# numba's parallel loops run on OpenMP when it is there (its default layer order: tbb, omp, workqueue).
# Between parallel regions OpenMP's threads either spin or sleep. Sleeping (OMP_WAIT_POLICY=passive)
# costs a wake-up of tens to hundreds of microseconds per region on a virtual machine, and the engine
# opens one region per RK4 stage: 2 threads gave 0.89x at 10^4 robots and 1.75x at 10^5 that way.
# Spinning without end (libgomp's "active") takes the cores of a shared machine from other jobs. So the
# threads spin a bounded while and then sleep: GOMP_SPINCOUNT=20000, about 0.5 ms of spinning on this
# project's machine (measured: 10^4 spins 0.3 ms, 10^5 2.6 ms), longer than the gap between two regions
# of a stage and short enough to cost a shared machine nothing that matters. Set only where the user set
# neither variable, and before numba loads the OpenMP runtime (it reads them once). See
# docs/performance.md, 'All cores'.
if "OMP_WAIT_POLICY" not in os.environ and "GOMP_SPINCOUNT" not in os.environ:
    os.environ["GOMP_SPINCOUNT"] = "20000"

try:  # pragma: no cover - depends on the environment
    import numba as _numba
    from numba.extending import register_jitable as _register_jitable

    prange = _numba.prange
    HAVE_NUMBA = True
except ImportError:  # pragma: no cover
    _numba = None  # type: ignore[assignment]
    _register_jitable = None  # type: ignore[assignment]
    prange = range
    HAVE_NUMBA = False

#: LLVM's limits on the runtime alias checks its loop vectoriser may emit (``-runtime-memory-check-threshold``,
#: default 8, and ``-vectorize-memory-check-threshold``, default 128). numba does not mark array arguments
#: as not aliasing, so a loop that writes several arrays and reads a dozen needs a check per pair of
#: them; over the limits LLVM leaves it scalar ("too many memory checks needed"). The dynamic law's
#: errors and law passes are such loops: with the limits raised they vectorise, and the dynamic law (36)
#: at every stage went from 221 to 110 ns per robot-step at 10^4 robots (docs/performance.md). The
#: checks run once per loop, before it; where they find arrays that overlap, the scalar loop runs, so
#: the results are the same either way (and bit for bit the same: vectorising changes no operation).
#: The options are LLVM's, global to the process: numba code compiled after vsform's engine is imported
#: gets the same limits, which only lets more of its loops vectorise.
LLVM_MEMORY_CHECKS = 1024

if _numba is not None:  # pragma: no cover - depends on the environment
    import llvmlite.binding as _llvm

    _llvm.set_option("", f"-runtime-memory-check-threshold={LLVM_MEMORY_CHECKS}")
    _llvm.set_option("", f"-vectorize-memory-check-threshold={LLVM_MEMORY_CHECKS}")

_registered: set[int] = set()  # ids of the functions given to jitable (numba registers each once)


def njit(func: F) -> F:
    """Compile ``func`` with numba (nopython, numpy error model, cached) when numba is installed."""
    if _numba is None:
        return func
    return _numba.njit(cache=True, error_model="numpy", nogil=True)(func)  # type: ignore[return-value]


def njit_nocache(func: F) -> F:
    """As :func:`njit`, without the on-disk cache: for kernels made at run time (a closure over a user's
    function, :func:`vsform.engine.adaptive.user_kernel`), which numba cannot cache."""
    if _numba is None:
        return func
    return _numba.njit(cache=False, error_model="numpy", nogil=True)(func)  # type: ignore[return-value]


def jitable(func: F) -> F:
    """Register a plain Python function so that numba compiles it, inlined, where compiled code calls it.

    Returns ``func`` itself, unchanged: numpy keeps calling it on arrays, and a kernel that calls it
    (by the same name, the same object) gets it compiled into its own loop (``inline='always'``, as
    :func:`njit_inline`). This is how the engine uses the core's arithmetic (:mod:`vsform.core.arith`)
    without a second copy, and without the core importing numba. Without numba: ``func``, nothing done.
    """
    if _register_jitable is None or id(func) in _registered:
        return func
    _register_jitable(inline="always")(func)
    _registered.add(id(func))
    return func


def njit_parallel(func: F) -> F:
    """As :func:`njit`, with numba's parallel loops: each ``prange`` of ``func`` runs on the threads of
    :func:`threads` (numba's threading layer). Without numba: ``func`` (``prange`` is then ``range``)."""
    if _numba is None:
        return func
    return _numba.njit(cache=True, error_model="numpy", nogil=True, parallel=True)(func)  # type: ignore[return-value]


def max_threads() -> int:
    """The most threads a parallel kernel may use: numba's pool (``NUMBA_NUM_THREADS``, default all cores)."""
    if _numba is None:
        return 1
    return int(_numba.config.NUMBA_NUM_THREADS)


@contextmanager
def threads(n: int) -> Iterator[None]:
    """Run the parallel kernels called inside on ``n`` threads (numba's per-thread setting, restored after)."""
    if _numba is None:
        yield
        return
    before = _numba.get_num_threads()
    _numba.set_num_threads(n)
    try:
        yield
    finally:
        _numba.set_num_threads(before)


def njit_inline(func: F) -> F:
    """As :func:`njit`, inlined into its callers by numba itself (``inline='always'``).

    For the small scalar functions called inside the robot loops: LLVM does not inline a large callee,
    and a loop that keeps a call is not vectorised.
    """
    if _numba is None:
        return func
    return _numba.njit(cache=True, error_model="numpy", inline="always")(func)  # type: ignore[return-value]
