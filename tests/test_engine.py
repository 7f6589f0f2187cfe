"""The fixed-step engine and the compiled closed loop, held to the reference implementation.

Reference: :meth:`vsform.core.closed_loop.System.evaluate` (the closed loop, vectorised) and
:func:`vsform.sim.integrate.simulate` with tight tolerances. Speed is measured in benchmarks/bench_speed.py,
never asserted here.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
import sympy as sp
from conftest import triangle, triangle_dict

from vsform import paper
from vsform.build import build_system
from vsform.config.load import load_scenario, scenario_from_dict
from vsform.core.closed_loop import System
from vsform.core.reference import UnicycleReference
from vsform.engine import (
    HAVE_NUMBA,
    EngineOptions,
    Ensemble,
    NpySink,
    fastmath,
    large_formation,
    run,
    run_ensemble,
    run_many,
    unsupported_features,
)
from vsform.engine.adaptive import FusedClosedLoop
from vsform.engine.program import compile_program, run_program
from vsform.errors import ScenarioError, SimulationError
from vsform.expr import T
from vsform.sim.integrate import SolverOptions
from vsform.sim.run import simulate

needs_numba = pytest.mark.skipif(not HAVE_NUMBA, reason="the compiled path needs the extra [fast] (numba)")
ROOT = Path(__file__).resolve().parents[1]
BACKENDS = ["numpy", pytest.param("numba", marks=needs_numba)]


def _short(case: str, duration: float):
    return paper.scenario(case).model_copy(update={"duration": duration, "perturbations": []})


def _random_states(system: System, t: float, rng: np.random.Generator) -> np.ndarray:
    d = system.formation.desired(np.array([t]))
    n = system.n_robots
    z = np.zeros((n, system.state_size))
    z[:, 0] = d.x[0] + rng.normal(scale=2.0, size=n)
    z[:, 1] = d.y[0] + rng.normal(scale=2.0, size=n)
    z[:, 2] = d.theta[0] + rng.normal(scale=0.7, size=n)
    if system.state_size == 5:
        z[:, 3] = d.v[0] + rng.normal(size=n)
        z[:, 4] = d.omega[0] + rng.normal(size=n)
    return z


# ---------------------------------------------------------------------------------------------------
# Building blocks: branch-free trigonometry, the register program, the VC quadrature.


def test_fastmath_is_within_two_ulp_of_libm(rng):
    x = np.concatenate([rng.uniform(-20, 20, 2000), rng.uniform(-1e5, 1e5, 500), np.arange(-16, 17) * np.pi / 4])
    for xi in x:
        s, c = fastmath.sincos(float(xi))
        assert abs(s - math.sin(xi)) <= 4.5e-16 and abs(c - math.cos(xi)) <= 4.5e-16
    ys = rng.normal(size=1000) * 10.0 ** rng.integers(-3, 4, 1000)
    for y, xx in zip(ys, rng.normal(size=1000), strict=True):
        want = math.atan2(y, xx)
        assert abs(fastmath.atan2(float(y), float(xx)) - want) <= 4.5e-16 * max(1.0, abs(want))
    for y, xx in [(0.0, 1.0), (0.0, -1.0), (1.0, 0.0), (-1.0, 0.0), (-0.0, -1.0), (0.0, 0.0)]:
        assert fastmath.atan2(y, xx) == math.atan2(y, xx)


def test_register_program_matches_lambdify(rng):
    exprs = [sp.sin(0.3 * T) ** 2 + sp.exp(-T / 7) * sp.cos(T), sp.sqrt(1 + T**2) / (2 + sp.tanh(T - 3)),
             sp.atan2(sp.sin(T), 1.5 + sp.cos(T)), sp.log(2 + sp.cosh(0.1 * T)),
             sp.atan(T / 3) + sp.asin(0.3 * sp.sin(T)) * sp.acos(0.2 * sp.cos(T)) + sp.tan(0.1 * T) * T**-3,
             (1 + T) ** sp.Rational(3, 2) + 2**T + sp.pi]
    kinked = sp.Abs(sp.sinh(0.2 * T - 1))  # |.| and its derivative (sign); its second one is a delta
    derivs = [sp.diff(e, T, k) for e in exprs for k in range(3)] + [kinked, sp.diff(kinked, T)]
    prog = compile_program(derivs)
    f = sp.lambdify(T, derivs, "numpy")
    regs = np.empty(prog.n_registers)
    for t in rng.uniform(0.5, 9.0, 25):
        run_program(prog.code.ravel(), prog.consts, regs, float(t))
        np.testing.assert_allclose(regs[prog.outputs], np.array(f(t), dtype=float), rtol=1e-13, atol=1e-13)


def test_unicycle_centre_quadrature_matches_the_circle():
    """Constant (v, omega): the VC is a circle of radius v / omega (closed form), to 1e-12 over 300 s."""
    ref = UnicycleReference(2.5, 0.4, (0.4, -0.3, 0.25))
    t = np.linspace(0.0, 300.0, 3001)
    z = ref.sample(t).pos[0]
    th = 0.25 + 0.4 * t
    r = 2.5 / 0.4
    np.testing.assert_allclose(z[:, 0], 0.4 + r * (np.sin(th) - np.sin(0.25)), atol=1e-11)
    np.testing.assert_allclose(z[:, 1], -0.3 - r * (np.cos(th) - np.cos(0.25)), atol=1e-11)


# ---------------------------------------------------------------------------------------------------
# The compiled closed loop of the adaptive path.

_FUSED_CASES = {
    "kinematic": lambda: triangle("kinematic"),
    "dynamic-mass": lambda: triangle("dynamic", defaults={"mass": 1.8, "inertia": 0.4}),
    "path-reference": lambda: paper.section5(True),
    "moving-places": lambda: scenario_from_dict(
        {**triangle_dict("dynamic"), "robots": [
            {**r, "place": [f"{r['place'][0]} + 0.3*sin(0.4*t)", f"{r['place'][1]}*(1 + 0.1*cos(0.2*t))"]}
            for r in triangle_dict("dynamic")["robots"]]}, "test"),
    "no-closed-form-heading": lambda: scenario_from_dict(
        {**triangle_dict("kinematic"), "reference": {"type": "unicycle", "v": 1.4,
                                                     "omega": "0.3*tanh(sin(0.5*t))", "start": [0.2, 0.1, 0.3]}},
        "test"),
}


@needs_numba
@pytest.mark.parametrize("case", list(_FUSED_CASES))
def test_fused_closed_loop_equals_system_evaluate(case, rng):
    """The compiled right-hand side is System.evaluate's, to 1e-12; its Jacobian is the derivative."""
    sc = _FUSED_CASES[case]()
    system = build_system(sc)
    fused = FusedClosedLoop.build(system, sc.duration)
    assert fused is not None
    for t in rng.uniform(0.0, sc.duration, 6):
        z = _random_states(system, t, rng)
        want = system.evaluate(np.array([t]), z[None]).derivative[0]
        vc = system.formation.reference._integrated(np.array([t]))[:, 0] if fused.n_vc else np.zeros(0)
        y = np.concatenate([z.ravel(), vc[: fused.n_vc]])
        got = fused.rhs(t, y)[: z.size].reshape(z.shape)
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12 * np.abs(want).max())
        jac = fused.jacobian(t, y)
        eps = 1e-6 * (1.0 + np.abs(y))
        fd = np.stack([(fused.rhs(t, y + e) - fused.rhs(t, y - e)) / (2 * e[k])
                       for k, e in enumerate(np.diag(eps))], axis=1)
        np.testing.assert_allclose(jac, fd, rtol=1e-5, atol=1e-5 * np.abs(fd).max())


