"""The barrier-certificate safety filter (issue 13): its mathematics, its quadratic programme, and the runs.

The sampled-data tolerance. The filter imposes its constraints at the control instants; the commands are
held for a period h in between, during which two projected points can close by at most their relative
speed times h, 2 s h with s = sqrt(max_speed^2 + (l max_turn_rate)^2) the largest speed of a projected
point under the limits. So the least distance between two robot centres is checked against
``distance - 2 s h`` (TOL below); in these runs it in fact stays above the safety distance itself, for
the projection leaves 2 l of room (the centres are kept ``distance + 2 l`` apart at the instants, less
what is lost in a hold).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import triangle_dict
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from vsform.build import build_system
from vsform.config.load import load_scenario, scenario_from_dict
from vsform.core.safety import (
    Arena,
    Barrier,
    Circle,
    Motion,
    all_pairs,
    barrier_of,
    circle_distance,
    convex_polygon,
    is_convex,
    pair_constraints,
    pair_distance,
    point_drift,
    point_velocity,
    polygon_distance,
    projected_points,
    safety_distances,
    safety_metrics,
    wall_distance,
)
from vsform.errors import ScenarioError
from vsform.result import formation_index
from vsform.runtime.agent import RobotLaw
from vsform.sim.run import simulate
from vsform.sim.safety import SafetyFilter, safety_setup, safety_summary, solve_filter_qp
from vsform.sim.timeline import Commands, Sensed
from vsform.views.safety import safety_figure

ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]
H = 0.05
LIMITS = {"max_speed": 1.5, "max_turn_rate": 4.0, "projection": 0.1}
POINT_SPEED = math.hypot(1.5, 0.1 * 4.0)
TOL = 2 * POINT_SPEED * H  # the sampled-data tolerance of the module docstring


def swap(n: int, safety: dict | None = None, jitter: float = 0.02, duration: float = 40.0, radius: float = 2.0,
         **extra: object):
    """n robots on a circle, each to take the antipodal place of a slowly turning virtual structure."""
    robots = []
    for k in range(n):
        phi = 2 * np.pi * k / n + np.pi / 2 + jitter * k
        robots.append({"pose": [radius * np.cos(phi), radius * np.sin(phi), phi + np.pi],
                       "place": [-radius * np.cos(phi), -radius * np.sin(phi)],
                       "gains": {"c_x": 1.5, "c_y": 6.0, "c_theta": 2.0}})
    d = {"name": f"swap-{n}", "duration": duration, "output_step": H, "sample_period": H,
         "reference": {"v": 0.3, "omega": 0.1}, "robots": robots, **extra}
    if safety is not None:
        d["safety"] = safety
    return scenario_from_dict(d, "swap")


def least_distance(result) -> float:
    return float(safety_distances(result.pose, ())[0].min())


# ------------------------------------------------------------------------------------------ the maths
def _fd(f, x: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    """Central differences of f: R^2 -> R^k at x (k,) -> (k, 2)."""
    cols = [(f(x + eps * e) - f(x - eps * e)) / (2 * eps) for e in np.eye(2)]
    return np.stack(cols, axis=-1)


@pytest.mark.parametrize("shape", ["pair", "circle", "polygon_edge", "polygon_vertex", "polygon_inside", "wall"])
def test_barrier_gradients_and_hessians_are_exact(shape: str) -> None:
    """dh/dp and d2h/dp2 of h = s|s| - m^2 against central differences, for every kind of distance."""
    square = convex_polygon(np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 1.5], [0.0, 1.5]]))
    other = np.array([0.3, -0.7])
    dist = {
        "pair": lambda p: pair_distance(np.stack([p, other]), np.array([[0, 1]])),
        "circle": lambda p: circle_distance(p[None], Circle(np.array([1.0, 2.0]), 0.4)),
        "polygon_edge": lambda p: polygon_distance(p[None], square),
        "polygon_vertex": lambda p: polygon_distance(p[None], square),
        "polygon_inside": lambda p: polygon_distance(p[None], square),
        "wall": lambda p: wall_distance(p[None], Arena(-3.0, 4.0, -2.0, 5.0)),
    }[shape]
    x = {"pair": np.array([1.7, 0.9]), "circle": np.array([2.1, 2.9]), "polygon_edge": np.array([1.1, 2.3]),
         "polygon_vertex": np.array([2.6, 2.2]), "polygon_inside": np.array([1.6, 0.6]),
         "wall": np.array([0.7, -0.4])}[shape]
    margin = 0.35

    def h(p):
        return barrier_of(dist(p), margin).h

    bv = barrier_of(dist(x), margin)
    np.testing.assert_allclose(bv.grad, _fd(h, x), rtol=1e-6, atol=1e-7)
    hess_fd = np.stack([_fd(lambda p, r=r: barrier_of(dist(p), margin).grad[r], x) for r in range(bv.h.size)])
    np.testing.assert_allclose(bv.hess, hess_fd, rtol=1e-5, atol=1e-6)


def test_projected_point_velocity_and_acceleration_follow_the_unicycle() -> None:
    """dp/dt = J (v, omega) along (10) and d2p/dt2 = J (a, alpha) + drift along (29), by differences."""
    th, v, w, a, al, l_ = 0.7, 1.3, -0.8, 0.4, 1.1, 0.23

    def point(t: float) -> np.ndarray:
        vt, wt = v + a * t, w + al * t
        theta = th + w * t + 0.5 * al * t * t
        return projected_points(np.array([[0.0, 0.0, theta]]), l_)[0], vt, wt, theta

    eps = 1e-4
    (pm, *_), (p0, *_), (pp, *_) = point(-eps), point(0.0), point(eps)
    # the position part of p does not depend on (x, y) motion here; add it: x' = v cos(theta)
    vel = point_velocity(np.array([th]), np.array([v]), np.array([w]), l_)[0]
    np.testing.assert_allclose(vel - v * np.array([np.cos(th), np.sin(th)]), (pp - pm) / (2 * eps), atol=1e-7)
    theta_dd = al
    acc_rot = (pp - 2 * p0 + pm) / eps ** 2  # the projection's own part: l (-sin, cos) theta'' - l (cos, sin) theta'^2
    want = l_ * (theta_dd * np.array([-np.sin(th), np.cos(th)]) - w ** 2 * np.array([np.cos(th), np.sin(th)]))
    np.testing.assert_allclose(acc_rot, want, atol=1e-5)
    drift = point_drift(np.array([th]), np.array([v]), np.array([w]), l_)[0]
    full = drift + Motion.of(np.array([[0, 0, th, v, w]]), l_, True).jac[0] @ np.array([a, al])
    want_full = want + a * np.array([np.cos(th), np.sin(th)]) + v * w * np.array([-np.sin(th), np.cos(th)])
    np.testing.assert_allclose(full, want_full, atol=1e-12)


def test_convexity_check() -> None:
    assert is_convex(np.array([[0, 0], [1, 0], [1, 1], [0, 1]]))
    assert is_convex(np.array([[0, 0], [0, 1], [1, 1], [1, 0]]))  # clockwise is fine too
    assert not is_convex(np.array([[0, 0], [1, 1], [1, 0], [0, 1]]))  # crossing
    assert not is_convex(np.array([[0, 0], [2, 0], [1, 0.2], [2, 2], [0, 2]]))  # a dent
    assert not is_convex(np.array([[0, 0], [1, 0], [2, 0], [1, 1]]))  # three on a line


def test_qp_returns_the_nominal_command_untouched_when_safe_and_the_fallback_when_infeasible() -> None:
    u = np.array([0.3, -0.2])
    w = np.array([1.0, 0.01])
    a = np.array([[1.0, 0.0]])
    out = solve_filter_qp(u, w, a, np.array([0.1]), -np.ones(2), np.ones(2), "daqp", 1e6)
    assert out.u is u and not out.active
    out = solve_filter_qp(u, w, a, np.array([0.5]), -np.ones(2), np.ones(2), "daqp", 1e6)
    np.testing.assert_allclose(out.u, [0.5, -0.2], atol=1e-10)
    assert out.active and not out.failed
    # v >= 2 with |v| <= 1: infeasible; the slack programme answers, and says by how much
    out = solve_filter_qp(u, w, a, np.array([2.0]), -np.ones(2), np.ones(2), "daqp", 1e6)
    assert out.failed and out.slack == pytest.approx(1.0, abs=1e-4) and abs(out.u[0]) <= 1 + 1e-12


@pytest.mark.parametrize("solver", ["daqp", "quadprog", "clarabel"])
def test_solvers_agree(solver: str) -> None:
    """The programme of one crowded instant, by each solver (qpsolvers), to their tolerances."""
    pytest.importorskip(solver)
    rng = np.random.default_rng(3)
    n = 5
    state = np.column_stack([rng.uniform(-1, 1, (n, 2)), rng.uniform(-np.pi, np.pi, n)])
    b = Barrier(distance=0.6, projection=0.1, gain=2.0)
    cons = pair_constraints(Motion.of(state, 0.1, False), b, all_pairs(n), "joint")
    u_nom = rng.normal(size=2 * n)
    ref = solve_filter_qp(u_nom, np.tile(b.weights, n), cons.dense(np.arange(n), 2 * n), cons.b,
                          np.full(2 * n, -np.inf), np.full(2 * n, np.inf), "daqp", 1e6)
    got = solve_filter_qp(u_nom, np.tile(b.weights, n), cons.dense(np.arange(n), 2 * n), cons.b,
                          np.full(2 * n, -np.inf), np.full(2 * n, np.inf), solver, 1e6)
    assert ref.active and not ref.failed and not got.failed
    np.testing.assert_allclose(got.u, ref.u, atol=1e-5)


# ---------------------------------------------------------------------------------------- the runs
@pytest.mark.parametrize("n", [2, 4, 8])
def test_antipodal_swap_collides_without_the_filter_and_not_with_it(n: int) -> None:
    d = 0.9
    free = simulate(swap(n))
    safe = simulate(swap(n, {"distance": d, **LIMITS}))
    assert least_distance(free) < d  # they collide
    assert least_distance(safe) >= d - TOL
    rep = safe.info["safety"]
    assert rep["active_share"] > 0 and rep["slack_instants"] == 0
    # every robot reaches its place, or the filter says it holds it back (a deadlock is not silent)
    err = np.linalg.norm(safe.error[-1, :, :2], axis=1)
    free_err = np.linalg.norm(free.error[-1, :, :2], axis=1)
    stalled = {s["robot"] for s in rep["stalls"]} | set(rep["held_robots"])
    for i in range(n):
        assert err[i] < max(0.5, 3 * free_err[i]) or (i + 1) in stalled, (i, err, rep)
    # the speed limits of the filtered command (10) hold exactly
    assert np.abs(safe.velocity[..., 0]).max() <= LIMITS["max_speed"] * (1 + 1e-9)
    assert np.abs(safe.velocity[..., 1]).max() <= LIMITS["max_turn_rate"] * (1 + 1e-9)


def test_a_symmetric_head_on_swap_deadlocks_and_says_so() -> None:
    """Two robots exactly head-on: the barrier's gradient is along the line, so the programme only slows
    them; they stop face to face. The report names them (held, and stalled)."""
    sc = swap(2, {"distance": 0.6, **LIMITS}, jitter=0.0, duration=15.0, reference={"v": 0.3, "omega": 0.0})
    r = simulate(sc)
    rep = r.info["safety"]
    assert least_distance(r) >= 0.6 - TOL
    assert rep["held_robots"] == [1, 2] and rep["stalled_robots"]
    assert np.linalg.norm(r.error[-1, :, :2], axis=1).min() > 1.0  # not at their places


def test_decentralised_swap_with_the_dynamic_law_keeps_its_distance() -> None:
    """The dynamic law (36): the second-order barriers on the accelerations keep the distance, and the
    speed barrier the speed (to the sampled-data tolerance)."""
    gains = {"c_vx": 6.0, "c_vv": 8.0, "c_omega": 8.0}
    sc = swap(4, {"distance": 0.6, "mode": "decentralized", "velocity_gain": 4.0, **LIMITS}, duration=20.0,
              law="dynamic", defaults={"gains": {"c_x": 1.5, "c_y": 6.0, "c_theta": 2.0, **gains}})
    free = simulate(swap(4, duration=20.0, law="dynamic",
                         defaults={"gains": {"c_x": 1.5, "c_y": 6.0, "c_theta": 2.0, **gains}}))
    r = simulate(sc)
    assert least_distance(free) < 0.6
    assert least_distance(r) >= 0.6 - TOL
    assert np.abs(r.velocity[..., 0]).max() <= LIMITS["max_speed"] + TOL


def test_far_from_everything_the_filter_changes_nothing_bit_for_bit() -> None:
    """A formation whose robots stay far apart, no obstacle near: the same run with and without the filter
    (it returns the law's commands themselves), sampled and continuous (at the control period)."""
    robots = [{"pose": [x + 0.2, y - 0.1, 0.1], "place": [x, y]} for x, y in ((-1.5, -1.0), (1.5, -1.0), (0.0, 1.6))]
    base = {"name": "far", "duration": 8.0, "output_step": H, "sample_period": H, "robots": robots,
            "reference": {"v": 0.8, "omega": "0.2*sin(0.5*t)"}, "graph": {"topology": "path"},
            "defaults": {"gains": {"c_x": 1.3, "c_y": 4.0, "c_theta": 1.7}}}
    plain = simulate(scenario_from_dict(base, "t"))
    assert least_distance(plain) > 2.0
    safe = simulate(scenario_from_dict({**base, "safety": {"distance": 0.3, **LIMITS},
                                        "obstacles": [{"centre": [50.0, 50.0], "radius": 1.0}]}, "t"))
    for name in ("pose", "velocity", "error"):
        np.testing.assert_array_equal(getattr(safe, name), getattr(plain, name), err_msg=name)
    assert safe.info["safety"]["active_instants"] == 0 and safe.info["safety"]["instants"] == 161
    cont = {k: v for k, v in base.items() if k != "sample_period"}
    ct = simulate(scenario_from_dict({**cont, "safety": {"distance": 0.3, "control_period": H}}, "t"))
    np.testing.assert_allclose(ct.pose, plain.pose, rtol=0, atol=1e-12)
    assert ct.scenario["sample_period"] == H and ct.scenario["safety"]["control_period"] is None


@pytest.mark.parametrize("name", ["kinematic-connected", "dynamic-connected"])
def test_section_4_with_a_safety_distance(name: str) -> None:
    """The paper's Section-4 start (robots crossing the triangle at up to hundreds of m/s) with a safety
    distance of 4 m (a fifth of the side), speed limits of 40 m/s and 10 rad/s and the filter at 100 Hz:
    no violation, and I(t) after the transient (t >= 25 s) within a factor 3 of the unfiltered run
    (measured: below it, both laws). With the default gain (2/s) the filter slows the approach far more
    and I(t) stays an order of magnitude larger for tens of seconds (docs/safety.md)."""
    sc = load_scenario(ROOT / "scenarios" / f"{name}.yaml", ["duration=45", "perturbations=[]"])
    data = sc.to_dict()
    free = simulate(scenario_from_dict({**data, "sample_period": 0.01}, "t"))
    safe = simulate(scenario_from_dict({**data, "safety": {
        "distance": 4.0, "gain": 50.0, "velocity_gain": 20.0, "control_period": 0.01, "max_speed": 40.0,
        "max_turn_rate": 10.0}}, "t"))
    assert least_distance(safe) >= 4.0 - 2 * math.hypot(40.0, 0.4 * 10.0) * 0.01
    m = safety_summary(safe)
    assert m is not None and m["violations"] == 0
    after = safe.t >= 25.0
    assert formation_index(safe)[after].max() <= 3 * max(formation_index(free)[after].max(), 1e-3)


def test_a_formation_passing_an_obstacle_keeps_its_clearance() -> None:
    """A triangle on a circle whose path runs over a disc: without the filter a robot crosses it; with it,
    every centre keeps the clearance (to the sampled tolerance), and the formation re-forms beyond."""
    robots = [{"pose": [-4.0 + px, py, 0.0], "place": [px, py]} for px, py in ((-0.8, -0.6), (-0.8, 0.6), (0.6, 0.0))]
    d = {"name": "obstacle", "duration": 25.0, "output_step": H, "sample_period": H,
         "reference": {"v": 0.6, "omega": 0.15, "start": [-4, 0, 0]}, "robots": robots,
         "defaults": {"gains": {"c_x": 1.2, "c_y": 8.0, "c_theta": 2.5}}, "graph": {"topology": "complete"},
         "obstacles": [{"centre": [-1.91, 0.95], "radius": 0.4}]}
    free = simulate(scenario_from_dict(d, "t"))
    safe = simulate(scenario_from_dict({**d, "safety": {"distance": 0.4, **LIMITS}}, "t"))
    mf, ms = safety_summary(free), safety_summary(safe)
    assert mf is not None and ms is not None
    assert mf["min_obstacle_distance_m"] < 0.0  # a robot drove through the obstacle
    assert ms["min_obstacle_distance_m"] >= 0.2 - TOL  # the clearance, distance / 2
    assert ms["min_robot_distance_m"] >= 0.4 - TOL and ms["violations"] == 0
    assert formation_index(safe)[-1] < 0.05


def test_decentralised_equals_centralised_with_split_constraints_and_full_sensing() -> None:
    """Every robot senses every other and takes half of each pair's constraint: the robots' programmes are
    the centralised programme with the split constraints, separated. Same commands at every instant of a
    crowded swap, to the solver's tolerance."""
    sc = swap(5, {"distance": 0.6, **LIMITS})
    system = build_system(sc)
    setup = safety_setup(sc, system)
    assert setup is not None
    t = H * np.arange(200)
    central = SafetyFilter(setup, 5, t, share="split")
    decentral = SafetyFilter(type(setup)(**{**setup.__dict__, "mode": "decentralized"}), 5, t)
    rng = np.random.default_rng(11)
    compared = 0
    for k in range(200):
        pose = np.column_stack([rng.uniform(-2.0, 2.0, (5, 2)), rng.uniform(-np.pi, np.pi, 5)])
        if safety_distances(pose[None], ())[0].min() < 0.85:
            continue  # start from a safe configuration
        sensed = Sensed(k, float(t[k]), pose, np.ones(5, bool), np.full(5, t[k]))
        nominal = Commands.none(5).issue(rng.normal(scale=3.0, size=(5, 2)))
        a, b = central(sensed, nominal), decentral(sensed, nominal)
        np.testing.assert_allclose(a.body, b.body, atol=1e-7)
        compared += int(central.active[k].any())
    assert compared >= 10  # the filter acted at many of them


def test_a_runtime_agent_filters_its_command_as_the_simulator_does() -> None:
    """RobotLaw.command (each agent of vsform launch) with its neighbours' poses: the simulator's
    decentralised filter of that robot (the law's command first, the filter, then the wheels)."""
    sc = swap(3, {"distance": 0.6, "mode": "decentralized", **LIMITS}, graph={"topology": "complete"})
    law = RobotLaw(sc, 0)
    pose = np.array([[0.0, 0.0, 0.0], [0.75, 0.05, np.pi], [-2.0, 1.0, 0.3]])
    err, _ = law.error(3, pose[0])
    use = np.zeros(law.senders.size, dtype=bool)
    cmd = law.command(3, pose[0], err, None, use, np.zeros((law.senders.size, 3)), None,
                      [pose[j] for j in law.senders], np.zeros(law.senders.size), 0.0)
    bare = RobotLaw(sc, 0)
    bare.safety = None  # the law's own command, unfiltered
    free = bare.command(3, pose[0], err, None, use, np.zeros((law.senders.size, 3)), None)
    setup = safety_setup(sc, build_system(sc))
    assert setup is not None
    filt = SafetyFilter(setup, 3, H * np.arange(10))
    sensed = Sensed(3, 3 * H, pose, np.ones(3, bool), np.full(3, 3 * H))
    nominal = Commands.none(3).issue(np.array([free.body, [0.0, 0.0], [0.0, 0.0]]))
    want = filt(sensed, nominal).body[0]
    assert free.body != cmd.body  # robot 2 is right ahead: the filter acts
    np.testing.assert_allclose(cmd.body, want, atol=1e-12)


def test_decentralised_over_a_lossy_delayed_network_inflates_its_margin() -> None:
    """With network delay and loss the robots use the latest poses they received, the margin grown by the
    point speed bound times their age: still no violation (to the tolerance of one hold plus the age)."""
    net = {"delay": 0.1, "loss": 0.2, "timeout": 0.5}
    sc = swap(4, {"distance": 0.6, "mode": "decentralized", **LIMITS}, network=net, duration=20.0,
              graph={"topology": "ring"})
    r = simulate(sc)
    assert least_distance(r) >= 0.6 - TOL
    assert r.info["safety"]["mean_sensed"] > 0 and r.info["network"]["messages_lost"] > 0


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), n=st.integers(3, 5))
def test_no_violation_from_random_placements_and_obstacles(seed: int, n: int) -> None:
    """Random feasible starts (robots at least distance + 2 l + margin apart, clear of a random disc
    obstacle and inside the arena): the filter keeps every distance, to the tolerance, whenever it never
    needed its slack."""
    rng = np.random.default_rng(seed)
    d, box = 0.5, 3.0
    obstacle = np.array([rng.uniform(-1, 1), rng.uniform(-1, 1)])
    pos: list[np.ndarray] = []
    while len(pos) < n:
        p = rng.uniform(-box + 0.6, box - 0.6, 2)
        if np.linalg.norm(p - obstacle) > 0.4 + 0.5 and all(np.linalg.norm(p - q) > d + 0.4 for q in pos):
            pos.append(p)
    robots = [{"pose": [float(p[0]), float(p[1]), float(rng.uniform(-np.pi, np.pi))],
               "place": [float(-p[0]), float(-p[1])]} for p in pos]
    sc = scenario_from_dict({
        "name": "random", "duration": 8.0, "output_step": H, "sample_period": H, "seed": seed,
        "reference": {"v": 0.3, "omega": 0.15}, "robots": robots,
        "defaults": {"gains": {"c_x": 1.5, "c_y": 6.0, "c_theta": 2.0}},
        "safety": {"distance": d, **LIMITS}, "obstacles": [{"centre": obstacle.tolist(), "radius": 0.4}],
        "arena": {"x": [-box - 2, box + 6], "y": [-box - 2, box + 6]}}, "random")
    r = simulate(sc)
    if r.info["safety"]["slack_instants"]:
        return  # infeasible at some instant: the fallback said so; nothing is claimed
    m = safety_metrics(r.t, r.pose, (Circle(obstacle, 0.4),), Arena(-box - 2, box + 6, -box - 2, box + 6),
                       d - TOL, d / 2 - TOL)
    assert m.violations == 0, m


