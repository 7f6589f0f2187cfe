"""The compiled engine on several threads (issue 15, item 1): bit for bit the one-thread result.

Each robot's numbers are computed by the same operations in the same order whatever the split (the
passes write their own robots' entries, the coupling sums read a finished pass, nothing is summed across
robots or members), so any number of parts and threads must give the same bits. Checked on the kernels
directly with parts 1..7 (more parts than threads too: the split, not the pool, is what could change
the numbers) and through :func:`run_ensemble` with the thresholds lowered so that small problems split.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from conftest import ensemble_of as _ensemble_of
from conftest import kernel_run as _kernel_run
from conftest import same as _same
from conftest import triangle

from vsform.engine import HAVE_NUMBA, EngineOptions, Ensemble, fixed, large_formation, run_ensemble
from vsform.engine._jit import max_threads
from vsform.errors import ScenarioError

needs_numba = pytest.mark.skipif(not HAVE_NUMBA, reason="threads are the compiled path's (extra [fast])")


@needs_numba
@pytest.mark.parametrize("law", ["kinematic", "dynamic"])
@pytest.mark.parametrize("hold", [False, True])
@pytest.mark.parametrize("topology", ["ring", "random_geometric"])
def test_robots_split_is_bit_for_bit_serial(law, hold, topology):
    ens = large_formation(257, topology, law=law, duration=1.0, output_step=1.0)
    ens = _ensemble_of(ens, 2, 3)
    want = _kernel_run(ens, "serial", 1, hold)
    assert np.isfinite(want[0]).all() and not want[3].any()
    for parts in (1, 2, 3, 7):
        _same(_kernel_run(ens, "robots", parts, hold), want)
        _same(_kernel_run(ens, "robots", parts, hold, rows="stencil"), want)  # stencil rows: the same bits


@needs_numba
@pytest.mark.parametrize("law", ["kinematic", "dynamic"])
@pytest.mark.parametrize("hold", [False, True])
def test_members_split_is_bit_for_bit_serial(law, hold):
    ens = _ensemble_of(Ensemble.from_scenarios([triangle(law)]), 11, 5)
    want = _kernel_run(ens, "serial", 1, hold)
    for parts in (1, 2, 3, 7, 11):
        _same(_kernel_run(ens, "members", parts, hold), want)


@needs_numba
def test_members_stay_apart_on_any_split():
    """A non-finite pose in member 3 spreads through member 3's graph only, on every split."""
    ens = _ensemble_of(large_formation(64, "ring", duration=1.0, output_step=1.0), 5, 1)
    z0 = ens.initial_state.copy()
    z0[2, 5, 0] = np.nan
    ens = replace(ens, initial_state=z0)
    want = _kernel_run(ens, "serial", 1, False)
    assert np.isnan(want[0][2]).any() and np.isfinite(np.delete(want[0], 2, axis=0)).all()
    for kernel, parts in (("members", 2), ("members", 3), ("robots", 2), ("robots", 5)):
        _same(_kernel_run(ens, kernel, parts, False), want)


@needs_numba
def test_singular_desired_speed_is_found_at_the_same_robot_on_any_split():
    ens = large_formation(300, "ring", duration=1.0, output_step=1.0)
    ens = replace(ens, min_speed=5.0)  # v_d of some robots is below 5 m/s (the VC runs at 5 m/s and turns)
    want = _kernel_run(ens, "serial", 1, False)
    assert want[3][0] == 1 and want[4][0, 1] > 0  # stopped, at a robot other than the first
    for parts in (2, 3, 7):
        _same(_kernel_run(ens, "robots", parts, False), want)


@needs_numba
@pytest.mark.parametrize("law", ["kinematic", "dynamic"])
def test_run_ensemble_is_bit_for_bit_the_same_for_any_thread_count(law, monkeypatch):
    big = large_formation(600, "random_geometric", law=law, duration=0.4, output_step=0.1)
    tri = _ensemble_of(Ensemble.from_scenarios([triangle(law)]), 9, 2)
    tri = replace(tri, duration=0.4, output_step=0.1)
    for ens in (big, tri):
        want = run_ensemble(ens, EngineOptions(threads=1)).state
        monkeypatch.setattr(fixed, "MIN_WORK", 1)
        monkeypatch.setattr(fixed, "MIN_ROBOTS_PER_PART", 16)
        for threads in range(1, max_threads() + 1):
            plan = fixed.thread_plan(threads, ens.n_members, ens.n_robots)
            assert plan[0] == ("serial" if threads == 1 else ("members" if ens.n_members >= threads else "robots"))
            np.testing.assert_array_equal(run_ensemble(ens, EngineOptions(threads=threads)).state, want)
        monkeypatch.undo()


def test_thread_plan():
    assert fixed.thread_plan(1, 10_000, 3) == ("serial", 1)
    assert fixed.thread_plan(8, 10, 3) == ("serial", 1)  # too little work
    assert fixed.thread_plan(8, 10_000, 3) == ("members", 8)
    assert fixed.thread_plan(8, 1, 100_000) == ("robots", 8)
    assert fixed.thread_plan(8, 1, 5000) == ("robots", 2)  # at least MIN_ROBOTS_PER_PART each
    assert fixed.thread_plan(8, 4, 3000) == ("members", 4)
    assert fixed.thread_plan(2, 1, 3000) == ("serial", 1)


def test_threads_are_checked():
    assert EngineOptions().resolved_threads() == max_threads()
    assert EngineOptions(threads=1).resolved_threads() == 1
    for bad in (0, -1, 1.5, True, "2"):
        with pytest.raises(ScenarioError, match=r"engine\.threads"):
            EngineOptions(threads=bad).resolved_threads()  # type: ignore[arg-type]
    with pytest.raises(ScenarioError, match="NUMBA_NUM_THREADS"):
        EngineOptions(threads=max_threads() + 1).resolved_threads()


@pytest.mark.parametrize(("env", "expected"), [
    ({}, "20000"),                                   # the engine's bounded spin
    ({"GOMP_SPINCOUNT": "5"}, "5"),                  # the user's own setting is kept
    ({"OMP_WAIT_POLICY": "passive"}, None),          # a wait policy of the user's: no spin count added
])
def test_openmp_threads_spin_a_bounded_while_unless_the_user_chose(env, expected):
    """The threads wait between the parallel regions of the RK4 stages by a bounded spin
    (GOMP_SPINCOUNT), set when the engine loads unless the user set OpenMP's waiting themselves."""
    import os
    import subprocess
    import sys

    base = {k: v for k, v in os.environ.items() if k not in ("GOMP_SPINCOUNT", "OMP_WAIT_POLICY")}
    code = "import os, vsform.engine; print(os.environ.get('GOMP_SPINCOUNT'))"
    out = subprocess.run([sys.executable, "-c", code], env={**base, **env}, capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == str(expected)
