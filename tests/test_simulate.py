"""The simulator against closed forms, Lyapunov functions (23)/(39), invariances and random graphs."""

import numpy as np
import pytest
from conftest import triangle, triangle_dict
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.linalg import expm

from vsform import paper
from vsform.build import build_system
from vsform.config.load import scenario_from_dict
from vsform.result import tracking_error_norm
from vsform.sim.check import check
from vsform.sim.integrate import SolverOptions
from vsform.sim.run import simulate
from vsform.timebase import output_grid


def test_thetae_obeys_linear_closed_loop_exactly():
    """Under (16), dThetae/dt = -C^theta Thetae (Eq. (17)), whatever the other errors do."""
    sc = triangle("kinematic", duration=15.0)
    res = simulate(sc)
    Ct = build_system(sc).matrices.C_theta.toarray()
    th0 = res.error[0, :, 2]
    for k in (20, 100, 300):
        np.testing.assert_allclose(res.error[k, :, 2], expm(-Ct * res.t[k]) @ th0, atol=1e-7)


def _aligned(sc_dict, law):
    """Start every robot on its desired heading (thetae = 0) and, dynamic, omega = omega_d (omegae = 0)."""
    sc = scenario_from_dict(sc_dict, "test")
    d = build_system(sc).formation.desired(np.array([0.0]))
    for i, r in enumerate(sc_dict["robots"]):
        r["pose"] = [r["pose"][0], r["pose"][1], float(d.theta[0, i])]
        if law == "dynamic":
            r["velocity"] = [0.4, float(d.omega[0, i])]
    return scenario_from_dict(sc_dict, "test")


def lyapunov_23(res, system):
    Xe, Ye = res.error[..., 0], res.error[..., 1]
    M = np.eye(system.n_robots) + system.matrices.C_y.toarray()
    return 0.5 * (np.sum(Xe * Xe, axis=1) + np.einsum("ti,ij,tj->t", Ye, M, Ye))


def test_lyapunov_23_non_increasing_in_first_cascade_stage():
    sc = _aligned(triangle_dict("kinematic", duration=25.0), "kinematic")
    res = simulate(sc)
    system = build_system(sc)
    assert np.abs(res.error[..., 2]).max() < 1e-9
    V = lyapunov_23(res, system)
    assert np.all(np.diff(V) <= 1e-9 * V[0])
    assert V[-1] < 0.2 * V[0]
    # and its rate is -Xe' C^x Xe, Eq. (24)
    Cx = system.matrices.C_x.toarray()
    rate = -np.einsum("ti,ij,tj->t", res.error[..., 0], Cx, res.error[..., 0])
    np.testing.assert_allclose(np.gradient(V, res.t)[5:-5], rate[5:-5], rtol=2e-2, atol=1e-3 * V[0])


def test_lyapunov_39_non_increasing_in_first_cascade_stage():
    sc = _aligned(triangle_dict("dynamic", duration=25.0, defaults={"mass": 1.8, "inertia": 0.4}), "dynamic")
    res = simulate(sc)
    system = build_system(sc)
    assert np.abs(res.error[..., 2]).max() < 1e-8
    assert np.abs(res.velocity_error[..., 1]).max() < 1e-8
    Ve = res.velocity_error[..., 0]
    V = lyapunov_23(res, system) + 0.5 * np.sum(Ve * Ve / system.dynamic_gains.c_vx, axis=1)
    assert np.all(np.diff(V) <= 1e-9 * V[0])
    assert V[-1] < 0.3 * V[0]


def _rotated(d, phi, shift):
    c, s = np.cos(phi), np.sin(phi)
    R = np.array([[c, -s], [s, c]])
    out = {**d}
    x0, y0, th0 = d["reference"]["start"]
    p = R @ np.array([x0, y0]) + shift
    out["reference"] = {**d["reference"], "start": [float(p[0]), float(p[1]), th0 + phi]}
    robots = []
    for r in d["robots"]:
        q = R @ np.array(r["pose"][:2]) + shift
        robots.append({**r, "pose": [float(q[0]), float(q[1]), r["pose"][2] + phi]})
    out["robots"] = robots
    out["perturbations"] = [{**pp, "displacement": (R @ np.array(pp["displacement"])).tolist()}
                            for pp in d.get("perturbations", [])]
    return out


@pytest.mark.parametrize("law", ["kinematic", "dynamic"])
def test_rotation_and_translation_invariance(law):
    d = triangle_dict(law, duration=12.0, perturbations=[{"time": 6.0, "robot": 2, "displacement": [0.8, -0.5]}])
    phi, shift = 1.1, np.array([7.5, -3.2])
    a = simulate(scenario_from_dict(d, "a"))
    b = simulate(scenario_from_dict(_rotated(d, phi, shift), "b"))
    c, s = np.cos(phi), np.sin(phi)
    R = np.array([[c, -s], [s, c]])
    np.testing.assert_allclose(a.pose[..., :2] @ R.T + shift, b.pose[..., :2], atol=1e-6)
    np.testing.assert_allclose(a.pose[..., 2] + phi, b.pose[..., 2], atol=1e-7)
    np.testing.assert_allclose(a.error, b.error, atol=1e-6)
    np.testing.assert_allclose(a.velocity, b.velocity, atol=1e-5)


