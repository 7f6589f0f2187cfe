"""The laws (16) and (36) checked against the closed loops (17) and (37)-(38), and against each other."""

import numpy as np
import pytest
from conftest import triangle
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from vsform.build import build_system
from vsform.core.law import coupled_sum_local, coupled_sums, formation_law, kinematic_inputs
from vsform.core.tracking import tracking_error_rate


def random_state(system, rng, t):
    d = system.formation.desired(np.array([t]))
    n = system.n_robots
    pose = np.stack([d.x[0] + rng.normal(0, 1.5, n), d.y[0] + rng.normal(0, 1.5, n),
                     d.theta[0] + rng.normal(0, 1.0, n)], axis=-1)
    if system.law == "dynamic":
        pose = np.concatenate([pose, rng.normal(1.0, 0.5, (n, 2))], axis=1)
    return pose[None]


def test_law_16_gives_closed_loop_17(rng):
    system = build_system(triangle("kinematic"))
    C = system.matrices
    Cx, Cy, Ct = C.C_x.toarray(), C.C_y.toarray(), C.C_theta.toarray()
    eye = np.eye(system.n_robots)
    for t in (0.3, 2.7, 11.1):
        ev = system.evaluate(np.array([t]), random_state(system, rng, t))
        d = ev.desired
        Xe, Ye, Th = ev.error[0].T
        wd, vd = d.omega[0], d.v[0]
        Wd, Vd = np.diag(wd), np.diag(vd)
        dX = -Cx @ Xe + Wd @ (eye + Cy) @ Ye + np.diag(Ye) @ Ct @ Th + Vd @ (np.cos(Th) - 1)
        dY = -Wd @ Xe - np.diag(Xe) @ Ct @ Th + Vd @ np.sin(Th)
        dT = -Ct @ Th
        np.testing.assert_allclose(ev.error_rate[0], np.stack([dX, dY, dT], axis=-1), atol=1e-11)


def test_law_16_term_by_term(rng):
    """(16) written out with explicit neighbour sums equals the matrix form."""
    system = build_system(triangle("kinematic"))
    g = system.graph
    ev = system.evaluate(np.array([1.9]), random_state(system, rng, 1.9))
    e = ev.error[0]
    d = ev.desired
    for i in range(system.n_robots):
        sx = system.gains.c_x[i] * e[i, 0]
        sy = system.gains.c_y[i] * e[i, 1]
        st_ = system.gains.c_theta[i] * e[i, 2]
        for k, (a, b) in enumerate(g.edges.tolist()):
            if i in (a, b):
                j = b if a == i else a
                sx += g.ct_x[k] * (e[i, 0] - e[j, 0])
                sy += g.ct_y[k] * (e[i, 1] - e[j, 1])
                st_ += g.ct_theta[k] * (e[i, 2] - e[j, 2])
        v = d.v[0, i] + sx - d.omega[0, i] * sy
        w = d.omega[0, i] + st_
        assert np.isclose(ev.v[0, i], v, atol=1e-12)
        assert np.isclose(ev.omega[0, i], w, atol=1e-12)


@settings(max_examples=25, deadline=None)
@given(st.integers(min_value=2, max_value=9), st.integers(0, 2**31 - 1))
def test_local_sums_equal_matrix_sums(n, seed):
    from vsform.core.graph import Graph
    from vsform.core.law import GainMatrices, TrackingGains

    r = np.random.default_rng(seed)
    edges = [(i, j) for i in range(n) for j in range(i + 1, n) if r.random() < 0.5]
    g = Graph.from_edges(n, edges, r.uniform(0.1, 5, len(edges)), r.uniform(0.1, 5, len(edges)),
                         r.uniform(0.1, 5, len(edges)))
    gains = TrackingGains(r.uniform(0.1, 3, n), r.uniform(0.1, 3, n), r.uniform(0.1, 3, n))
    C = GainMatrices.build(gains, g)
    e = r.normal(size=(n, 3))
    full = coupled_sums(C, e)
    for i in range(n):
        js, cts = [], []
        for k, (a, b) in enumerate(g.edges.tolist()):
            if i in (a, b):
                js.append(b if a == i else a)
                cts.append([g.ct_x[k], g.ct_y[k], g.ct_theta[k]])
        c = np.array([gains.c_x[i], gains.c_y[i], gains.c_theta[i]])
        local = coupled_sum_local(c, np.array(cts).reshape(-1, 3), e[i], e[js].reshape(-1, 3))
        np.testing.assert_allclose(local, full[i], atol=1e-12)
    assert np.allclose(C.C_x.toarray(), C.C_x.toarray().T)


def _flow(system, z0, t0, t1):
    shape = (1, system.n_robots, system.state_size)
    sol = solve_ivp(lambda t, z: system.evaluate(np.array([t]), z.reshape(shape)).derivative.ravel(),
                    (t0, t1), z0.ravel(), method="DOP853", rtol=1e-13, atol=1e-13)
    return sol.y[:, -1].reshape(shape)


def _fd4(system, z, t, quantity, h=1e-3):
    """Fourth-order central difference of ``quantity(evaluation)`` along the closed-loop flow."""
    vals = {}
    for k in (-2, -1, 1, 2):
        zk = _flow(system, z, t, t + k * h)
        vals[k] = quantity(system.evaluate(np.array([t + k * h]), zk))
    return (-vals[2] + 8 * vals[1] - 8 * vals[-1] + vals[-2]) / (12 * h)