@needs_numba
@pytest.mark.parametrize("law", ["kinematic", "dynamic"])
def test_compiled_adaptive_path_equals_reference_path(law):
    """simulate() with the compiled closed loop (default) and with System.evaluate agree to the tolerance."""
    sc = triangle(law, duration=8.0, perturbations=[{"time": 4.0, "robot": 2, "displacement": [0.7, -0.4]}])
    fast = simulate(sc)
    slow = simulate(sc, options=SolverOptions("DOP853", 1e-10, 1e-10, compiled=False))
    assert fast.info["solver"]["compiled"] and not slow.info["solver"]["compiled"]
    np.testing.assert_allclose(fast.pose, slow.pose, atol=1e-7)
    np.testing.assert_allclose(fast.velocity, slow.velocity, atol=1e-6)
    lsoda = simulate(sc, options=SolverOptions("LSODA", 1e-10, 1e-10))
    np.testing.assert_allclose(lsoda.pose, slow.pose, atol=1e-6)


# ---------------------------------------------------------------------------------------------------
# The fixed-step engine against the adaptive simulator.


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("case", ["kinematic-connected", "dynamic-disconnected"])
def test_engine_converges_at_order_four_to_the_adaptive_solution(backend, case):
    """Paper cases through the violent initial transient: errors fall 16-fold per halving of h."""
    sc = _short(case, 3.0 if backend == "numpy" else 20.0)
    ref = simulate(sc, options=SolverOptions("DOP853", 1e-12, 1e-12))
    errors = []
    for h in (0.01, 0.005, 0.0025):
        res = run(sc, EngineOptions(step=h, backend=backend))
        np.testing.assert_array_equal(res.t, ref.t)
        errors.append(np.abs(res.pose[..., :2] - ref.pose[..., :2]).max())
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all((orders > 3.6) & (orders < 4.6)), (errors, orders)
    assert errors[-1] < 1e-5