def test_dynamic_closed_loop_independent_of_mass_and_inertia():
    a = simulate(triangle("dynamic", duration=10.0))
    b = simulate(triangle("dynamic", duration=10.0, defaults={"mass": 3.7, "inertia": 0.23}))
    np.testing.assert_allclose(a.pose, b.pose, atol=1e-7)
    np.testing.assert_allclose(b.force[..., 0], 3.7 * a.force[..., 0], rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(b.force[..., 1], 0.23 * a.force[..., 1], rtol=1e-5, atol=1e-6)


def test_perturbation_is_a_jump_of_one_robot():
    d = triangle_dict("kinematic", duration=6.0, perturbations=[{"time": 3.0, "robot": 2, "displacement": [1.5, -0.7],
                                                                 "heading": 0.4}])
    with_jump = simulate(scenario_from_dict(d, "t"))
    d["perturbations"] = []
    without = simulate(scenario_from_dict(d, "t"))
    k = int(np.searchsorted(with_jump.t, 3.0))
    assert with_jump.t[k] == 3.0
    np.testing.assert_allclose(with_jump.pose[:k], without.pose[:k], atol=1e-12)
    np.testing.assert_allclose(with_jump.pose[k, 1] - without.pose[k, 1], [1.5, -0.7, 0.4], atol=1e-9)
    np.testing.assert_allclose(with_jump.pose[k, [0, 2]], without.pose[k, [0, 2]], atol=1e-12)


def test_result_shapes_time_first_never_squeezed():
    d = triangle_dict("dynamic", duration=1.0)
    d["robots"] = d["robots"][:1]
    d["graph"] = {"edges": []}
    res = simulate(scenario_from_dict(d, "t"))
    n_t = output_grid(1.0, 0.05).size
    assert res.pose.shape == (n_t, 1, 3)
    assert res.velocity.shape == (n_t, 1, 2)
    assert res.force.shape == (n_t, 1, 2)
    assert res.error.shape == (n_t, 1, 3)


def test_tracking_only_is_zero_coupling():
    a = simulate(triangle("kinematic", duration=5.0, tracking_only=True))
    b = simulate(triangle("kinematic", duration=5.0, coupled=False))
    np.testing.assert_array_equal(a.pose, b.pose)


def test_single_robot_tracking_converges_and_is_not_coupled():
    """Tracking-only robots do not feel each other: each equals its run alone."""
    d = triangle_dict("kinematic", duration=8.0, coupled=False)
    both = simulate(scenario_from_dict(d, "t"))
    alone = {**d, "robots": d["robots"][1:2]}
    one = simulate(scenario_from_dict(alone, "t"))
    np.testing.assert_allclose(both.pose[:, 1], one.pose[:, 0], atol=1e-7)


def _random_scenario(seed, n):
    r = np.random.default_rng(seed)
    # a random spanning tree plus extra edges: connected
    edges = [(int(r.integers(0, i)), i) for i in range(1, n)]
    edges += [(i, j) for i in range(n) for j in range(i + 2, n) if r.random() < 0.3]
    edges = sorted({(min(a, b), max(a, b)) for a, b in edges})
    ang = np.sort(r.uniform(0, 2 * np.pi, n))
    rad = r.uniform(0.5, 2.0, n)
    robots = []
    for i in range(n):
        p = [float(rad[i] * np.cos(ang[i])), float(rad[i] * np.sin(ang[i]))]
        pose = [p[0] + float(r.normal(0, 0.5)), p[1] + float(r.normal(0, 0.5)), float(r.normal(0, 0.4))]
        robots.append({"pose": pose,
                       "place": p,
                       "gains": {"c_x": float(r.uniform(0.5, 3)), "c_y": float(r.uniform(0.5, 3)),
                                 "c_theta": float(r.uniform(0.5, 2))}})
    return scenario_from_dict({
        "duration": 40.0, "output_step": 0.5,
        "reference": {"type": "unicycle", "v": 2.0, "omega": "0.3*sin(0.4*t) + 0.15", "start": [0, 0, 0]},
        "robots": robots,
        "graph": {"edges": [{"between": [a + 1, b + 1], "ct_x": float(r.uniform(0.1, 3)),
                             "ct_y": float(r.uniform(0.1, 3)), "ct_theta": float(r.uniform(0.1, 2))}
                            for a, b in edges]},
    }, "random")


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 2**31 - 1), st.integers(2, 6))
def test_random_connected_graphs_check_passes_and_errors_decay(seed, n):
    sc = _random_scenario(seed, n)
    report = check(sc)
    assert report.ok, report.text()
    assert next(c for c in report.conditions if c.name == "graph connected").holds
    res = simulate(sc)
    e = tracking_error_norm(res)
    assert np.all(np.isfinite(e))
    late, early = res.t >= 35.0, res.t <= 5.0
    assert e[late].max() < 0.5 * max(e[early].max(), 1e-3)
    th = np.abs(res.error[..., 2])
    assert th[late].max() < 0.05 * max(th[0].max(), 1e-3)


