import math
import tracemalloc

import numpy as np
import pytest
import scipy.sparse as sps
from conftest import triangle, triangle_dict
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.ndimage import maximum_filter1d

import vsform
from vsform import paper
from vsform.build import build_system
from vsform.config.load import scenario_from_dict
from vsform.core.closed_loop import System
from vsform.core.conditions import (
    DECAY_NAME,
    Condition,
    _connected,
    _desired_numbers,
    check_system,
    eigenvalue_bounds,
    excitation_level,
    exp_text,
    gershgorin_bounds,
    log_product,
    persistence_of_excitation,
    slow_position_rate,
    smallest_eigenvalue,
)
from vsform.core.formation import Formation, Shape
from vsform.core.graph import Graph
from vsform.core.law import DynamicGains, GainMatrices, TrackingGains
from vsform.core.metrics import decay_rate
from vsform.core.reference import UnicycleReference
from vsform.sim.check import check
from vsform.timebase import output_grid

PE = "col(omega_di) persistently exciting (Def. 2.2)"


def test_paper_cases_satisfy_theorems():
    for case in paper.CASES:
        rep = check(paper.scenario(case))
        assert rep.ok, rep.text()
        assert rep.theorem == ("3.2" if case.startswith("dynamic") else "3.1")
    conn = {c.name: c for c in check(paper.scenario("kinematic-disconnected")).conditions}["graph connected"]
    assert not conn.holds and conn.informational


def test_negative_gain_and_straight_line_violate():
    d = triangle_dict("kinematic", duration=10.0)
    d["robots"][1]["gains"]["c_x"] = -0.5
    d["reference"] = {"type": "path", "x": "2*t", "y": "0.5*t"}
    rep = check(scenario_from_dict(d, "t"))
    assert not rep.ok
    names = {c.name for c in rep.violated}
    assert "c^x_i > 0" in names
    assert "col(omega_di) persistently exciting (Def. 2.2)" in names
    assert "robot 2" in next(c for c in rep.violated if c.name == "c^x_i > 0").detail


def test_remark_4_negative_cy_above_minus_one():
    d = triangle_dict("kinematic", duration=10.0)
    d["robots"][0]["gains"]["c_y"] = -0.5
    rep = check(scenario_from_dict(d, "t"))
    assert rep.ok
    d["robots"][0]["gains"]["c_y"] = -1.5
    assert not check(scenario_from_dict(d, "t")).ok


def test_pe_and_speed_numbers_reported():
    rep = check(triangle("kinematic", duration=20.0))
    vd = next(c for c in rep.conditions if c.name.startswith("v_di"))
    assert 0 < vd.values["min"] < vd.values["max"]
    pe = next(c for c in rep.conditions if c.name.startswith("col(omega_di)"))
    assert pe.values["mu"] > 0 and pe.values["T"] > 0
    assert rep.to_dict()["ok"] is True


def test_baseline_and_network_are_flagged_as_outside_the_theorems():
    d = triangle_dict("kinematic", duration=10.0)
    d["leader_follower"] = {"leader": 1, "k_l": 1.0, "k_psi": 1.0, "offset": 1.0}
    rep = check(scenario_from_dict(d, "t"))
    notes = {c.name: c for c in rep.conditions if c.informational}
    assert "law actually run" in notes and "leader-follower" in notes["law actually run"].detail


def test_omega_d_vanishing_over_the_last_part_is_not_pe():
    """omega_d = 0.3 up to 70 s and 0 on (70, 100]: every window of Def. 2.2, the last ones included, must
    hold an excited sample, so no (T, mu > 0) exists; the windows wholly inside the run alone would pass
    it with T >= 30 s (the gap) and mu = 0.3^3."""
    t = np.linspace(0.0, 100.0, 1001)
    omega = np.where(t < 70.0, 0.3, 0.0)[:, None] * np.ones((1, 3))
    _, mu = persistence_of_excitation(t, omega)
    assert mu == 0.0
    T_in, mu_in = persistence_of_excitation(t, omega, to_end=False)
    assert T_in >= 30.0 and mu_in == pytest.approx(0.027)
    # the same through check(): a turn rate ramping down to zero at t = 70 s on a 100 s run
    d = {"name": "ramp", "duration": 100.0, "output_step": 0.1, "law": "kinematic",
         "reference": {"type": "unicycle", "v": 1.0, "omega": "0.15*(abs(70 - t) + 70 - t)/70", "start": [0, 0, 0]},
         "robots": [{"pose": [0.1, -0.1, 0.0], "place": [0, 0], "gains": {"c_x": 1, "c_y": 1, "c_theta": 1}}],
         "graph": {"edges": []}}
    names = {c.name for c in check(scenario_from_dict(d, "t")).violated}
    assert names == {"col(omega_di) persistently exciting (Def. 2.2)"}
    d["duration"] = 60.0
    assert check(scenario_from_dict(d, "t")).ok


