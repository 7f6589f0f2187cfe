"""Rows of the coupling matrices that form a stencil: the compiled law pass without gathers (issue 15, item 3).

The coupled sums of (18)-(20), (C^x Xe)_i = sum_k C^x[i, j_k] xe_{j_k} over the CSR row of robot i, are
the law pass's largest cost: each entry loads its index, three gains and three of the neighbour's
errors, scalar, because the neighbours are found through ``indices`` (a gather). In the formations people
run at scale -- rings, paths, grids, in the numbering they are generated in -- most rows have the same
shape: the neighbours of robot i are i + o for fixed offsets o (a ring: i - 1, i, i + 1; a grid of
c columns: i - c, i - 1, i, i + 1, i + c). Such a row needs no index: the neighbours' errors are
contiguous loads at fixed distances, the gains can be laid out robot-last, and both loops of the pass
vectorise (:func:`vsform.engine.kernels.law_update_rows`).

:func:`row_runs` finds, for stencils of 3 and of 5 entries, the most common offset pattern among the rows
of that length, marks the rows that have it (their entries in the same order, so that the terms are added
in the row's own order: bit for bit the CSR sums), and cuts the robots into runs of one kind; a stencil run
shorter than :data:`MIN_RUN` robots stays CSR (a ring's two wrapping rows, a grid's edges). The gains of
stencil rows are copied to ``G[b, q, c, i] = C^c[i, j_q]`` (entry q of robot i's row). Nothing is changed
in the model or the results: the engine's ``EngineOptions(coupling_rows='csr')`` runs every row through
the CSR loop, and the two are bit for bit equal (``tests/test_engine_stencil.py``).
"""

from __future__ import annotations

import numpy as np

from vsform.engine.kernels import ROWS_CSR, ROWS_STENCIL3, ROWS_STENCIL5, csr_rows

__all__ = ["MIN_ROBOTS", "MIN_RUN", "row_runs", "stencil_fraction"]

#: Shortest run of stencil rows worth its own loop (a shorter one runs in the CSR loop).
MIN_RUN = 32
#: Fewest robots for which the engine looks for stencils (below, the CSR loop alone).
MIN_ROBOTS = 256

_KINDS = ((3, ROWS_STENCIL3), (5, ROWS_STENCIL5))


def _pattern_rows(indptr: np.ndarray, indices: np.ndarray, m: int) -> tuple[np.ndarray, np.ndarray]:
    """Rows of m entries that have the most common offset pattern among them: (rows, offsets)."""
    deg = np.diff(indptr)
    rows = np.flatnonzero(deg == m)
    if rows.size == 0:
        return rows, np.zeros(m, dtype=np.int64)
    offs = indices[indptr[rows][:, None] + np.arange(m)] - rows[:, None]
    # The most common pattern among 257 rows spread over them (a stencil worth a loop covers long runs, so
    # it is common in any spread sample; the sort of every row's pattern took half the set-up at 10^6),
    # then the rows equal to it entry by entry.
    sample = offs[np.linspace(0, rows.size - 1, min(rows.size, 257)).astype(np.int64)]
    patterns, counts = np.unique(sample, axis=0, return_counts=True)
    pattern = patterns[int(np.argmax(counts))].astype(np.int64)
    return rows[(offs == pattern).all(axis=1)], pattern


def _runs(kind_of: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Boundaries and kinds of the runs of equal kind in ``kind_of``."""
    change = np.flatnonzero(np.diff(kind_of)) + 1
    seg = np.concatenate([[0], change, [kind_of.size]]).astype(np.int64)
    return seg, kind_of[seg[:-1]].astype(np.int64)


def row_runs(indptr: np.ndarray, indices: np.ndarray, coupling: np.ndarray, *, min_run: int = MIN_RUN) -> tuple:
    """The ``rows`` argument of the kernels (:func:`vsform.engine.kernels.law_update_rows`) for one CSR
    pattern (``indptr`` (N + 1,), ``indices``) and the members' entries ``coupling`` (B, 3, nnz).

    Returns (seg, kind, o3, G3, o5, G5): runs seg[r]..seg[r+1]-1 of kind ``kind[r]`` (CSR, stencil of 3,
    stencil of 5), the offsets of each stencil as uint64 (a negative offset wrapped modulo 2^64: i + o is
    then i - |o| in the kernels' unsigned arithmetic) and its gains (B, m, 3, N), zero outside its rows.
    With no run of stencil rows, :func:`vsform.engine.kernels.csr_rows`.
    """
    indptr = np.asarray(indptr, dtype=np.int64)
    indices = np.asarray(indices, dtype=np.int64)
    n = indptr.size - 1
    b = coupling.shape[0]
    kind_of = np.full(n, ROWS_CSR, dtype=np.int64)
    offsets = {}
    for m, k in _KINDS:
        rows, offs = _pattern_rows(indptr, indices, m)
        kind_of[rows] = k
        offsets[k] = offs
    # Stencil runs shorter than min_run go back to the CSR loop.
    seg, kind = _runs(kind_of)
    short = (kind != ROWS_CSR) & (np.diff(seg) < min_run)
    for r in np.flatnonzero(short):
        kind_of[seg[r]:seg[r + 1]] = ROWS_CSR
    seg, kind = _runs(kind_of)
    if not (kind != ROWS_CSR).any():
        return csr_rows(b, n)
    out = []
    for m, k in _KINDS:
        runs = np.flatnonzero(kind == k)
        if runs.size == 0:
            out += [np.zeros(m, dtype=np.uint64), np.zeros((b, m, 3, 0))]
            continue
        g = np.zeros((b, m, 3, n))
        for r in runs:  # a run's rows are consecutive with m entries each: one slice of the CSR entries
            lo, hi = int(seg[r]), int(seg[r + 1])
            block = coupling[:, :, indptr[lo]:indptr[hi]].reshape(b, 3, hi - lo, m)
            g[:, :, :, lo:hi] = np.transpose(block, (0, 3, 1, 2))  # (B, 3, rows, m) -> (B, m, 3, rows)
        out += [offsets[k].view(np.uint64).copy(), g]
    return (seg, kind, out[0], out[1], out[2], out[3])


def stencil_fraction(rows: tuple) -> float:
    """Share of the robots whose rows run as a stencil in ``rows`` (:func:`row_runs`)."""
    seg, kind = rows[0], rows[1]
    n = int(seg[-1])
    return float(np.diff(seg)[kind != ROWS_CSR].sum() / n) if n else 0.0