def _against_independent_reference(sc):
    """Largest position difference [m] between the scenario's own integrator settings and DOP853 at
    rtol = atol = 1e-11 (another method, much tighter tolerances), on the same output grid."""
    default = simulate(sc)
    reference = simulate(sc, options=SolverOptions("DOP853", 1e-11, 1e-11))
    np.testing.assert_array_equal(default.t, reference.t)
    return float(np.abs(default.pose[..., :2] - reference.pose[..., :2]).max())


@pytest.mark.parametrize("case", paper.CASES)
def test_default_tolerances_agree_with_independent_reference(case):
    """The paper cases with their default settings (LSODA, rtol = atol = 1e-9) agree with DOP853 at
    1e-11 to 1e-5 m in position, through the perturbation: Section 4 shortened to 40 s with the
    jump moved to t = 20 s (the full runs are in the slow test below), Section 5 as shipped (60 s)."""
    sc = paper.scenario(case)
    assert sc.integrator.method == "LSODA" and sc.integrator.rtol == sc.integrator.atol == 1e-9
    if sc.duration > 60:
        jumps = [p.model_copy(update={"time": 20.0}) for p in sc.perturbations]
        sc = sc.model_copy(update={"duration": 40.0, "perturbations": jumps})
    assert sc.perturbations and 0 < sc.perturbations[0].time < sc.duration
    assert _against_independent_reference(sc) < 1e-5


@pytest.mark.slow
@pytest.mark.parametrize("case", [c for c in paper.CASES if not c.startswith("experiment")])
def test_default_tolerances_agree_with_independent_reference_full_run(case):
    """The same on the full 300 s Section-4 runs with the jump at t = 200 s (about 20 s in all)."""
    sc = paper.scenario(case)
    assert sc.duration == 300 and sc.perturbations[0].time == 200
    assert _against_independent_reference(sc) < 1e-5


def test_perturbations_at_the_start_and_at_the_end():
    """A jump at t = 0 acts on the initial state (the first sample is taken after it); one at t = duration
    changes only the last sample, by exactly the displacement."""
    base = triangle_dict("kinematic", duration=2.0)
    plain = simulate(scenario_from_dict(base, "t"))
    d = triangle_dict("kinematic", duration=2.0, perturbations=[
        {"time": 2.0, "robot": 2, "displacement": [3.0, -1.0]}])
    end = simulate(scenario_from_dict(d, "t"))
    np.testing.assert_allclose(end.pose[:-1], plain.pose[:-1], atol=1e-12)
    np.testing.assert_allclose(end.pose[-1, 1] - plain.pose[-1, 1], [3.0, -1.0, 0.0], atol=1e-9)
    d = triangle_dict("kinematic", duration=2.0, perturbations=[
        {"time": 0.0, "robot": 1, "displacement": [0.6, 0.2]}])
    start = simulate(scenario_from_dict(d, "t"))
    np.testing.assert_allclose(start.pose[0, 0] - plain.pose[0, 0], [0.6, 0.2, 0.0], atol=1e-12)
    moved = {**base, "robots": [{**base["robots"][0], "pose": [2.9, -1.5, 0.6]}, *base["robots"][1:]]}
    np.testing.assert_allclose(start.pose, simulate(scenario_from_dict(moved, "t")).pose, atol=1e-12)


@pytest.mark.parametrize("compiled", [True, False])
def test_thetae_is_not_wrapped_for_large_initial_heading_errors(compiled):
    """Robots starting with |thetae| > pi (as robot 2 of Section 4, theta = pi): thetae is continuous and
    still obeys dThetae/dt = -C^theta Thetae exactly (equations.md, Note on (14)); a wrapped thetae jumps."""
    d = triangle_dict("kinematic", duration=6.0)
    th_d = build_system(scenario_from_dict(d, "t")).formation.desired(np.array([0.0])).theta[0]
    for r, off in zip(d["robots"], (4.0, -3.6, 2.9), strict=True):
        r["pose"] = [r["pose"][0], r["pose"][1], float(th_d[d["robots"].index(r)] + off)]
    sc = scenario_from_dict(d, "t")
    res = simulate(sc, options=SolverOptions("DOP853", 1e-10, 1e-10, compiled=compiled))
    np.testing.assert_allclose(res.error[0, :, 2], [-4.0, 3.6, -2.9], atol=1e-12)
    Ct = build_system(sc).matrices.C_theta.toarray()
    for k in (10, 40, 120):
        np.testing.assert_allclose(res.error[k, :, 2], expm(-Ct * res.t[k]) @ res.error[0, :, 2], atol=1e-7)