def test_pe_windows_against_brute_force(rng):
    t = np.linspace(0.0, 20.0, 401)
    omega = np.abs(rng.normal(size=(t.size, 2))) * (1.2 + np.sin(t))[:, None]
    prod = np.prod(np.abs(omega), axis=1)
    for to_end in (True, False):
        T, mu = persistence_of_excitation(t, omega, to_end=to_end)
        w = int(round(T / 0.05))
        starts = range(t.size) if to_end else range(t.size - w)
        assert mu == pytest.approx(min(prod[k : k + w + 1].max() for k in starts), rel=1e-13)
    assert persistence_of_excitation(t, omega)[1] <= prod[-1] * (1 + 1e-13)


def test_bounds_rows_match_closed_forms():
    """One robot: omega_d = omega_vc = 0.35 sin(0.7 t) + 0.1; a place p(t) = (2 + 0.5 sin t, 0)."""
    d = triangle_dict("kinematic", duration=20.0)
    d["robots"] = [{**d["robots"][0], "place": ["2 + 0.5*sin(t)", 0]}]
    d["graph"] = {"edges": []}
    d["output_step"] = 0.001
    by = {c.name: c for c in check(scenario_from_dict(d, "t")).conditions}
    p = by["p_i(t) and dp_i/dt bounded"]
    assert p.holds
    assert p.values["max_place"] == pytest.approx(2.5, abs=1e-6)
    assert p.values["max_place_rate"] == pytest.approx(0.5, abs=1e-6)
    d["robots"][0]["place"] = [0, 0]
    by = {c.name: c for c in check(scenario_from_dict(d, "t")).conditions}
    w = by["omega_di(t) bounded and Lipschitz (Def. 2.2)"]
    assert w.holds
    assert w.values["max_omega"] == pytest.approx(0.45, abs=1e-6)
    assert w.values["lipschitz"] == pytest.approx(0.35 * 0.7, abs=1e-6)
    for kind in ("x", "y", "theta"):
        assert "by construction" in by[f"C^{kind} symmetric"].detail


def test_a_centre_that_stands_still_is_a_violated_condition_not_a_crash():
    d = triangle_dict("kinematic", duration=10.0)
    d["reference"] = {"type": "path", "x": 0, "y": 0}
    rep = check(scenario_from_dict(d, "still"))
    assert not rep.ok and len(rep.conditions) == 1
    (c,) = rep.conditions
    assert c.name == "v_di(t) nonzero and bounded" and not c.holds and "stops at t = 0 s" in c.detail


# ----------------------------------------------------------------------------------------------------
# Issue 18: the check at swarm scale (no underflow, N-independent verdicts, sparse eigenvalues, blocks)
# ----------------------------------------------------------------------------------------------------


class _Places(Shape):
    """Constant places from one (N, 2) array (a Shape without 2N expressions, for N = 10^5)."""

    def __init__(self, xy: np.ndarray) -> None:
        self.funcs = []
        self.n_robots = len(xy)
        self.is_constant = True
        self._const = np.zeros((4, self.n_robots, 2))
        self._const[0] = xy

    def __call__(self, t: np.ndarray) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        return np.broadcast_to(self._const[:, None], (4, t.size, self.n_robots, 2))


class _BareFormation(Formation):
    """A Formation without the heading table that Formation.__init__ starts (the check does not use it)."""

    def __init__(self, reference: UnicycleReference, shape: Shape) -> None:
        self.reference, self.shape, self.n_robots, self.min_speed = reference, shape, shape.n_robots, 1e-9


