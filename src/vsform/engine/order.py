"""Memory order of the robots: the engine's internal numbering, chosen for locality (issue 15, item 2).

The compiled kernels walk the robots in index order and, for each, gather its neighbours' errors
through the CSR rows of (18)-(20). Where neighbours have far-apart indices (a random geometric graph
numbered as its places were drawn) every gather misses the caches; renumbered so that neighbours sit
close together in memory, the same gathers hit. The renumbering is internal: the driver
(:func:`vsform.engine.fixed.run_ensemble`) permutes every per-robot input before the kernels and
every per-robot output after them, so that users see their own numbering only.

Orders (each an array ``order`` (N,): internal robot r is the user's robot ``order[r]``):

* ``"rcm"`` -- reverse Cuthill-McKee of the graph (:func:`scipy.sparse.csgraph.reverse_cuthill_mckee`):
  a breadth-first numbering that keeps the bandwidth small;
* ``"hilbert"`` -- the places at t = 0 sorted along a Hilbert curve (16 bits per axis), which keeps
  robots near in the plane near in memory (and neighbours of a geometric graph are near in the plane);
* ``"none"`` -- the identity (the user's numbering);
* ``"auto"`` -- :func:`auto_order`: the identity for small formations and for graphs whose numbering is
  already local, else RCM (measured best, docs/performance.md, 'Memory order').

Both are then refined by :func:`degree_blocks`: within each block of :data:`BLOCK` consecutive robots,
the robots are sorted by their number of neighbours, so that consecutive CSR rows have the same length
and the branch predictor learns the trip count of the coupling sums' inner loop (a random geometric
graph's degrees vary from row to row; measured: 25-35 % less time per robot-step at N = 10^5 than the
plain RCM order, whose locality it keeps: a block is far smaller than the gathers' reach in L1).

**Bit for bit.** The permuted run computes every robot's numbers by the same operations in the same
order as the unpermuted one: the per-robot arithmetic does not depend on where the robot sits, and
each robot keeps its CSR row in the user's order (its neighbours sorted by their *original* index, the
indices only renamed), so that the coupling sums add the same terms in the same order
(:func:`permute_csr`; ``tests/test_engine_order.py``).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Literal

import numpy as np

from vsform.engine.ensemble import Ensemble, Jump
from vsform.errors import ScenarioError

Order = Literal["auto", "rcm", "hilbert", "none"]
ORDERS = ("auto", "rcm", "hilbert", "none")

#: Below this many robots the whole working set of a member (about 350 bytes per robot) fits in the
#: L2 cache and the order does not matter: ``auto`` keeps the user's numbering (and costs nothing).
AUTO_MIN_ROBOTS = 4096

#: ``auto`` renumbers only when the user's numbering is not local: when more than this fraction of the
#: CSR entries reach a neighbour farther than :data:`NEAR` robots away in memory (1024 robots: 24 KiB of
#: the errors the coupling sums gather, half of this machine's L1 data cache).
AUTO_FAR_FRACTION = 0.05
NEAR = 1024

#: Robots per block of :func:`degree_blocks` (measured: 64-1024 give the same within noise).
BLOCK = 128


def rcm(indptr: np.ndarray, indices: np.ndarray) -> np.ndarray:
    """Reverse Cuthill-McKee order (N,) of the (symmetric) CSR pattern: internal r is user ``order[r]``."""
    import scipy.sparse as sps
    from scipy.sparse.csgraph import reverse_cuthill_mckee

    n = indptr.size - 1
    pat = sps.csr_matrix((np.ones(indices.size, dtype=np.int8), indices, indptr), shape=(n, n))
    return np.asarray(reverse_cuthill_mckee(pat, symmetric_mode=True), dtype=np.int64)


def hilbert_keys(xy: np.ndarray, bits: int = 16) -> np.ndarray:
    """Index of each point (N, 2) along a Hilbert curve over its bounding box, 2^bits cells a side (uint64).

    The classic rotate-and-flip walk from the most significant bit down, vectorised over the points.
    """
    xy = np.asarray(xy, dtype=float)
    lo = xy.min(axis=0)
    span = float(np.max(xy.max(axis=0) - lo))
    side = 1 << bits
    if not span > 0:
        return np.zeros(len(xy), dtype=np.uint64)
    cells = np.clip(((xy - lo) / span * side).astype(np.int64), 0, side - 1)
    x, y = cells[:, 0].copy(), cells[:, 1].copy()
    d = np.zeros(len(xy), dtype=np.uint64)
    s = side >> 1
    while s > 0:
        rx = (x & s) > 0
        ry = (y & s) > 0
        d += np.uint64(s) * np.uint64(s) * ((3 * rx) ^ ry).astype(np.uint64)
        # Rotate the quadrant so that the curve inside it has the standard orientation.
        flip = ~ry & rx
        x = np.where(flip, side - 1 - x, x)
        y = np.where(flip, side - 1 - y, y)
        swap = ~ry
        x, y = np.where(swap, y, x), np.where(swap, x, y)
        s >>= 1
    return d


def hilbert(places: np.ndarray) -> np.ndarray:
    """The robots sorted along a Hilbert curve of their places (N, 2) (stable: ties keep the user's order)."""
    return np.argsort(hilbert_keys(places), kind="stable").astype(np.int64)


def degree_blocks(order: np.ndarray, indptr: np.ndarray, block: int = BLOCK) -> np.ndarray:
    """``order`` with the robots of each block of ``block`` consecutive positions sorted by their CSR row
    length (stable: equal lengths keep their order). Locality within a block is kept; rows of equal
    length come one after another."""
    deg = np.diff(indptr)[order]
    blocks = np.arange(order.size, dtype=np.int64) // max(1, int(block))
    return order[np.lexsort((deg, blocks))]


def far_fraction(indptr: np.ndarray, indices: np.ndarray, order: np.ndarray | None = None, near: int = NEAR) -> float:
    """The fraction of CSR entries (i, j) with |pos(i) - pos(j)| > ``near`` in memory, in the given order
    (None: the user's numbering). A cheap measure of how scattered the neighbour gathers are."""
    n = indptr.size - 1
    if indices.size == 0:
        return 0.0
    rows = np.repeat(np.arange(n, dtype=np.int64), np.diff(indptr))
    cols = indices.astype(np.int64)
    if order is not None:
        pos = inverse(order)
        rows, cols = pos[rows], pos[cols]
    return float(np.count_nonzero(np.abs(rows - cols) > near)) / indices.size


def inverse(order: np.ndarray) -> np.ndarray:
    """The inverse permutation: ``inverse(order)[order[r]] == r``."""
    inv = np.empty_like(order)
    inv[order] = np.arange(order.size, dtype=order.dtype)
    return inv


def places_at_zero(ensemble: Ensemble) -> np.ndarray:
    """The places (N, 2) of the ensemble's first formation at t = 0 (what the Hilbert order sorts)."""
    f = ensemble.formations[0]
    if f.places is not None:
        return np.asarray(f.places, dtype=float)
    return np.asarray(f.shape(np.zeros(1))[0, 0], dtype=float)  # type: ignore[misc]


def auto_order(ensemble: Ensemble) -> np.ndarray | None:
    """What ``order="auto"`` uses: None (the user's numbering) below :data:`AUTO_MIN_ROBOTS` robots or when
    the numbering is already local (:func:`far_fraction` at most :data:`AUTO_FAR_FRACTION`: rings, grids
    numbered row by row), else :func:`rcm` refined by :func:`degree_blocks` -- kept only if it is more
    local than the user's numbering."""
    if ensemble.n_robots < AUTO_MIN_ROBOTS:
        return None
    before = far_fraction(ensemble.indptr, ensemble.indices)
    if before <= AUTO_FAR_FRACTION:
        return None
    order = degree_blocks(rcm(ensemble.indptr, ensemble.indices), ensemble.indptr)
    return order if far_fraction(ensemble.indptr, ensemble.indices, order) < before else None


def choose(ensemble: Ensemble, kind: str) -> np.ndarray | None:
    """The permutation of ``kind`` for ``ensemble`` (None: the user's numbering, nothing to permute).

    Raises
    ------
    ScenarioError
        For a kind outside :data:`ORDERS`.
    """
    if kind == "none":
        return None
    if kind == "auto":
        order = auto_order(ensemble)
    elif kind == "rcm":
        order = degree_blocks(rcm(ensemble.indptr, ensemble.indices), ensemble.indptr)
    elif kind == "hilbert":
        order = degree_blocks(hilbert(places_at_zero(ensemble)), ensemble.indptr)
    else:
        raise ScenarioError(f"engine.order: expected one of {', '.join(ORDERS)}; got {kind!r}")
    if order is None or np.array_equal(order, np.arange(order.size)):
        return None
    return order


def permute_csr(
    indptr: np.ndarray, indices: np.ndarray, order: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The CSR pattern in the internal numbering: (indptr, indices, take) with row r the user's row
    ``order[r]``, its entries **in the user's order** (neighbours by original index, renamed to internal
    indices; not re-sorted, so that every coupling sum adds the same terms in the same order), and
    ``take`` (nnz,) the position of each new entry in the old arrays (``coupling[..., take]``)."""
    deg = np.diff(indptr)[order]
    new_ptr = np.zeros(order.size + 1, dtype=indptr.dtype)
    np.cumsum(deg, out=new_ptr[1:])
    # take[k] for k in row r: indptr[order[r]] + (k - new_ptr[r])
    row_of = np.repeat(np.arange(order.size, dtype=np.int64), deg)
    take = indptr[order][row_of] + (np.arange(int(new_ptr[-1]), dtype=np.int64) - new_ptr[:-1][row_of])
    inv = inverse(order)
    new_idx = inv[indices[take]].astype(indices.dtype)
    return new_ptr, new_idx, take


@dataclass(frozen=True)
class Layout:
    """An ensemble renumbered for the kernels: ``ensemble`` (every per-robot array in the internal
    order, the formations left as they are: places are permuted where they are evaluated), ``order``
    (internal -> user) and ``inverse`` (user -> internal)."""

    ensemble: Ensemble
    order: np.ndarray
    inverse: np.ndarray

    def to_user(self, a: np.ndarray, axis: int) -> np.ndarray:
        """A per-robot array in the user's numbering (robots on ``axis``)."""
        return np.take(a, self.inverse, axis=axis)

    def to_internal(self, a: np.ndarray, axis: int) -> np.ndarray:
        """A per-robot array of the user's in the internal numbering (robots on ``axis``)."""
        return np.take(a, self.order, axis=axis)


def layout(ensemble: Ensemble, order: np.ndarray) -> Layout:
    """``ensemble`` with its robots renumbered by ``order`` (internal r = user ``order[r]``): the CSR
    pattern (:func:`permute_csr`), the coupling entries, the dynamic gains, masses, inertias, initial
    states and the perturbations' robots. ``systems`` and the formations stay the user's."""
    order = np.asarray(order, dtype=np.int64)
    n = ensemble.n_robots
    if (order.shape != (n,) or n == 0 or order.min() < 0 or order.max() >= n
            or np.bincount(order, minlength=n).max() != 1):
        raise ValueError(f"order: expected a permutation of {n} robots")
    inv = inverse(order)
    indptr, indices, take = permute_csr(ensemble.indptr, ensemble.indices, order)
    jumps = tuple(Jump(j.time, j.member, int(inv[j.robot]), j.delta) for j in ensemble.jumps)
    ens = replace(
        ensemble, indptr=indptr, indices=indices,
        coupling=np.take(ensemble.coupling, take, axis=2), dynamic_gains=np.take(ensemble.dynamic_gains, order, axis=2),
        mass=np.take(ensemble.mass, order, axis=1), inertia=np.take(ensemble.inertia, order, axis=1),
        initial_state=np.take(ensemble.initial_state, order, axis=1), jumps=jumps,
    )
    return Layout(ens, order, inv)
