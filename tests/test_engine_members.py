"""Ensembles with the inner loop across members (issue 15, item 4): bit for bit the one-member layout.

:mod:`vsform.engine.member_blocks` lays blocks of members of one formation out structure-of-arrays and
computes the shared desired motion once per block; every member's own numbers must stay exactly those of
:mod:`vsform.engine.kernels` (``inner_loop="robots"``), whatever the block width, the number of threads,
the law, its evaluation (per stage or held), the perturbations, the members' gains, masses and initial
states, and the formations (several virtual centres, moving places) in one ensemble.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from conftest import triangle_dict

from vsform.config.load import scenario_from_dict
from vsform.engine import (
    HAVE_NUMBA,
    EngineOptions,
    Ensemble,
    fixed,
    large_formation,
    member_blocks,
    run_ensemble,
    run_many,
)
from vsform.engine._jit import max_threads
from vsform.errors import ScenarioError, SimulationError

needs_numba = pytest.mark.skipif(not HAVE_NUMBA, reason="the member layout is the compiled path's (extra [fast])")


def _scenarios(law: str, n: int, seed: int, moving: bool = False, two_centres: bool = True) -> list:
    """n triangles of one structure: seeded poses, gains, masses and coupling; perturbations on every
    other member (one at t = 0, others mid-run); a second virtual centre on some members; optionally
    moving places."""
    rng = np.random.default_rng(seed)
    out = []
    for b in range(n):
        d = triangle_dict(law, duration=0.6)
        d["output_step"] = 0.04
        for r in d["robots"]:
            r["pose"] = [r["pose"][0] + rng.normal(), r["pose"][1] + rng.normal(), r["pose"][2] + 0.3 * rng.normal()]
            r["gains"] = {k: v * rng.uniform(0.5, 2.0) for k, v in r["gains"].items()}
            if law == "dynamic":
                r["mass"] = float(rng.uniform(0.5, 3.0))
                r["inertia"] = float(rng.uniform(0.1, 0.6))
            if moving:
                r["place"] = [f"{r['place'][0]} + 0.3*sin(0.4*t)", f"{r['place'][1]}*(1 + 0.1*cos(0.2*t))"]
        for e in d["graph"]["edges"]:
            e["ct_x"] *= rng.uniform(0.5, 2.0)
            e["ct_theta"] *= rng.uniform(0.5, 2.0)
        if b % 2:
            d["perturbations"] = [{"time": float(rng.choice([0.0, 0.2, 0.36])), "robot": int(rng.integers(1, 4)),
                                   "displacement": rng.normal(size=2).tolist()}]
        if two_centres and b % 5 == 3:
            d["reference"] = {**d["reference"], "v": "1.1 + 0.3*sin(0.4*t)"}
        out.append(scenario_from_dict(d, "test"))
    return out


def _copies(base: Ensemble, b: int, seed: int) -> Ensemble:
    """B members of one formation with seeded coupling/dynamic gains and initial poses."""
    rng = np.random.default_rng(seed)
    z0 = np.repeat(base.initial_state, b, axis=0)
    z0[..., :2] += rng.uniform(-1.0, 1.0, size=z0[..., :2].shape)
    z0[..., 2] += rng.uniform(-0.3, 0.3, size=z0[..., 2].shape)
    return replace(base, form_of=np.zeros(b, dtype=np.int64),
                   coupling=base.coupling * rng.uniform(0.5, 2.0, size=(b, 3, 1)),
                   dynamic_gains=np.repeat(base.dynamic_gains, b, axis=0) * rng.uniform(0.8, 1.2, size=(b, 3, 1)),
                   mass=np.repeat(base.mass, b, axis=0) * rng.uniform(0.8, 1.2, size=(b, 1)),
                   inertia=np.repeat(base.inertia, b, axis=0), initial_state=z0, systems=None)


def _both(ens: Ensemble, threads: int = 1, **kw) -> tuple:
    """The states of the two layouts with these options."""
    a = run_ensemble(ens, EngineOptions(step=0.01, threads=threads, inner_loop="robots", **kw))
    b = run_ensemble(ens, EngineOptions(step=0.01, threads=threads, inner_loop="members", **kw))
    np.testing.assert_array_equal(a.t, b.t)
    return a.state, b.state


@needs_numba
@pytest.mark.parametrize("law", ["kinematic", "dynamic"])
@pytest.mark.parametrize("mode", ["stage", "hold"])
@pytest.mark.parametrize("moving", [False, True])
def test_member_layout_is_bit_for_bit_the_robot_layout(law, mode, moving):
    """Different gains, masses, poses, perturbations (at t = 0 too), two virtual centres, moving places."""
    ens = Ensemble.from_scenarios(_scenarios(law, 13, seed=4, moving=moving))
    assert len(ens.formations) == 2 and ens.jumps
    a, b = _both(ens, law_evaluation=mode)
    assert np.isfinite(a).all()
    np.testing.assert_array_equal(b, a)


@needs_numba
@pytest.mark.parametrize("law", ["kinematic", "dynamic"])
@pytest.mark.parametrize("mode", ["stage", "hold"])
def test_member_layout_on_threads(law, mode, monkeypatch):
    """Threads 1 and 2 (blocks split across them) give the one-thread bits; so do partial blocks."""
    ens = _copies(Ensemble.from_scenarios(_scenarios(law, 1, seed=2, two_centres=False)), 77, seed=9)
    want = run_ensemble(ens, EngineOptions(step=0.01, inner_loop="robots", threads=1, law_evaluation=mode)).state
    monkeypatch.setattr(fixed, "MIN_WORK", 1)
    monkeypatch.setattr(member_blocks, "WIDTH", 16)  # 77 members: blocks of 16 and one of 13
    monkeypatch.setattr(member_blocks, "MIN_WIDTH", 16)
    assert member_blocks.width_for(3, ens.nnz) == 16
    for threads in sorted({1, min(2, max_threads())}):
        got = run_ensemble(ens, EngineOptions(step=0.01, inner_loop="members", threads=threads,
                                              law_evaluation=mode)).state
        np.testing.assert_array_equal(got, want)


@needs_numba
@pytest.mark.parametrize("law", ["kinematic", "dynamic"])
def test_member_layout_on_larger_formations(law):
    """A ring and a random geometric graph of 40 robots (rows of different lengths), blocks of 32."""
    for topology in ("ring", "random_geometric"):
        ens = _copies(large_formation(40, topology, law=law, duration=0.3, output_step=0.1), 35, seed=1)
        a, b = _both(ens)
        np.testing.assert_array_equal(b, a)


@needs_numba
def test_run_many_results_are_the_same_in_either_layout():
    scenarios = _scenarios("dynamic", 6, seed=11)
    a = run_many(scenarios, EngineOptions(step=0.01, inner_loop="robots"))
    b = run_many(scenarios, EngineOptions(step=0.01, inner_loop="members"))
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x.pose, y.pose)
        np.testing.assert_array_equal(x.velocity, y.velocity)


@needs_numba
def test_a_diverging_member_stays_apart():
    """A non-finite pose in one member spreads through that member only, and is reported the same way."""
    ens = _copies(Ensemble.from_scenarios(_scenarios("kinematic", 1, seed=3, two_centres=False)), 9, seed=5)
    z0 = ens.initial_state.copy()
    z0[4, 1, 0] = np.nan
    ens = replace(ens, initial_state=z0)
    errors = []
    for inner in ("robots", "members"):
        with pytest.raises(SimulationError) as err:
            run_ensemble(ens, EngineOptions(step=0.01, inner_loop=inner))
        errors.append(str(err.value))
    assert errors[0] == errors[1] and "member 5" in errors[0]
    from vsform.engine import kernels
    from vsform.engine.fixed import initial_phase, place_signals, vc_signals

    def states(inner: str) -> np.ndarray:
        n = 20
        t = np.arange(2 * n + 1) * 0.005
        sig, (place, varies) = np.ascontiguousarray(vc_signals(ens, t)), place_signals(ens, t)
        z, phi = ens.initial_state.copy(), initial_phase(ens)
        out = np.zeros((1, *z.shape))
        status, info = np.zeros(ens.n_members, dtype=np.int64), np.zeros((ens.n_members, 2))
        args = (n, 0, 0.01, n, 1, sig, place, varies, ens.form_of, ens.indptr, ens.indices, ens.coupling,
                ens.dynamic_gains, ens.mass, ens.inertia, False, False, ens.min_speed, z, phi, out, status, info)
        if inner == "robots":
            kernels.rk4_block(*args, kernels.csr_rows(*z.shape[:2]))
        else:
            ptr, members = member_blocks.blocks_of(ens.form_of, np.arange(ens.n_members), 4)
            member_blocks.rk4_blocks(1, ptr, members, 4, *args)
        return z

    a, b = states("robots"), states("members")
    np.testing.assert_array_equal(a, b)
    assert np.isnan(a[4]).any() and np.isfinite(np.delete(a, 4, axis=0)).all()


@needs_numba
def test_a_vanishing_desired_speed_stops_the_members_at_the_same_time_and_robot():
    ens = _copies(large_formation(20, "ring", duration=1.0, output_step=0.5), 6, seed=2)
    ens = replace(ens, min_speed=5.0)  # the VC runs at 5 m/s and turns: some robots' v_d fall below 5
    messages = []
    for inner in ("robots", "members"):
        with pytest.raises(SimulationError) as err:
            run_ensemble(ens, EngineOptions(step=0.01, inner_loop=inner))
        messages.append(str(err.value))
    assert messages[0] == messages[1] and "vanishes" in messages[0]


def test_blocks_group_members_by_formation():
    form_of = np.array([0, 1, 0, 0, 1, 2, 0])
    ptr, members = member_blocks.blocks_of(form_of, np.array([0, 1, 2, 3, 4, 5, 6]), 2)
    blocks = [members[ptr[k]:ptr[k + 1]].tolist() for k in range(ptr.size - 1)]
    assert blocks == [[0, 2], [3, 6], [1, 4], [5]]
    ptr, members = member_blocks.blocks_of(form_of, np.array([1, 3, 6]), 8)
    assert [members[ptr[k]:ptr[k + 1]].tolist() for k in range(ptr.size - 1)] == [[3, 6], [1]]


def test_inner_loop_choice():
    one = np.zeros(10_000, dtype=np.int64)
    assert fixed.inner_loop_of("auto", 10_000, 3, 7, one) == "members"
    assert fixed.inner_loop_of("auto", 1, 3, 7, one[:1]) == "robots"  # a single member
    assert fixed.inner_loop_of("auto", 10, 3, 7, np.arange(10)) == "robots"  # every member its own formation
    assert fixed.inner_loop_of("auto", 100, 10_000, 30_000, one[:100]) == "robots"  # a big formation
    assert fixed.inner_loop_of("robots", 10_000, 3, 7, one) == "robots"
    assert fixed.inner_loop_of("members", 1, 3, 7, one[:1]) == "members"
    with pytest.raises(ScenarioError, match="inner_loop"):
        fixed.inner_loop_of("sideways", 10, 3, 7, one[:10])
    assert member_blocks.width_for(3, 7) == member_blocks.WIDTH
    assert member_blocks.width_for(100_000, 300_000) == member_blocks.MIN_WIDTH


def test_inner_loop_is_checked_on_every_backend():
    ens = Ensemble.from_scenarios(_scenarios("kinematic", 2, seed=1))
    with pytest.raises(ScenarioError, match="inner_loop"):
        run_ensemble(ens, EngineOptions(step=0.01, backend="numpy", inner_loop="sideways"))  # type: ignore[arg-type]


@needs_numba
def test_serial_and_parallel_kernels_are_cached_apart():
    """numba's disk cache keys a function by name, line, signature and bytecode, not by its flags: the serial
    and the parallel compilation of one kernel are two function objects of one code (kernels.twin), so that
    neither loads the other's machine code."""
    from vsform.engine import kernels

    for serial, parallel in ((kernels.member_steps, kernels.member_steps_parallel),
                             (member_blocks.rk4_blocks, member_blocks.rk4_blocks_parallel)):
        assert serial.py_func.__code__ is parallel.py_func.__code__
        assert serial.py_func.__qualname__ != parallel.py_func.__qualname__
        assert parallel.targetoptions.get("parallel") and not serial.targetoptions.get("parallel")