def _ring(n: int, *, place=(0.7, -0.4), omega="0.2*sin(t) + 0.05", c=(1.5, 3.0, 2.0), ct=(1.0, 2.0, 0.5),
          c_x: np.ndarray | None = None) -> System:
    """N robots on a ring graph, all at the same place behind one unicycle VC: every robot sees the same
    omega_d(t). Built from arrays, as build_system would build it from a scenario."""
    k = np.arange(n)
    edges = np.sort(np.stack([k, (k + 1) % n], axis=1), axis=1) if n >= 3 else np.zeros((0, 2), np.int64)
    graph = Graph(n, edges, *(np.full(len(edges), g) for g in ct))
    gains = TrackingGains(np.full(n, c[0]) if c_x is None else c_x, np.full(n, c[1]), np.full(n, c[2]))
    formation = _BareFormation(UnicycleReference(1.0, omega, (0.0, 0.0, 0.0)), _Places(np.tile(place, (n, 1))))
    return System(formation=formation, graph=graph, gains=gains, dynamic_gains=DynamicGains(*(np.ones(n),) * 3),
                  matrices=GainMatrices.build(gains, graph), law="kinematic", mass=np.ones(n), inertia=np.ones(n),
                  initial_state=np.zeros((n, 3)), jumps=(), names=tuple(f"r{i}" for i in range(n)))


def _by_name(rep) -> dict:
    return {c.name: c for c in rep.conditions}


def test_ring_system_matches_the_scenario_path():
    """The array-built ring is what a scenario of 3 robots at one place gives through vsform.check."""
    d = {"name": "same", "duration": 20.0, "output_step": 0.1, "law": "kinematic",
         "reference": {"type": "unicycle", "v": 1.0, "omega": "0.2*sin(t) + 0.05", "start": [0, 0, 0]},
         "defaults": {"gains": {"c_x": 1.5, "c_y": 3.0, "c_theta": 2.0}},
         "robots": [{"pose": [0.1 * i, 0.0, 0.0], "place": [0.7, -0.4]} for i in range(3)],
         "graph": {"topology": "ring", "coupling": {"ct_x": 1.0, "ct_y": 2.0, "ct_theta": 0.5}}}
    want = check(scenario_from_dict(d, "t")).to_dict()
    got = check_system(_ring(3), output_grid(20.0, 0.1)).to_dict()
    assert [(c["name"], c["holds"], c["values"]) for c in got["conditions"]] == \
        [(c["name"], c["holds"], c["values"]) for c in want["conditions"]]


def test_pe_verdict_does_not_depend_on_n():
    """Issue 18: N = 10^3 robots that all see omega_d = 0.2 sin t + 0.05 got mu = 0 (prod underflowed) and a
    false VIOLATED. Now the verdict and the geometric mean are those of N = 3, for N up to 10^5, in memory
    that does not grow with N n_t."""
    t = output_grid(20.0, 0.1)
    ref = _by_name(check_system(_ring(3), t))[PE]
    for n in (3, 1000, 100_000):
        system = _ring(n)
        tracemalloc.start()
        rep = check_system(system, t)
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        assert rep.ok, rep.text()
        pe = _by_name(rep)[PE]
        assert pe.values["geometric_mean"] == pytest.approx(ref.values["geometric_mean"], rel=1e-12)
        assert pe.values["log_mu"] == pytest.approx(n * math.log(ref.values["geometric_mean"]), rel=1e-12)
        assert pe.values["T"] == ref.values["T"] and pe.values["n_robots"] == n
        assert "Def. 2.2 read as prod_i |omega_di(s)| >= mu" in pe.detail and "N-th root" in pe.detail
        if n == 100_000:
            assert pe.values["mu"] == 0.0  # the float: 0.2^(10^5) is below the smallest double
            assert "mu = " + exp_text(pe.values["log_mu"]) in pe.detail and "e-" in exp_text(pe.values["log_mu"])
            assert peak < 64 * 2**20, f"{peak / 2**20:.0f} MiB traced"  # one (n_t, N) float64 is 153 MiB
        for name in ("C^x positive definite", "I + C^y positive definite", "C^theta positive definite"):
            assert _by_name(rep)[name].values["exact"]  # equal gains: the certified bound is the eigenvalue
        assert _by_name(rep)["C^x positive definite"].values["min_eigenvalue"] == 1.5


def test_straight_line_is_not_pe_for_any_n():
    t = output_grid(10.0, 0.1)
    for n in (3, 100_000):
        pe = _by_name(check_system(_ring(n, omega=0.0), t))[PE]
        assert not pe.holds and pe.values["log_mu"] == -math.inf and pe.values["geometric_mean"] == 0.0
        assert "straight-line" in pe.detail


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(n_t=st.integers(3, 60), n=st.integers(1, 6), seed=st.integers(0, 2**32 - 1),
       zeros=st.floats(0.0, 0.5), to_end=st.booleans())