@needs_numba
@pytest.mark.parametrize("case", ["kinematic-disconnected", "dynamic-connected"])
def test_engine_agrees_with_adaptive_on_full_paper_case(case):
    """The whole 300 s with the perturbation at 200 s, h = 2.5 ms: within 1e-5 m of the adaptive solution."""
    sc = paper.scenario(case)
    ref = simulate(sc, options=SolverOptions("LSODA", 1e-10, 1e-10))
    res = run(sc, EngineOptions(step=0.0025))
    assert np.abs(res.pose[..., :2] - ref.pose[..., :2]).max() < 1e-5
    # The perturbation is applied at the jump and the sample at t = 200 s is taken just after it.
    k = int(np.argmin(np.abs(res.t - 200.0)))
    np.testing.assert_allclose(res.pose[k], ref.pose[k], atol=1e-5)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("case", ["moving-places", "path-reference"])
def test_engine_follows_moving_places_and_path_references(backend, case):
    """Time-varying shapes p_i(t) and a closed-form VC path (45)-(46) through the engine: 4th order."""
    sc = _FUSED_CASES[case]().model_copy(update={"duration": 3.0, "perturbations": []})
    ref = simulate(sc, options=SolverOptions("DOP853", 1e-12, 1e-12))
    e = [np.abs(run(sc, EngineOptions(step=h, backend=backend)).pose - ref.pose).max() for h in (0.025, 0.0125)]
    assert 12.0 < e[0] / e[1] < 20.0 or e[1] < 1e-11, e


@pytest.mark.parametrize("backend", BACKENDS)
def test_held_law_converges_at_order_one(backend):
    """The sampled-data law (held over a step) tends to the continuous closed loop like O(h)."""
    sc = triangle("kinematic", duration=3.0)
    ref = run(sc, EngineOptions(step=0.0025, backend=backend))  # RK4 error ~1e-9: the continuous loop
    e = [np.abs(run(sc, EngineOptions(step=h, law_evaluation="hold", backend=backend)).pose - ref.pose).max()
         for h in (0.025, 0.0125)]
    assert 1.6 < e[0] / e[1] < 2.5


