"""Stencil rows of the coupling matrices (vsform.engine.stencil, issue 15 item 3): found where they are,
and bit for bit the CSR loop wherever they run -- the kernels, the engine, any thread count."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from conftest import ensemble_of, kernel_run, same
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from vsform.engine import HAVE_NUMBA, EngineOptions, kernels, large_formation, run_ensemble, stencil
from vsform.errors import ScenarioError

needs_numba = pytest.mark.skipif(not HAVE_NUMBA, reason="stencil rows are the compiled path's (extra [fast])")


def _csr(n: int, edges: set[tuple[int, int]]) -> tuple[np.ndarray, np.ndarray]:
    """CSR pattern with the diagonal of an undirected graph on n robots, rows sorted by index."""
    rows = [{i} for i in range(n)]
    for i, j in edges:
        rows[i].add(j)
        rows[j].add(i)
    indptr = np.concatenate([[0], np.cumsum([len(r) for r in rows])]).astype(np.int64)
    return indptr, np.concatenate([sorted(r) for r in rows]).astype(np.int64)


def test_a_ring_is_a_stencil_of_three_but_its_two_wrapping_rows():
    ens = large_formation(300, "ring", duration=1.0, output_step=1.0)
    seg, kind, o3, g3, _, g5 = stencil.row_runs(ens.indptr, ens.indices, ens.coupling)
    assert seg.tolist() == [0, 1, 299, 300]
    assert kind.tolist() == [kernels.ROWS_CSR, kernels.ROWS_STENCIL3, kernels.ROWS_CSR]
    assert o3.view(np.int64).tolist() == [-1, 0, 1] and g5.shape[-1] == 0
    # The gains of entry q of a stencil row are the CSR row's entry q.
    for i in (1, 150, 298):
        for q in range(3):
            np.testing.assert_array_equal(g3[:, q, :, i], ens.coupling[:, :, ens.indptr[i] + q])


def test_a_grid_is_a_stencil_of_five_in_its_interior_rows():
    ens = large_formation(40 * 50, "grid", duration=1.0, output_step=1.0)
    seg, kind, _, _, o5, _ = stencil.row_runs(ens.indptr, ens.indices, ens.coupling)
    cols = 50
    assert o5.view(np.int64).tolist() == [-cols, -1, 0, 1, cols]
    runs = [(int(a), int(b)) for a, b, k in zip(seg[:-1], seg[1:], kind, strict=True) if k == kernels.ROWS_STENCIL5]
    assert len(runs) == 38  # one per interior grid row
    assert all(b - a == cols - 2 for a, b in runs)
    assert stencil.stencil_fraction((seg, kind)) == pytest.approx(38 * 48 / 2000)


def test_graphs_without_stencils_and_short_runs_stay_csr():
    geo = large_formation(2000, "random_geometric", duration=1.0, output_step=1.0)
    rows = stencil.row_runs(geo.indptr, geo.indices, geo.coupling)
    assert rows[1].tolist() == [kernels.ROWS_CSR] and stencil.stencil_fraction(rows) == 0.0
    ring = large_formation(40, "ring", duration=1.0, output_step=1.0)
    assert stencil.row_runs(ring.indptr, ring.indices, ring.coupling, min_run=64)[1].tolist() == [kernels.ROWS_CSR]


@needs_numba
@pytest.mark.parametrize("law", ["kinematic", "dynamic"])
@pytest.mark.parametrize("hold", [False, True])
@pytest.mark.parametrize(("topology", "n"), [("ring", 300), ("grid", 40 * 50)])
def test_stencil_rows_are_bit_for_bit_the_csr_loop(law, hold, topology, n):
    ens = ensemble_of(large_formation(n, topology, law=law, duration=1.0, output_step=1.0), 2, 4)
    want = kernel_run(ens, "serial", 1, hold)
    assert np.isfinite(want[0]).all() and not want[3].any()
    assert stencil.stencil_fraction(stencil.row_runs(ens.indptr, ens.indices, ens.coupling)) > 0.8
    for kernel, parts in (("serial", 1), ("robots", 2), ("robots", 5), ("members", 2)):
        same(kernel_run(ens, kernel, parts, hold, rows="stencil"), want)


@needs_numba
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(n=st.integers(40, 300), width=st.integers(1, 3), extra=st.lists(st.tuples(st.integers(0, 299),
       st.integers(0, 299)), max_size=12), law=st.sampled_from(["kinematic", "dynamic"]), seed=st.integers(0, 99))
def test_any_graph_with_stencil_runs_is_bit_for_bit_csr(n, width, extra, law, seed):
    """Banded graphs (robot i joined to i + 1 .. i + width) with random extra edges, which break the
    stencil of some rows, and random gains per entry: the kernels give the same bits either way."""
    rng = np.random.default_rng(seed)
    edges = {(i, i + d) for i in range(n) for d in range(1, width + 1) if i + d < n}
    edges |= {(min(i, j) % n, max(i, j) % n) for i, j in extra if i % n != j % n}
    indptr, indices = _csr(n, edges)
    base = large_formation(n, "ring", law=law, duration=1.0, output_step=1.0)
    coupling = rng.uniform(-0.5, 0.5, size=(2, 3, indices.size))
    ens = ensemble_of(replace(base, indptr=indptr, indices=indices, coupling=coupling), 2, seed)
    ens = replace(ens, coupling=coupling)
    rows = stencil.row_runs(indptr, indices, coupling, min_run=8)
    want = kernel_run(ens, "serial", 1, False, n_steps=8)
    same(kernel_run(ens, "serial", 1, False, n_steps=8, rows="stencil"), want)
    same(kernel_run(ens, "robots", 3, False, n_steps=8, rows="stencil"), want)
    if width in (1, 2) and not extra:  # a band of 3 or 5 entries: every row but the two ends' is a stencil
        assert stencil.stencil_fraction(rows) > 0.5


@needs_numba
@pytest.mark.parametrize("law", ["kinematic", "dynamic"])
def test_the_engine_runs_stencil_rows_and_gives_the_csr_results(law):
    ens = large_formation(1024, "ring", law=law, duration=0.2, output_step=0.1)
    csr = run_ensemble(ens, EngineOptions(step=0.01, coupling_rows="csr", threads=1))
    assert csr.info["stencil_rows"] == 0.0
    for threads in (1, 2):
        auto = run_ensemble(ens, EngineOptions(step=0.01, threads=threads))
        assert auto.info["stencil_rows"] > 0.99
        np.testing.assert_array_equal(auto.state, csr.state)


def test_coupling_rows_is_checked():
    ens = large_formation(300, "ring", duration=0.02, output_step=0.01)
    with pytest.raises(ScenarioError, match=r"engine.coupling_rows: expected auto or csr; got 'stencil'"):
        run_ensemble(ens, EngineOptions(step=0.01, coupling_rows="stencil"))  # type: ignore[arg-type]
