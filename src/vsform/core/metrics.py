"""The run metrics, on arrays: the formation index (43), position errors, peaks, window means, integrals,
decay rates and recovery times.

The pairwise ones -- (43) (:func:`formation_index_of`), the index over the graph's edges
(:func:`edge_formation_index_of`, not (43): for very large N) and the closest pair
(:func:`closest_pair_of`) -- work in bounded memory, in chunks of pairs and samples (compiled when the
extra ``[fast]`` is installed), with the numbers of the one-shot formulas bit for bit; docs/performance.md.

Every number that the cli (``summary.json``), the report, the sweep's table and the Section-5 experiment
write is computed by these functions; they take sample times ``t`` (n_t,) [s] and signals on them, never a
:class:`~vsform.result.Result` (:mod:`vsform.result` applies them to one: ``formation_index(result)``...).

Windows: :func:`peak`, :func:`integral` and :func:`time_below` measure on ``after <= t <= until``
(``until`` None: to the end); :func:`window_mean` on ``start <= t < stop``.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

# ------------------------------------------------------------------------------------------------ pairwise
# Index (43) and the pairwise metrics in bounded memory. The one-shot formula these replace,
#     i, j = np.triu_indices(n, 1)
#     2 * np.sum((norm(r[:, i] - r[:, j], axis=-1) - norm(p[:, i] - p[:, j], axis=-1)) ** 2, axis=1)
# held n_t x N(N-1)/2 values several times over (75 GiB at N = 10^4). Its numbers are kept bit for bit by
# adding the same values in the same order: numpy lays the fancy-indexed values out pair-major, so its
# np.sum over the pairs is a plain running sum in the order of np.triu_indices, sample by sample (numpy's
# pairwise summation only when there is a single sample, a contiguous row). Every value is computed by
# the same operations (dx*dx + dy*dy, sqrt, difference, square), so chunks of samples and of pairs --
# the running sum carried from chunk to chunk, or for one sample the nodes of numpy's pairwise tree --
# and the compiled kernel give the same bits as the one-shot formula (tests/test_metrics.py).

INDEX_CHUNK = 1 << 20
"""Most (sample, pair) values that :func:`formation_index_of` and the other pairwise metrics hold at once
(a few float64 temporaries of this many values: about 50 MiB at most, whatever N and n_t)."""

JIT_FROM = 1 << 24
"""Pair-samples (n_t x pairs) from which the pairwise metrics use the compiled kernel (extra ``[fast]``);
below it numpy is quicker than loading the kernel. Both give the same bits."""

_BLOCK = 32
"""Samples per block of the compiled kernel: each block's running sums advance pair by pair in SIMD lanes,
and the blocks are shared among the threads."""


def pair_count(n: int) -> int:
    """Unordered pairs of n robots, n(n-1)/2."""
    return n * (n - 1) // 2


class _Pairs:
    """The pairs a pairwise metric runs over, in order: every pair of n robots in the order of
    ``np.triu_indices(n, 1)`` (never built at once), or an explicit (E, 2) list (a graph's edges)."""

    def __init__(self, n: int, edges: np.ndarray | None = None) -> None:
        self.n = n
        self.edges = edges
        self.count = pair_count(n) if edges is None else len(edges)
        i = np.arange(n, dtype=np.int64)
        self.starts = i * (2 * n - i - 1) // 2  # where row i, the pairs (i, i+1..n-1), begins

    def slice(self, a: int, b: int) -> tuple[np.ndarray, np.ndarray]:
        """(i, j) of the pairs a..b-1."""
        if self.edges is not None:
            return self.edges[a:b, 0], self.edges[a:b, 1]
        k = np.arange(a, b, dtype=np.int64)
        i = np.searchsorted(self.starts, k, side="right") - 1
        return i, k - self.starts[i] + i + 1


def _distance(x: np.ndarray, y: np.ndarray, i: np.ndarray, j: np.ndarray) -> np.ndarray:
    """||(x, y)_i - (x, y)_j|| along the last axis of the (..., N) coordinates, (..., m); the arithmetic of
    ``np.linalg.norm(..., axis=-1)`` on two components: sqrt(dx*dx + dy*dy)."""
    dx = np.take(x, i, axis=-1)
    dx -= np.take(x, j, axis=-1)
    dy = np.take(y, i, axis=-1)
    dy -= np.take(y, j, axis=-1)
    np.multiply(dx, dx, out=dx)
    np.multiply(dy, dy, out=dy)
    np.add(dx, dy, out=dx)
    return np.sqrt(dx, out=dx)


def _squares(x: np.ndarray, y: np.ndarray, px: np.ndarray, py: np.ndarray, i: np.ndarray, j: np.ndarray
             ) -> np.ndarray:
    """(..., m) (||r_i - r_j|| - ||p_i - p_j||)^2 of the pairs (i, j); x, y (..., N), px, py (..., N) or (N,)."""
    d = _distance(x, y, i, j)
    d -= _distance(px, py, i, j)
    return np.multiply(d, d, out=d)


def _split(m: int) -> int:
    """Where numpy's pairwise summation cuts a span of m > 128 values: half, down to a multiple of 8."""
    half = m // 2
    return half - half % 8


def _sums_one_sample(xy: np.ndarray, pxy: np.ndarray, pairs: _Pairs, chunk: int) -> float:
    """The sum over the pairs at a single sample as ``np.sum`` adds one contiguous row (pairwise: blocks
    of 128 with eight accumulators, spans cut at :func:`_split`): each leaf here is a node of that tree,
    summed by ``np.sum`` itself, and the nodes are added as the tree adds them."""
    constant = pxy.ndim == 2

    def node(a: int, m: int) -> float:
        if m > max(chunk, 128):  # numpy itself adds up to 128 values in one block
            h = _split(m)
            return node(a, h) + node(a + h, m - h)
        i, j = pairs.slice(a, a + m)
        px, py = (pxy[:, 0], pxy[:, 1]) if constant else (pxy[0, :, 0], pxy[0, :, 1])
        v = _squares(xy[0, :, 0], xy[0, :, 1], px, py, i, j)
        return float(np.sum(v[None], axis=1)[0])

    return node(0, pairs.count)


def _sums_numpy(xy: np.ndarray, pxy: np.ndarray, pairs: _Pairs, chunk: int) -> np.ndarray:
    """Running sums over the pairs, sample by sample (n_t >= 2), in chunks of at most ``chunk`` values:
    the sum so far is the first column of each chunk, which ``np.add.accumulate`` (sequential by its
    definition) carries along the chunk's pairs."""
    n_t, n = xy.shape[:2]
    constant = pxy.ndim == 2
    rows = min(n_t, max(1, min(256, chunk // (4 * n))))
    m_most = max(1, min(pairs.count, chunk // rows))
    out = np.empty(n_t)
    for t0 in range(0, n_t, rows):
        t1 = min(n_t, t0 + rows)
        x, y = (np.ascontiguousarray(xy[t0:t1, :, c]) for c in (0, 1))  # (T, N)
        px, py = (pxy[:, 0], pxy[:, 1]) if constant else (np.ascontiguousarray(pxy[t0:t1, :, c]) for c in (0, 1))
        total = np.zeros(t1 - t0)
        for a in range(0, pairs.count, m_most):
            i, j = pairs.slice(a, min(pairs.count, a + m_most))
            buf = np.empty((t1 - t0, len(i) + 1))
            buf[:, 0] = total
            buf[:, 1:] = _squares(x, y, px, py, i, j)
            np.add.accumulate(buf, axis=1, out=buf)  # a running sum along the row: the order of the pairs
            total = buf[:, -1].copy()
        out[t0:t1] = total
    return out


# The compiled kernel: plain functions here (numba is an optional extra, and the core does not import it at
# module level), compiled by _compiled() when numba is installed and cached on disk. The samples go in
# blocks of _BLOCK (x, y as (blocks, N, _BLOCK)), each block's running sums advanced pair by pair in the
# order above, the blocks shared among the threads: the same values added in the same order, the same bits.

_prange = range
"""The kernel's loop over blocks: numba.prange once :func:`_compiled` has run (range as plain Python)."""

_KERNELS: dict[str, object] = {}


def _kernel_pair(x: np.ndarray, y: np.ndarray, px: np.ndarray, py: np.ndarray, constant: bool, b: int, i: int,
                 j: int, out: np.ndarray) -> None:
    if constant:
        ex = px[0, i, 0] - px[0, j, 0]
        ey = py[0, i, 0] - py[0, j, 0]
        dp = np.sqrt(ex * ex + ey * ey)
        for t in range(x.shape[2]):
            dx = x[b, i, t] - x[b, j, t]
            dy = y[b, i, t] - y[b, j, t]
            d = np.sqrt(dx * dx + dy * dy) - dp
            out[b, t] += d * d
    else:
        for t in range(x.shape[2]):
            dx = x[b, i, t] - x[b, j, t]
            dy = y[b, i, t] - y[b, j, t]
            ex = px[b, i, t] - px[b, j, t]
            ey = py[b, i, t] - py[b, j, t]
            d = np.sqrt(dx * dx + dy * dy) - np.sqrt(ex * ex + ey * ey)
            out[b, t] += d * d


def _kernel(x: np.ndarray, y: np.ndarray, px: np.ndarray, py: np.ndarray, edges: np.ndarray,
            out: np.ndarray) -> None:
    """out[b, t] += the values of every pair, in order (all pairs when ``edges`` is empty)."""
    n = x.shape[1]
    constant = px.shape[0] == 1 and px.shape[2] == 1
    for b in _prange(x.shape[0]):
        if edges.shape[0] == 0:
            for i in range(n - 1):
                for j in range(i + 1, n):
                    _kernel_pair(x, y, px, py, constant, b, i, j, out)
        else:
            for k in range(edges.shape[0]):
                _kernel_pair(x, y, px, py, constant, b, edges[k, 0], edges[k, 1], out)


def _compiled() -> object | None:
    """The compiled kernel of the pairwise sums (numba, extra ``[fast]``), or None without numba."""
    global _prange
    if "pairs" not in _KERNELS:
        try:
            import numba  # optional extra [fast]: the compiled pairwise kernel, only for large N x n_t
            from numba.extending import register_jitable  # optional extra [fast], as above
        except ImportError:
            _KERNELS["pairs"] = None
        else:
            register_jitable(inline="always")(_kernel_pair)
            _prange = numba.prange
            _KERNELS["pairs"] = numba.njit(cache=True, error_model="numpy", parallel=True)(_kernel)
    return _KERNELS["pairs"]


def _blocks(a: np.ndarray, nb: int, width: int) -> np.ndarray:
    """(T, N) samples as (nb, N, width) contiguous blocks (the last padded with its last sample)."""
    t = a.shape[0]
    pad = nb * width - t
    if pad:
        a = np.concatenate([a, np.repeat(a[-1:], pad, axis=0)])
    return np.ascontiguousarray(a.reshape(nb, width, a.shape[1]).transpose(0, 2, 1))


def _sums_compiled(kernel: object, xy: np.ndarray, pxy: np.ndarray, pairs: _Pairs, chunk: int) -> np.ndarray:
    """As :func:`_sums_numpy`, by the compiled kernel, in chunks of samples of about ``chunk`` values of
    the coordinates (the pairs are not materialised at all)."""
    n_t, n = xy.shape[:2]
    constant = pxy.ndim == 2
    width = min(_BLOCK, n_t)  # no lanes wasted on padding when there are few samples
    nb_most = max(1, chunk // (width * n * (2 if constant else 4)))
    edges = pairs.edges if pairs.edges is not None else np.zeros((0, 2), np.int64)
    out = np.empty(n_t)
    step = nb_most * width
    for t0 in range(0, n_t, step):
        t1 = min(n_t, t0 + step)
        nb = -(-(t1 - t0) // width)
        x, y = _blocks(xy[t0:t1, :, 0], nb, width), _blocks(xy[t0:t1, :, 1], nb, width)
        if constant:
            px, py = pxy[None, :, 0:1].copy(), pxy[None, :, 1:2].copy()
        else:
            px, py = _blocks(pxy[t0:t1, :, 0], nb, width), _blocks(pxy[t0:t1, :, 1], nb, width)
        acc = np.zeros((nb, width))
        kernel(x, y, px, py, edges, acc)  # type: ignore[operator]
        out[t0:t1] = acc.reshape(-1)[: t1 - t0]
    return out


def _pair_sums(positions: np.ndarray, places: np.ndarray, pairs: _Pairs, chunk: int | None,
               compiled: bool | None) -> np.ndarray:
    """(n_t,) sum over ``pairs`` of (||r_i - r_j|| - ||p_i - p_j||)^2, bit for bit as ``np.sum`` over all
    of them at once gives it, in bounded memory: numpy in chunks of ``chunk`` values (default
    :data:`INDEX_CHUNK`), or the compiled kernel (``compiled`` None: when numba is installed and the work
    reaches :data:`JIT_FROM` pair-samples)."""
    n_t = positions.shape[0]
    chunk = max(16, chunk or INDEX_CHUNK)
    if pairs.count == 0 or n_t == 0:
        return np.zeros(n_t)
    if n_t == 1:
        return np.array([_sums_one_sample(positions, places, pairs, chunk)])
    kernel = None
    if compiled or (compiled is None and n_t * pairs.count >= JIT_FROM):
        kernel = _compiled()
        if kernel is None and compiled:
            raise RuntimeError("compiled=True needs numba: pip install 'vsform[fast]'")
    if kernel is None or positions.dtype != np.float64 or places.dtype != np.float64:
        return _sums_numpy(positions, places, pairs, chunk)
    return _sums_compiled(kernel, positions, places, pairs, chunk)


def _operands(positions: np.ndarray, places: np.ndarray, chunk: int | None) -> tuple[np.ndarray, np.ndarray]:
    """positions (n_t, N, 2); places (N, 2) when constant (also when given at every sample but the same at
    each: a Result's places of a fixed shape, whose distances are then computed once), else (n_t, N, 2)."""
    positions = np.asarray(positions)
    places = np.asarray(places)
    if places.shape != positions.shape and places.shape != positions.shape[1:]:
        places = np.broadcast_to(places, positions.shape)
    if places.ndim == 3 and places.shape[0] > 1:
        rows = max(1, (chunk or INDEX_CHUNK) // max(1, places[0].size))
        first = places[:1]
        if all(np.array_equal(places[t:t + rows], np.broadcast_to(first, places[t:t + rows].shape))
               for t in range(0, places.shape[0], rows)):
            places = places[0]
    return positions, places


def formation_index_of(positions: np.ndarray, places: np.ndarray, *, chunk: int | None = None,
                       compiled: bool | None = None) -> np.ndarray:
    """Formation geometry maintenance index, Eq. (43), for any N.

    I(t) = sum_i sum_{j != i} (||r_i(t) - r_j(t)|| - ||p_i(t) - p_j(t)||)^2, each unordered pair counted
    twice, r_i = (x_i, y_i) the robots' positions and p_i(t) their places.

    In bounded memory: at most ``chunk`` (default :data:`INDEX_CHUNK`) (sample, pair) values at a time,
    never the N(N-1)/2 pairs at every sample at once; with the extra ``[fast]``, and from
    :data:`JIT_FROM` pair-samples on, by a compiled kernel in parallel over the samples. Either way the
    numbers are bit for bit those of the one-shot numpy formula (the same values added in the same
    order; see the comment above). Time: O(n_t N^2), docs/performance.md (:func:`index_seconds`).

    Parameters
    ----------
    positions : (n_t, N, 2) robot positions [m]
    places : (n_t, N, 2) places in the virtual centre's frame, or (N, 2) when constant [m]
    chunk : most (sample, pair) values held at once
    compiled : True: the compiled kernel (numba needed); False: numpy; None: chosen by size

    Returns
    -------
    (n_t,) I(t) [m^2]; zeros for fewer than two robots.
    """
    positions, places = _operands(positions, places, chunk)
    n = positions.shape[1]
    if n < 2:
        return np.zeros(positions.shape[0])
    return 2.0 * _pair_sums(positions, places, _Pairs(n), chunk, compiled)


EDGE_INDEX_FROM = 1000
"""From this many robots the run's summary reports the edge index (:func:`edge_formation_index_of`) beside
(43): (43) grows as N^2 in time (about 5e7 pairs at N = 10^4), the edge index as the graph's edges."""


def graph_pairs(edges: np.ndarray, n: int) -> np.ndarray:
    """(E, 2) the unordered pairs {i, j}, i < j, joined by an edge in either direction, each once, in the
    order of ``np.triu_indices(n, 1)``."""
    e = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    if e.size and (e.min() < 0 or e.max() >= n):
        raise ValueError(f"graph_pairs: robot indices must lie in 0..{n - 1}; got {e.min()}..{e.max()}")
    e = np.sort(e[e[:, 0] != e[:, 1]], axis=1)
    return np.unique(e, axis=0) if len(e) else np.zeros((0, 2), np.int64)


def edge_formation_index_of(positions: np.ndarray, places: np.ndarray, edges: np.ndarray, *,
                            chunk: int | None = None, compiled: bool | None = None) -> np.ndarray:
    """The formation index over the graph's edges -- not Eq. (43), its sum restricted to the pairs that
    communicate:

    I_E(t) = sum over the edges {i, j} of 2 (||r_i(t) - r_j(t)|| - ||p_i(t) - p_j(t)||)^2,

    each undirected edge counted twice, as (43) counts each pair, so that I_E = I for the complete graph
    (bit for bit) and 0 <= I_E <= I. O(n_t E) where (43) is O(n_t N^2): the index to report beside (43)
    for very large formations, where (43) takes long (docs/performance.md). Memory and compilation as
    :func:`formation_index_of`.

    Parameters
    ----------
    positions, places : as for :func:`formation_index_of`
    edges : (E, 2) 0-based robot indices of the graph's edges (``Graph.edges``; direction and repeats do
        not matter, see :func:`graph_pairs`)

    Returns
    -------
    (n_t,) I_E(t) [m^2]; zeros without edges.
    """
    positions, places = _operands(positions, places, chunk)
    pairs = _Pairs(positions.shape[1], graph_pairs(edges, positions.shape[1]))
    return 2.0 * _pair_sums(positions, places, pairs, chunk, compiled)


def closest_pair_of(positions: np.ndarray, *, chunk: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The least distance between two robots at each sample and the pair at that distance, in bounded
    memory (chunks of at most ``chunk`` (sample, pair) values, default :data:`INDEX_CHUNK`).

    The distances are those of ``np.linalg.norm(r[:, i] - r[:, j], axis=-1)`` over ``np.triu_indices``
    and the pair is the first at the minimum in that order (``np.argmin``'s), so the result equals the
    one-shot ``min``/``argmin`` exactly -- for the minimum distance of a run, the closest approach.

    Parameters
    ----------
    positions : (n_t, N, 2) robot positions [m]

    Returns
    -------
    distance (n_t,) [m] (inf for fewer than two robots); pair (n_t, 2) 0-based robot indices (-1 then).
    """
    positions = np.asarray(positions)
    n_t, n = positions.shape[:2]
    best = np.full(n_t, np.inf)
    pair = np.full((n_t, 2), -1, dtype=np.int64)
    if n < 2:
        return best, pair
    pairs = _Pairs(n)
    chunk = max(16, chunk or INDEX_CHUNK)
    rows = min(n_t, max(1, min(256, chunk // (4 * n))))
    m_most = max(1, min(pairs.count, chunk // rows))
    for t0 in range(0, n_t, rows):
        t1 = min(n_t, t0 + rows)
        x, y = (np.ascontiguousarray(positions[t0:t1, :, c]) for c in (0, 1))
        for a in range(0, pairs.count, m_most):
            i, j = pairs.slice(a, min(pairs.count, a + m_most))
            d = _distance(x, y, i, j)
            k = np.argmin(d, axis=1)
            v = d[np.arange(t1 - t0), k]
            better = v < best[t0:t1]  # strictly: an equal distance later in the order does not replace
            best[t0:t1][better] = v[better]
            pair[t0:t1][better] = np.stack([i[k], j[k]], axis=-1)[better]
    return best, pair


INDEX_NS = {"compiled": 4.0, "numpy": 60.0}
"""Cost of (43) per pair and sample [ns], the upper end measured on this project's machine (2 cores, loaded;
the compiled kernel on both): docs/performance.md."""


def index_seconds(n_robots: int, n_t: int, compiled: bool) -> float:
    """About how long :func:`formation_index_of` takes [s]: pair-samples times :data:`INDEX_NS`."""
    return pair_count(n_robots) * n_t * INDEX_NS["compiled" if compiled else "numpy"] * 1e-9


def position_error_norm(error: np.ndarray) -> np.ndarray:
    """Per-robot position error ||(xe, ye)|| of Eq. (14) (equal to ||r_d - r||).

    Parameters
    ----------
    error : (n_t, N, 3) tracking errors (xe, ye, thetae)

    Returns
    -------
    (n_t, N) [m]
    """
    return np.linalg.norm(error[..., :2], axis=-1)


def _within(t: np.ndarray, after: float, until: float | None, include_until: bool = True) -> np.ndarray:
    """The samples ``after <= t <= until`` (``< until`` unless ``include_until``; no end when None)."""
    if until is None:
        return t >= after
    return (t >= after) & ((t <= until) if include_until else (t < until))


def decay_rate(t: np.ndarray, signal: np.ndarray, window: tuple[float, float]) -> float:
    """Exponential decay rate lambda of ``signal ~ a exp(-lambda t)`` over ``window`` [1/s].

    A least-squares line through log(signal) on the samples in the window (positive samples only).
    Returns nan when fewer than two positive samples lie in the window.
    """
    t = np.asarray(t)
    s = np.asarray(signal)
    m = (t >= window[0]) & (t <= window[1]) & (s > 0) & np.isfinite(s)
    if m.sum() < 2:
        return float("nan")
    slope = np.polyfit(t[m], np.log(s[m]), 1)[0]
    return float(-slope)


def time_below(
    t: np.ndarray, signal: np.ndarray, fraction: float, after: float = 0.0, until: float | None = None
) -> float:
    """Time from the peak of ``signal`` (on ``after <= t <= until``) until it falls below
    ``fraction * peak`` for good (within that span). Returns inf if it never does, nan for an empty
    span, 0 for a peak <= 0. [s]"""
    t = np.asarray(t)
    s = np.asarray(signal)
    m = _within(t, after, until)
    ts, ss = t[m], s[m]
    if ts.size == 0:
        return float("nan")
    k = int(np.argmax(ss))
    top = ss[k]
    if top <= 0:
        return 0.0
    above = np.nonzero(ss[k:] >= fraction * top)[0]
    last = k + int(above[-1])
    if last + 1 >= ts.size:
        return float("inf")
    return float(ts[last + 1] - ts[k])


def peak(t: np.ndarray, signal: np.ndarray, after: float = 0.0, until: float | None = None) -> tuple[float, float]:
    """(time [s], value) of the maximum of ``signal`` on ``after <= t <= until`` (its first sample, if
    the maximum repeats).

    Raises
    ------
    ValueError
        If no sample lies in the span.
    """
    t = np.asarray(t)
    s = np.asarray(signal)
    m = _within(t, after, until)
    k = int(np.argmax(s[m]))
    return float(t[m][k]), float(s[m][k])


def integral(
    t: np.ndarray, signal: np.ndarray, after: float = 0.0, until: float | None = None, *, include_until: bool = True
) -> float:
    """Trapezoidal integral of ``signal`` over the samples ``after <= t <= until`` (``t < until`` when not
    ``include_until``: the span before an event, without the event's own sample)."""
    t = np.asarray(t)
    s = np.asarray(signal)
    m = _within(t, after, until, include_until)
    return float(np.trapezoid(s[m], t[m]))


def window_mean(
    t: np.ndarray, signal: np.ndarray, start: float, stop: float, columns: Sequence[int] | None = None
) -> float:
    """Mean of ``signal`` over the samples ``start <= t < stop``; nan when none lies there (a baseline
    before a perturbation, the noise floor at the end of a run).

    A 2-D ``signal`` (n_t, N) is averaged over all its columns, or over ``columns`` (robots) only.
    """
    t = np.asarray(t)
    s = np.asarray(signal)
    m = (t >= start) & (t < stop)
    if not m.any():
        return float("nan")
    inside = s[m] if columns is None else s[m][:, list(columns)]
    return float(np.mean(inside))


def recovery_time(t: np.ndarray, signal: np.ndarray, after: float, level: float, fraction: float) -> float:
    """Time from ``after`` until ``signal - level`` stays below ``fraction`` of its peak (after ``after``).

    Returns 0 when the signal never rises above ``level``, inf when it has not settled by the end, nan
    when no sample lies at or after ``after``. [s]
    """
    t = np.asarray(t)
    s = np.asarray(signal)
    m = t >= after
    ts, excess = t[m], s[m] - level
    if ts.size == 0:
        return float("nan")
    top = float(np.max(excess))
    if not top > 0:
        return 0.0
    above = np.flatnonzero(excess > fraction * top)
    last = int(above[-1])
    if last + 1 >= ts.size:
        return float("inf")
    return float(ts[last + 1] - after)


@dataclass(frozen=True)
class Response:
    """The response of a run to a perturbation at ``after`` (:func:`response`).

    Attributes
    ----------
    pre : mean I over the baseline window before ``after`` (nan if no sample lies there) [m^2]
    peak, peak_time : the maximum of I at or after ``after`` and when, relative to ``after`` [m^2], [s]
    integral : integral of I from ``after`` to the end [m^2 s]
    recovery_time : :func:`recovery_time` of I against ``pre`` (against 0 without a baseline) [s]
    final : I at the last sample [m^2]
    error_peak, error_final : the largest robot position error ||(xe, ye)|| at or after ``after``, and at
        the last sample [m]
    """

    pre: float
    peak: float
    peak_time: float
    integral: float
    recovery_time: float
    final: float
    error_peak: float
    error_final: float


def response(
    t: np.ndarray, index: np.ndarray, error_norm: np.ndarray, after: float, baseline_window: float, fraction: float
) -> Response:
    """How the formation index (43) and the position errors (14) answer a perturbation at ``after``.

    Parameters
    ----------
    t : (n_t,) sample times [s], at least one at or after ``after``
    index : (n_t,) I(t) [m^2]
    error_norm : (n_t, N) ||(xe, ye)|| per robot [m]
    after : start of the response [s]
    baseline_window : the baseline is the mean of I over ``after - baseline_window <= t < after`` [s]
    fraction : recovered once I - baseline stays below this fraction of its peak
    """
    t = np.asarray(t)
    pre = window_mean(t, index, after - baseline_window, after)
    has_pre = bool(np.any((t >= after - baseline_window) & (t < after)))
    t_pk, i_pk = peak(t, index, after)
    err = np.asarray(error_norm).max(axis=1)
    return Response(
        pre=pre,
        peak=i_pk,
        peak_time=t_pk - after,
        integral=integral(t, index, after),
        recovery_time=recovery_time(t, index, after, pre if has_pre else 0.0, fraction),
        final=float(index[-1]),
        error_peak=peak(t, err, after)[1],
        error_final=float(err[-1]),
    )


@dataclass(frozen=True)
class Decay:
    """How a signal decays over a window (:func:`decay`).

    Attributes
    ----------
    start, end : times of the window's first and last samples [s]
    peak, peak_time : the signal's maximum in the window and when [s]
    final : its value at the last sample
    rate : exponential decay rate [1/s] fitted to the upper envelope after the peak (nan with fewer than
        five envelope samples between 1e-10 and 0.5 of the peak)
    time_to_fraction : :func:`time_below` the ``fraction`` of the peak [s]
    """

    start: float
    end: float
    peak: float
    peak_time: float
    final: float
    rate: float
    time_to_fraction: float


def decay(t: np.ndarray, signal: np.ndarray, t0: float, t1: float, fraction: float = 0.01) -> Decay | None:
    """Peak of a decaying signal on ``t0 <= t <= t1``, its value at the end, an exponential-rate estimate
    from the peak on and the time to fall below ``fraction`` of the peak; None when no sample lies there.

    The rate is fitted to the upper envelope (the running maximum from the end of the window), where it
    lies between 1e-10 and 0.5 of the peak: a signal that rises again later in the window lowers the
    rate instead of flipping its sign.
    """
    t = np.asarray(t)
    s = np.asarray(signal)
    m = (t >= t0) & (t <= t1)
    ts, ss = t[m], s[m]
    if ts.size == 0:
        return None
    k = int(np.argmax(ss))
    top = float(ss[k])
    tail_t = ts[k:]
    tail_s = np.maximum.accumulate(ss[k:][::-1])[::-1]  # the envelope: non-increasing
    ok = (tail_s <= 0.5 * top) & (tail_s >= 1e-10 * top) & (tail_s > 0)
    rate = decay_rate(tail_t[ok], tail_s[ok], (float(tail_t[ok][0]), float(tail_t[ok][-1]))) if ok.sum() >= 5 \
        else float("nan")
    return Decay(start=float(ts[0]), end=float(ts[-1]), peak=top, peak_time=float(ts[k]), final=float(ss[-1]),
                 rate=rate, time_to_fraction=time_below(ts, ss, fraction, float(ts[0]), float(ts[-1])))


def segment_bounds(t: np.ndarray, cuts: Sequence[float]) -> list[tuple[float, float]]:
    """The windows between the first sample, each cut (a perturbation's time) and the last sample; each
    window but the last ends 1e-9 s before its cut, so that the sample at a jump starts the next one."""
    bounds = [float(t[0]), *(float(c) for c in cuts), float(t[-1])]
    return [(a, b - (1e-9 if b != bounds[-1] else 0.0)) for a, b in itertools.pairwise(bounds)]