def test_dynamic_nominal_rates_by_finite_differences_along_the_flow(rng):
    """dv_bar/dt and domega_bar/dt of (36) (chain rule through (33), neighbours' rates included)."""
    system = build_system(triangle("dynamic"))
    for t in (0.8, 4.2):
        z = random_state(system, rng, t)
        ev = system.evaluate(np.array([t]), z)
        fd_v = _fd4(system, z, t, lambda e: e.v_bar)
        fd_w = _fd4(system, z, t, lambda e: e.omega_bar)
        m, J = system.mass, system.inertia
        # F = m (dv_bar + c_vx xe - c_vv ve)  =>  dv_bar = F/m - c_vx xe + c_vv ve
        g = system.dynamic_gains
        dv_bar = ev.force / m - g.c_vx * ev.error[..., 0] + g.c_vv * (ev.v - ev.v_bar)
        dw_bar = ev.torque / J + g.c_omega * (ev.omega - ev.omega_bar)
        np.testing.assert_allclose(dv_bar, fd_v, rtol=1e-7, atol=1e-8)
        np.testing.assert_allclose(dw_bar, fd_w, rtol=1e-7, atol=1e-8)


def test_dynamic_closed_loop_37_38(rng):
    """With (36), dve/dt = c_vx xe - c_vv ve and domegae/dt = -c_omega omegae (Eqs. (37)-(38))."""
    system = build_system(triangle("dynamic", defaults={"mass": 2.7, "inertia": 0.35}))
    t = 1.3
    z = random_state(system, rng, t)
    ev = system.evaluate(np.array([t]), z)
    g = system.dynamic_gains
    fd_ve = _fd4(system, z, t, lambda e: e.v - e.v_bar)
    fd_we = _fd4(system, z, t, lambda e: e.omega - e.omega_bar)
    np.testing.assert_allclose(fd_ve, g.c_vx * ev.error[..., 0] - g.c_vv * (ev.v - ev.v_bar), rtol=1e-7, atol=1e-8)
    np.testing.assert_allclose(fd_we, -g.c_omega * (ev.omega - ev.omega_bar), rtol=1e-7, atol=1e-8)


def test_kinematic_inputs_plain_feedforward():
    """(16) uses v_d, not v_d cos(thetae): with zero position error v = v_d whatever thetae is."""
    sums = np.array([[0.0, 0.0, 0.8]])
    v, w = kinematic_inputs(np.array([2.0]), np.array([0.3]), sums)
    assert v[0] == 2.0
    assert w[0] == 0.3 + 0.8


def test_formation_law_is_36_from_local_sums(rng):
    """formation_law composed from per-robot sums (as an agent does) gives the simulator's F and tau, and
    the dynamic law refuses to run without what (36) needs."""
    system = build_system(triangle("dynamic", defaults={"mass": 2.7, "inertia": 0.35}))
    t = 0.7
    z = random_state(system, rng, t)
    ev = system.evaluate(np.array([t]), z)
    d, g = ev.desired, system.graph
    c = np.stack([system.gains.c_x, system.gains.c_y, system.gains.c_theta], axis=-1)
    ct = np.stack([g.ct_x, g.ct_y, g.ct_theta], axis=-1)
    sums, rsums = np.empty((1, 3, 3)), np.empty((1, 3, 3))
    for i in range(3):
        nb = [(j if a == i else a, k) for k, (a, j) in enumerate(g.edges) if i in (a, j)]
        js, ks = [j for j, _ in nb], [k for _, k in nb]
        sums[0, i] = coupled_sum_local(c[i], ct[ks], ev.error[0, i], ev.error[0, js])
        rsums[0, i] = coupled_sum_local(c[i], ct[ks], ev.error_rate[0, i], ev.error_rate[0, js])
    v_bar, w_bar, force, torque = formation_law(
        d.v, d.omega, sums, dv_d=d.dv, domega_d=d.domega, rate_sums=rsums, xe=ev.error[..., 0], v=z[..., 3],
        omega=z[..., 4], gains=system.dynamic_gains, mass=system.mass, inertia=system.inertia)
    np.testing.assert_allclose(v_bar, ev.v_bar, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(w_bar, ev.omega_bar, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(force, ev.force, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(torque, ev.torque, rtol=1e-12, atol=1e-12)
    assert formation_law(d.v, d.omega, sums)[2:] == (None, None)
    with pytest.raises(ValueError, match="needs xe, v"):
        formation_law(d.v, d.omega, sums, dv_d=d.dv, domega_d=d.domega, rate_sums=rsums, omega=z[..., 4],
                      gains=system.dynamic_gains, mass=system.mass, inertia=system.inertia)


def test_error_rate_15_matches_flow(rng):
    system = build_system(triangle("kinematic"))
    t = 2.2
    z = random_state(system, rng, t)
    ev = system.evaluate(np.array([t]), z)
    fd = _fd4(system, z, t, lambda e: e.error)
    np.testing.assert_allclose(ev.error_rate, fd, rtol=1e-7, atol=1e-8)
    rate = tracking_error_rate(ev.error, ev.v, ev.omega, ev.desired.v, ev.desired.omega)
    np.testing.assert_array_equal(rate, ev.error_rate)