def test_log_space_equals_the_direct_product(n_t, n, seed, zeros, to_end):
    """Where prod_i |omega_di| does not underflow, the log-space estimate is the pre-issue-18 direct one:
    the same T, and mu to rounding."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 10.0, n_t)
    omega = rng.uniform(-2.0, 2.0, (n_t, n)) * (rng.uniform(size=(n_t, n)) >= zeros)
    T, mu = persistence_of_excitation(t, omega, to_end=to_end)
    T_old, mu_old, ladder = _direct_pe(t, omega, to_end)
    if T_old != T and not (math.isnan(T) and math.isnan(T_old)):
        # only a tie with the 90 % threshold, to rounding, may pick another rung
        top = max(m for _, m in ladder)
        assert any(abs(m - 0.9 * top) <= 1e-12 * top for _, m in ladder)
        return
    assert mu == pytest.approx(mu_old, rel=1e-12, abs=0.0)
    T2, log_mu = excitation_level(t, log_product(omega), to_end=to_end)
    assert (T2, math.exp(log_mu)) == (T, mu)


def _direct_pe(t, omega, to_end):
    """The estimate as it was before issue 18, on the product itself (reference for the test above)."""
    prod = np.prod(np.abs(omega), axis=1)
    dt = float(np.median(np.diff(t)))
    span = t[-1] - t[0]
    ladder = []
    for T in np.geomspace(max(dt, span / 1000), max(dt, span / 2), 24):
        w = max(1, int(round(T / dt)))
        if w >= prod.size:
            break
        fwd = maximum_filter1d(prod, size=w + 1, origin=-((w + 1) // 2), mode="constant", cval=0.0)
        ladder.append((float(T), float((fwd if to_end else fwd[: prod.size - w]).min())))
    if not ladder:
        return float("nan"), 0.0, ladder
    top = max(m for _, m in ladder)
    return (*next((T, m) for T, m in ladder if m >= 0.9 * top), ladder)


@st.composite
def _weighted_graphs(draw, negative: bool):
    n = draw(st.integers(1, 10))
    pairs = [(i, j) for i in range(n) for j in range(i + 1, n)]
    edges = draw(st.lists(st.sampled_from(pairs), unique=True, max_size=len(pairs))) if pairs else []
    lo = -1.5 if negative else 0.0
    w = draw(st.lists(st.floats(lo, 3.0), min_size=len(edges), max_size=len(edges)))
    c = draw(st.lists(st.floats(-2.0, 3.0), min_size=n, max_size=n))
    return Graph.from_edges(n, edges, w, w, w), np.array(c)


@settings(max_examples=150, deadline=None)
@given(gc=st.one_of(_weighted_graphs(False), _weighted_graphs(True)))
def test_eigenvalue_bounds_bracket_lambda_min(gc):
    """min c_i <= lambda_min(diag(c) + L) for nonnegative weights (L is PSD), Gershgorin's bound with
    negative ones, and the upper bound above it; the sparse solve gives lambda_min."""
    graph, c = gc
    C = graph.gain_matrix(c, "x")
    lam = float(np.linalg.eigvalsh(C.toarray()).min())  # the test's reference only: N <= 10
    tol = 1e-9 * (1.0 + np.abs(C.toarray()).max())
    b = eigenvalue_bounds(c, graph.edges, graph.ct_x)
    assert b.lower <= lam + tol and lam <= b.upper + tol
    if b.nonnegative_weights:
        assert b.lower == c.min()
    g = gershgorin_bounds(C)
    assert g.lower <= lam + tol and lam <= g.upper + tol
    assert smallest_eigenvalue(C, b) == pytest.approx(lam, abs=tol)


def test_definiteness_at_scale_from_the_certified_bound():
    """Unequal gains, N = 10^5: by default the certified bound (no eigensolve) decides; on request, and
    for small N, the exact value, inside the bounds."""
    n = 100_000
    c_x = 1.0 + 0.5 * (np.arange(n) % 7) / 6.0
    t = output_grid(2.0, 0.5)
    cx = _by_name(check_system(_ring(n, c_x=c_x), t))["C^x positive definite"]
    assert cx.holds and not cx.values["exact"] and cx.values["min_eigenvalue"] is None
    assert cx.values["lower_bound"] == 1.0 and "certified" in cx.detail
    small = _by_name(check_system(_ring(300, c_x=c_x[:300]), t))["C^x positive definite"]
    dense = float(np.linalg.eigvalsh(_ring(300, c_x=c_x[:300]).matrices.C_x.toarray()).min())
    assert small.values["exact"] and small.values["min_eigenvalue"] == pytest.approx(dense, rel=1e-12)
    assert small.values["lower_bound"] <= small.values["min_eigenvalue"] <= small.values["upper_bound"]
    asked = _by_name(check_system(_ring(300, c_x=c_x[:300]), t, exact_eigenvalues=False))["C^x positive definite"]
    assert asked.values["min_eigenvalue"] is None and asked.holds


def test_bounds_that_leave_the_sign_open_are_resolved_exactly():
    """c^x = (-0.1, 5) with a coupling of 10: C^x = [[9.9, -10], [-10, 15]] is positive definite although
    one gain is negative; min c_i = -0.1 < 0 < upper bound, so the check solves for lambda_min."""
    g = Graph.from_edges(2, [(0, 1)], 10.0, 1.0, 1.0)
    b = eigenvalue_bounds(np.array([-0.1, 5.0]), g.edges, g.ct_x)
    assert b.lower < 0 < b.upper
    C = g.gain_matrix(np.array([-0.1, 5.0]), "x")
    assert smallest_eigenvalue(C, b) == pytest.approx(12.45 - math.sqrt(2.55**2 + 100.0), rel=1e-12)
    assert smallest_eigenvalue(C, b) > 0


def test_blocks_do_not_change_the_numbers():
    """The desired motion reduced in blocks of 7 robot-samples gives what one block and what
    Formation.desired give (time-varying place: the general path)."""
    d = triangle_dict("dynamic", duration=12.0)
    d["robots"][0]["place"] = ["-1.5 + 0.3*sin(0.4*t)", "-0.8"]
    system = build_system(scenario_from_dict(d, "t"))
    t = output_grid(12.0, 0.05)
    calls = []
    a = _desired_numbers(system.formation, t, block=7, progress=lambda k, n: calls.append((k, n)))
    b = _desired_numbers(system.formation, t)
    want = system.formation.desired(t)
    assert calls[-1] == (t.size, t.size) and len(calls) == math.ceil(t.size / 2)  # 7 // 3 robots: 2 samples
    for x in (a, b):
        assert x.v_min == want.v.min() and x.v_max == want.v.max()
        assert x.v_argmin == tuple(int(q) for q in np.unravel_index(np.argmin(want.v), want.v.shape))
        assert x.max_omega == np.abs(want.omega).max() and x.max_domega == np.abs(want.domega).max()
        assert x.max_place == np.linalg.norm(want.place, axis=-1).max()
        np.testing.assert_allclose(x.log_prod, log_product(want.omega), rtol=1e-14)


@settings(max_examples=60, deadline=None)
@given(gc=_weighted_graphs(False))
def test_connectivity_matches_the_graph(gc):
    graph, _ = gc
    assert _connected(graph) == graph.is_connected()


def test_exp_text_formats_what_a_float_cannot_hold():
    for x in (1.805e-77, 0.002093, 4.789e-29, 123.456, 1e-300):
        assert exp_text(math.log(x)) == f"{x:.4g}"
    assert exp_text(-100_000 * math.log(10.0)) == "1e-100000"
    assert exp_text(math.log(9.99996) - 5000 * math.log(10.0)) == "1e-4999"
    assert exp_text(math.log(3.2) - 76543 * math.log(10.0)) == "3.2e-76543"
    assert exp_text(-math.inf) == "0"


# ----------------------------------------------------------------------------------------------------
# Issue 12: what to expect, the slowest error decay rate (an estimate)
# ----------------------------------------------------------------------------------------------------


def _tail_rate(t: np.ndarray, signal: np.ndarray, hi: float = 0.1, lo: float = 1e-5) -> float:
    """The exponential rate of ``signal``'s envelope while it falls from ``hi`` to ``lo`` times its peak
    (above the integrator's floor), by vsform.core.metrics.decay_rate."""
    k = int(np.argmax(signal))
    env = np.maximum.accumulate(signal[k:][::-1])[::-1]
    te = t[k:]
    start = te[np.nonzero(env <= hi * signal[k])[0][0]]
    below = np.nonzero(env < lo * signal[k])[0]
    end = te[below[0]] if below.size else te[-1]
    return decay_rate(te, env, (start, end))


def _decay(rep) -> Condition:
    return _by_name(rep)[DECAY_NAME]


def test_heading_rate_is_lambda_min_of_c_theta_and_a_run_decays_at_it():
    """theta_e' = -C^theta theta_e exactly under (16): the estimate's heading rate is lambda_min(C^theta) (the
    unequal gains and couplings of the test triangle: not one of the gains), and a simulated run's heading
    errors, from headings that excite every mode, decay at that rate."""
    d = triangle_dict("kinematic", duration=30.0)
    d["robots"][0]["pose"][2], d["robots"][2]["pose"][2] = 2.0, -1.4
    d["robots"][0]["gains"]["c_theta"] = 0.8  # (0.9 makes 0.9 an eigenvalue of C^theta, by chance)
    sc = scenario_from_dict(d, "t")
    rep = check(sc)
    c = _decay(rep)
    lam = _by_name(rep)["C^theta positive definite"].values["min_eigenvalue"]
    C = build_system(sc).matrices.C_theta.toarray()
    assert lam == pytest.approx(float(np.linalg.eigvalsh(C).min()), rel=1e-12)
    assert c.informational and c.holds and c.values["heading_rate"] == lam == c.values["heading_rate_upper"]
    assert min(abs(lam - g) for g in (0.8, 1.3, 0.7)) > 0.05
    r = vsform.simulate(sc)
    t = np.asarray(r.t)
    theta = np.linalg.norm(np.asarray(r.error)[..., 2], axis=1)
    assert _tail_rate(t, theta, 1e-2, 1e-8) == pytest.approx(lam, rel=0.01)


def test_dynamic_heading_rate_includes_c_omega():
    """Theorem 3.2: Omega_e' = -C^omega Omega_e drives Theta_e' = -C^theta Theta_e - Omega_e (41), so the
    heading errors decay at min(lambda_min(C^theta), min c^omega_i); with c^omega below lambda_min(C^theta)
    a run shows c^omega. The text says what c^vx, c^vv, c^omega add."""
    d = triangle_dict("dynamic", duration=40.0)
    for r, w in zip(d["robots"], (0.45, 0.6, 0.5), strict=True):
        r["gains"]["c_omega"] = w
    sc = scenario_from_dict(d, "t")
    rep = check(sc)
    c = _decay(rep)
    assert c.values["heading_rate"] == 0.45
    assert _by_name(rep)["C^theta positive definite"].values["min_eigenvalue"] > 0.45
    assert "c^vx, c^vv add the damping" in c.detail and "c^omega adds the heading mode" in c.detail
    r = vsform.simulate(sc)
    theta = np.linalg.norm(np.asarray(r.error)[..., 2], axis=1)
    assert _tail_rate(np.asarray(r.t), theta, 1e-2, 1e-6) == pytest.approx(0.45, rel=0.02)


def test_estimate_is_finite_positive_and_informational_when_the_conditions_hold():
    for case in paper.CASES:
        rep = check(paper.scenario(case))
        c = _decay(rep)
        v = c.values
        assert rep.ok and c.informational and c.holds, c.detail
        assert 0 < v["rate"] <= v["heading_rate"] and v["rate"] <= v["position_rate"] <= v["liouville_limit"]
        assert v["rate"] == v["rate_upper"] and math.isfinite(v["rate"])
        assert v["time_to_5_percent"] == pytest.approx(math.log(20.0) / v["rate"])
        assert v["time_to_1_percent"] == pytest.approx(math.log(100.0) / v["rate"])
        assert v["index_rate"] == 2 * v["rate"] and v["method"] == "correlation"
        assert "an estimate, not a bound" in c.detail and f"{v['time_to_1_percent']:.3g} s" in c.detail
        assert rep.to_dict()["conditions"][[x.name for x in rep.conditions].index(DECAY_NAME)]["informational"]


def test_position_estimate_on_the_paper_triangle():
    """Figure 7's run: the position errors' tail decays at the estimate within 15 % (0.0175 estimated,
    0.0187 measured on the first 200 s); the dynamic law's extra damping c^vx/c^vv slows it (0.0148)."""
    rates = {}
    for case in ("kinematic-connected", "dynamic-connected"):
        sc = paper.scenario(case)
        est = _decay(check(sc)).values["rate"]
        r = vsform.simulate(sc)
        t = np.asarray(r.t)
        e = np.asarray(r.error)[t < 199.0]
        pos = np.sqrt((e[..., 0] ** 2 + e[..., 1] ** 2).sum(axis=1))
        measured = _tail_rate(t[t < 199.0], pos, 0.1, 1e-3)
        assert est == pytest.approx(measured, rel=0.15), case
        rates[case] = est
    assert rates["dynamic-connected"] < rates["kinematic-connected"]


def test_slow_position_rate_against_the_scalar_closed_form():
    """One robot, constant omega_d = w: (22) is x' = -a x + w b y, y' = -w x, whose slow root is
    (a - sqrt(a^2 - 4 b w^2)) / 2 -> b w^2 / a as w -> 0; the slow model gives b w^2 / a."""
    a, b, w = 4.0, 3.0, 0.2
    K, B = sps.csr_matrix([[a]]), sps.csr_matrix([[b]])
    lam, hi, method = slow_position_rate(K, B, np.array([w * w]), np.array([[w * w]]), b, True)
    root = (a - math.sqrt(a * a - 4 * b * w * w)) / 2
    assert lam == hi == pytest.approx(b * w * w / a, rel=1e-12) and method == "correlation"
    assert lam == pytest.approx(root, rel=0.02)


def test_in_phase_rate_is_bracketed_and_equals_the_correlation_one_for_one_omega():
    """Robots that all see the same omega_d(t): G = r r^T, so the full correlation and the in-phase pencil
    agree; the O(N + E) bracket contains the value."""
    rng = np.random.default_rng(3)
    for n in (2, 5, 9):
        pairs = [(i, i + 1) for i in range(n - 1)] + [(0, n - 1)] * (n > 2)
        g = Graph.from_edges(n, pairs, rng.uniform(0.2, 2.0, len(pairs)), rng.uniform(0.2, 2.0, len(pairs)), 1.0)
        cx, cy = rng.uniform(0.5, 3.0, n), rng.uniform(0.5, 3.0, n)
        K, B = g.gain_matrix(cx, "x"), sps.identity(n) + g.gain_matrix(cy, "y")
        r = rng.uniform(0.1, 0.5, n)
        b_lower = eigenvalue_bounds(1.0 + cy, g.edges, g.ct_y).lower
        full = slow_position_rate(K, B, r * r, np.outer(r, r), b_lower, True)[0]
        phase = slow_position_rate(K, B, r * r, None, b_lower, True)
        lo, hi, method = slow_position_rate(K, B, r * r, None, b_lower, False)
        assert phase[0] == pytest.approx(full, rel=1e-10) and phase[2] == "in phase"
        assert method == "in phase, bounds" and 0 < lo <= full * (1 + 1e-12) and full <= hi * (1 + 1e-12)


def test_estimate_at_scale_is_a_bracket():
    """N = 10^5 (the default: no exact eigenvalues): the heading rate is exact (equal gains: the certified
    bound is the eigenvalue), the position rate a bracket of the in-phase slow model; no dense N x N."""
    n = 100_000
    t = output_grid(10.0, 0.1)
    c = _decay(check_system(_ring(n), t))
    v = c.values
    assert c.holds and v["method"] == "in phase, bounds" and v["heading_rate"] == 2.0
    assert 0 < v["position_rate"] <= v["position_rate_upper"] < math.inf and "bracketed" in c.detail
    small = _decay(check_system(_ring(300), t)).values  # the same omega for every robot: N-independent
    assert small["method"] == "correlation"
    assert v["position_rate"] <= small["position_rate"] * (1 + 1e-9) <= v["position_rate_upper"] * (1 + 1e-9)


def test_no_estimate_where_a_condition_is_violated():
    d = triangle_dict("kinematic", duration=10.0)
    d["robots"][1]["gains"]["c_theta"] = -3.0
    rep = check(scenario_from_dict(d, "t"))
    c = _decay(rep)
    assert not rep.ok and c.informational and not c.holds and c.values["rate"] is None
    assert c not in rep.violated and "not estimated" in c.detail and "heading errors grow" in c.detail
    d = triangle_dict("kinematic", duration=10.0)
    d["reference"] = {"type": "path", "x": "2*t", "y": "0.5*t"}  # straight line: not PE, no decay implied
    c = _decay(check(scenario_from_dict(d, "t")))
    assert not c.holds and "persistently exciting" in c.detail