# ---------------------------------------------------------------------------------------------------
# Compiled and numpy paths, ensembles.


def _ensemble_scenarios(law: str, n: int, rng: np.random.Generator):
    out = []
    for b in range(n):
        d = triangle_dict(law, duration=2.0)
        for r in d["robots"]:
            r["pose"] = [r["pose"][0] + rng.normal(), r["pose"][1] + rng.normal(), r["pose"][2] + 0.3 * rng.normal()]
            r["gains"] = {k: v * rng.uniform(0.5, 2.0) for k, v in r["gains"].items()}
            if law == "dynamic":
                r["mass"] = float(rng.uniform(0.5, 3.0))
        for e in d["graph"]["edges"]:
            e["ct_x"] *= rng.uniform(0.5, 2.0)
        d["perturbations"] = [{"time": float(rng.choice([0.5, 1.0, 1.5])), "robot": int(rng.integers(1, 4)),
                               "displacement": rng.normal(size=2).tolist()}] if b % 2 else []
        if b == 3:  # another virtual centre in the same ensemble
            d["reference"] = {**d["reference"], "v": "1.1 + 0.3*sin(0.4*t)"}
        out.append(scenario_from_dict(d, "test"))
    return out


@needs_numba
@pytest.mark.parametrize("law", ["kinematic", "dynamic"])
@pytest.mark.parametrize("mode", ["stage", "hold"])
def test_numpy_and_compiled_paths_agree(law, mode, rng):
    ens = Ensemble.from_scenarios(_ensemble_scenarios(law, 5, rng))
    a = run_ensemble(ens, EngineOptions(step=0.01, law_evaluation=mode, backend="numpy"))
    b = run_ensemble(ens, EngineOptions(step=0.01, law_evaluation=mode, backend="numba"))
    scale = np.abs(a.state).max()
    assert np.abs(a.state - b.state).max() <= 1e-12 * scale


@needs_numba
def test_numpy_and_compiled_paths_agree_on_a_random_geometric_graph():
    ens = large_formation(400, "random_geometric", law="dynamic", duration=0.5, output_step=0.1)
    a = run_ensemble(ens, EngineOptions(step=0.01, backend="numpy"))
    b = run_ensemble(ens, EngineOptions(step=0.01, backend="numba"))
    assert np.abs(a.state - b.state).max() <= 1e-12 * np.abs(a.state).max()


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("law", ["kinematic", "dynamic"])
def test_ensemble_equals_runs_one_by_one(backend, law, rng):
    """B members advanced in one array give exactly the runs done alone (gains, poses, jumps, VCs differ)."""
    scenarios = _ensemble_scenarios(law, 6, rng)
    opt = EngineOptions(step=0.01, backend=backend)
    together = run_many(scenarios, opt)
    for sc, res in zip(scenarios, together, strict=True):
        alone = run(sc, opt)
        np.testing.assert_array_equal(res.pose, alone.pose)
        np.testing.assert_array_equal(res.velocity, alone.velocity)


def test_ensemble_rejects_another_structure():
    with pytest.raises(ScenarioError, match="graph edges"):
        Ensemble.from_scenarios([triangle(), triangle(coupled=False)])
    with pytest.raises(ScenarioError, match="robots and the"):
        Ensemble.from_scenarios([triangle("kinematic"), triangle("dynamic")])


# ---------------------------------------------------------------------------------------------------
# Scale, output, errors.