# -------------------------------------------------------------------------------- schema and outputs
@pytest.mark.parametrize(("extra", "message"), [
    ({"safety": {"distance": 0}}, "safety.distance: expected a number > 0"),
    ({"safety": {"distance": 0.5, "sensing_radius": 2.0}}, "only with mode: decentralized"),
    ({"safety": {"distance": 0.5, "gain": 30.0}, "sample_period": 0.05}, "gain x control period must be below 1"),
    ({"safety": {"distance": 0.5, "control_period": 0.01}, "sample_period": 0.05}, "safety.control_period: only"),
    ({"safety": {"distance": 0.5}, "sample_period": 0.05, "network": {"delay": 0.05}},
     "safety.max_speed: required with network"),
    ({"obstacles": [{"vertices": [[0, 0], [1, 1], [1, 0], [0, 1]]}]}, "convex polygon"),
    ({"obstacles": [{"centre": [0, 0], "radius": -1}]}, "obstacles[1].radius"),
    ({"arena": {"x": [2, 1], "y": [0, 1]}}, "arena"),
    ({"safety": {"distance": 0.5, "mode": "sometimes"}}, "safety.mode"),
])
def test_bad_safety_keys_get_clear_errors(extra: dict, message: str) -> None:
    with pytest.raises(ScenarioError, match=None) as exc:
        scenario_from_dict(triangle_dict(**extra), "bad.yaml")
    assert message in str(exc.value) and "bad.yaml" in str(exc.value)


def test_example_file_loads_and_runs(tmp_path) -> None:
    sc = load_scenario(ROOT / "examples" / "scenarios" / "safety.yaml")
    assert sc.safety is not None and sc.obstacles and sc.arena is not None
    r = simulate(sc)
    m = safety_summary(r)
    assert m is not None and m["violations"] == 0
    out = safety_figure(r, tmp_path / "safety.png")
    assert out.stat().st_size > 10_000


def test_summary_is_none_without_safety_keys() -> None:
    r = simulate(scenario_from_dict(triangle_dict(duration=1.0), "t"))
    assert safety_summary(r) is None and "safety" not in r.info
