import numpy as np
import pytest
from conftest import triangle, triangle_dict

from vsform import paper
from vsform.config.load import scenario_from_dict
from vsform.core.conditions import persistence_of_excitation
from vsform.sim.check import check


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
        assert mu == min(prod[k : k + w + 1].max() for k in starts)
    assert persistence_of_excitation(t, omega)[1] <= prod[-1]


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