@pytest.mark.parametrize("topology", ["ring", "grid", "random_geometric"])
def test_large_formation_of_ten_thousand_robots(topology, tmp_path):
    """N = 10^4, a short run: errors shrink; streamed output equals the in-memory output."""
    ens = large_formation(10_000, topology, duration=0.6, output_step=0.2)
    assert ens.nbytes() < 64 * ens.n_robots * 8 + 40 * ens.nnz  # O(N + E)
    opt = EngineOptions(step=0.02)
    mem = run_ensemble(ens, opt)
    path = tmp_path / "states.npy"
    disk = run_ensemble(ens, opt, sink=NpySink(path))
    assert path.exists() and not list(tmp_path.glob(".*.tmp"))
    np.testing.assert_array_equal(np.asarray(disk.state), mem.state)
    assert mem.state.shape == (4, 1, 10_000, 3) and np.all(np.isfinite(mem.state))
    system_free_error = _errors_of_large(ens, mem)
    assert system_free_error[-1] < 0.8 * system_free_error[0]


def _errors_of_large(ens: Ensemble, out) -> np.ndarray:
    """Mean position error to the desired positions (12), from the VC and the places."""
    f = ens.formations[0]
    smp = f.reference.sample(out.t)
    c, s = np.cos(smp.theta[0])[:, None], np.sin(smp.theta[0])[:, None]
    x_d = smp.pos[0, :, 0, None] + c * f.places[:, 0] - s * f.places[:, 1]
    y_d = smp.pos[0, :, 1, None] + s * f.places[:, 0] + c * f.places[:, 1]
    return np.hypot(out.state[:, 0, :, 0] - x_d, out.state[:, 0, :, 1] - y_d).mean(axis=1)


def test_failed_stream_leaves_nothing(tmp_path):
    sc = scenario_from_dict({**triangle_dict(), "reference": {"type": "unicycle", "v": "1 - 0.5*t", "omega": 0.2},
                             "robots": [{**r, "place": [0, 0]} for r in triangle_dict()["robots"]],
                             "graph": {"edges": []}, "duration": 4.0}, "test")
    ens = Ensemble.from_scenarios([sc])
    with pytest.raises(SimulationError, match="vanishes at t = 2"):
        run_ensemble(ens, EngineOptions(step=0.01), sink=NpySink(tmp_path / "x.npy"))
    assert list(tmp_path.iterdir()) == []


def test_step_must_divide_the_times():
    with pytest.raises(ScenarioError, match="duration"):
        run(triangle(duration=1.0), EngineOptions(step=0.3))
    with pytest.raises(ScenarioError, match="perturbation time"):
        run(triangle(duration=1.0, perturbations=[{"time": 0.505, "robot": 1, "displacement": [1, 0]}]),
            EngineOptions(step=0.01))


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("law", ["kinematic", "dynamic"])
def test_output_grid_is_simulates_when_the_duration_is_off_the_output_grid(backend, law, tmp_path):
    """duration 1.05 s, output_step 0.1 s: simulate() records t = 0, 0.1, ..., 1.0 and 1.05; so must the
    engine, its last sample the final state (the same as a run whose grid holds 1.05 gives there)."""
    sc = triangle(law, duration=1.05, output_step=0.1,
                  perturbations=[{"time": 0.5, "robot": 2, "displacement": [0.3, -0.2]}])
    ref = simulate(sc, options=SolverOptions("DOP853", 1e-12, 1e-12))
    assert ref.t.size == 12 and ref.t[-1] == 1.05
    for h in (0.05, 0.01):
        opt = EngineOptions(step=h, backend=backend)
        res = run(sc, opt)
        np.testing.assert_array_equal(res.t, ref.t)
        fine = run_ensemble(Ensemble.from_scenarios([sc.model_copy(update={"output_step": 0.05})]), opt)
        np.testing.assert_array_equal(fine.t[-1], 1.05)
        np.testing.assert_array_equal(res.pose[-1], fine.state[-1, 0, :, :3])
        np.testing.assert_array_equal(res.pose[-2], fine.state[-2, 0, :, :3])  # t = 1.0
        streamed = run_ensemble(Ensemble.from_scenarios([sc]), opt, sink=NpySink(tmp_path / f"{h}.npy"))
        np.testing.assert_array_equal(streamed.t, ref.t)
        np.testing.assert_array_equal(streamed.state[:, 0, :, :3], res.pose)
    assert np.abs(res.pose[..., :2] - ref.pose[..., :2]).max() < 1e-6  # h = 0.01: RK4's error, at every sample


def test_output_times_off_the_steps_are_refused():
    """An output step within the tolerance of a multiple of h but not one would drift off the steps."""
    sc = triangle(duration=1.0, output_step=0.0010000009)
    with pytest.raises(ScenarioError, match=re.escape("output_step: the output times of output_step 0.0010000009")):
        run(sc, EngineOptions(step=0.0005))


# ---------------------------------------------------------------------------------------------------
# What the engine does not implement, it refuses (naming the scenario and the key).


@pytest.mark.parametrize(
    ("extra", "key"),
    [
        ({"sample_period": 0.01}, "sample_period"),
        ({"sample_period": 0.01, "network": {"delay": 0.05}}, "network"),
        ({"sample_period": 0.01, "sensing": {"position_std": 0.01}}, "sensing"),
        ({"sample_period": 0.01, "actuation": {"loss": 0.1}}, "actuation"),
        ({"sample_period": 0.01, "defaults": {"profile": "epuck"}}, "defaults.profile"),
        ({"leader_follower": {"offset": 0.3}}, "leader_follower"),
        ({"law": "dynamic", "plant": {"mass": 2.0}}, "plant.mass"),
        ({"law": "dynamic", "plant": {"inertia": [0.5, 0.6, 0.7]}}, "plant.inertia"),
    ],
)
def test_engine_refuses_what_it_does_not_implement(extra, key):
    sc = triangle(duration=1.0, name="probe", **extra)
    assert key in [path for path, _, _ in unsupported_features(sc)]
    with pytest.raises(ScenarioError, match=rf"scenario 'probe'.*{re.escape(key)}.*does not implement"):
        run(sc, EngineOptions(step=0.01))
    with pytest.raises(ScenarioError, match=rf"scenario 'probe' \(member 2\).*{re.escape(key)}"):
        Ensemble.from_scenarios([triangle(duration=1.0), sc])


def test_a_robot_profile_is_refused_by_its_path():
    d = triangle_dict(duration=1.0, sample_period=0.01)
    d["robots"][1]["profile"] = "epuck"
    assert [p for p, _, _ in unsupported_features(scenario_from_dict(d, "test"))] == [
        "sample_period", "robots[2].profile"]


@pytest.mark.parametrize("path", sorted((ROOT / "scenarios").glob("*.yaml")), ids=lambda p: p.stem)
def test_engine_accepts_exactly_the_scenarios_simulate_runs_as_the_ideal_loop(path):
    """The engine's rule and simulate's dispatch agree: what simulate integrates as the plain closed loop
    (16)/(36) with (10)/(29), the engine accepts; anything simulate hands to the sampled-data loop or a
    baseline, the engine refuses."""
    from vsform.sim.sampled import realistic_loop_needed

    sc = load_scenario(path)
    plain = sc.leader_follower is None and not realistic_loop_needed(sc) and sc.network is None
    assert (unsupported_features(sc) == []) == plain
    if plain:
        Ensemble.from_scenarios([sc])  # builds
    else:
        with pytest.raises(ScenarioError, match="does not implement"):
            Ensemble.from_scenarios([sc])


def test_engine_accepts_tracking_only_and_no_plant_key_is_without_an_effect():
    """tracking_only is the law with zero couplings (implemented); friction or timestep of an ideal plant
    would change nothing in (10)/(29), so they are refused where they are written (no key without an
    effect), and the engine's check covers every plant key."""
    assert unsupported_features(triangle(tracking_only=True)) == []
    with pytest.raises(ScenarioError, match="plant: timestep: a setting of the mujoco plant"):
        triangle(plant={"type": "ideal", "friction": 2.0, "timestep": 0.002})
