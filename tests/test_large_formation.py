"""Large formations (issue 18 items 3-4): a generated formation in the scenario format, validated with clear
errors; a System built at swarm scale without one expression per robot nor a heading table per robot; the
fast constant-place path bit for bit the sympy path; the check's verdicts independent of N; a check of
10^5 robots within a memory bound (traced, not timed: benchmarks/bench_check.py times it)."""

from __future__ import annotations

import math
import tracemalloc
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from vsform.build import build_graph, build_system
from vsform.config.load import scenario_from_dict
from vsform.config.resolve import formation_places, graph_edge_arrays, graph_edge_gains
from vsform.config.scenario import constant_value
from vsform.core.conditions import check_system
from vsform.core.formation import Formation, Shape
from vsform.core.reference import PathReference, UnicycleReference
from vsform.errors import ScenarioError
from vsform.expr import TimeFunction, number_value
from vsform.sim.check import check
from vsform.timebase import output_grid

COUPLING = {"ct_x": 1.0, "ct_y": 2.0, "ct_theta": 0.5}


def ring(n: int, **formation: Any) -> dict[str, Any]:
    """A generated ring behind v = 1, omega = 0.2 sin t: places on a circle of radius 2 m (so v_di >= 0.6 m/s)."""
    f = {"robots": n, "layout": "circle", "radius": 2.0, "offset": [0.1, 0.1, 0.05]}
    if n >= 3:
        f["topology"] = "ring"
    f.update(formation)
    return {"name": f"ring-{n}", "duration": 20.0, "output_step": 0.05,
            "reference": {"v": 1.0, "omega": "0.2*sin(t)"},
            "defaults": {"gains": {"c_x": 1.5, "c_y": 3.0, "c_theta": 2.0}},
            "formation": f, "graph": {"coupling": COUPLING}}


def error_of(data: dict[str, Any]) -> str:
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(data, "big.yaml")
    return str(info.value)


# --- the schema ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("change", "message"), [
    ({"formation": {"robots": 0, "layout": "circle"}}, "big.yaml: formation.robots: expected a number > 0; got 0"),
    ({"formation": {"robots": 10, "layout": "cirle"}}, "formation.layout: expected one of 'circle', 'grid', "
     "'random'; got 'cirle' (did you mean 'circle'?)"),
    ({"formation": {"robots": 10}}, "big.yaml: formation.layout: required field missing"),
    ({"formation": {"robots": 10, "layout": "grid", "radius": 2}},
     "formation.radius: only for layout: circle; got layout: grid"),
    ({"formation": {"robots": 10, "layout": "circle", "rows": 2}}, "formation.rows: only for layout: grid"),
    ({"formation": {"robots": 10, "layout": "grid", "rows": 11}},
     "formation.rows: expected at most the number of robots (10); got 11"),
    ({"formation": {"robots": 7, "layout": "grid", "rows": 5}},
     "formation.rows: 7 robots in rows of 2 fill 4 rows, not 5; got 5"),
    ({"formation": {"robots": 10, "layout": "circle", "topology": "grid"}},
     "formation.topology: grid joins the neighbours of layout: grid; got layout: circle"),
    ({"formation": {"robots": 10, "layout": "random", "topology": "geometric"}},
     "formation.link_radius: required with topology: geometric, and only there"),
    ({"formation": {"robots": 10, "layout": "circle", "link_radius": 1.0}},
     "formation.link_radius: required with topology: geometric, and only there"),
    ({"formation": {"robots": 2, "layout": "circle", "topology": "ring"}},
     "formation.topology: a ring needs at least 3 robots; got formation.robots = 2"),
    ({"formation": {"robots": 10, "layout": "circle", "offset": [0.1, -1, 0]}},
     "formation.offset: expected standard deviations >= 0; got [0.1, -1.0, 0.0]"),
    ({"formation": {"robots": 10, "layout": "circle", "topology": "ring"}, "graph": {"topology": "path"}},
     "formation.topology: the graph is formation.topology or graph.topology, not both; got ring and path"),
    ({"formation": {"robots": 100_000, "layout": "circle"}, "graph": {"topology": "complete"}},
     "graph.topology: complete over 100000 robots has about 5e+09 edges; at most 2e+07"),
    ({"formation": {"robots": 100_000, "layout": "random"}, "graph": {"topology": "random_geometric"}},
     "(formation.topology: geometric joins neighbouring places)"),
    ({"formation": {"robots": 10, "layout": "circle"}, "sample_period": 0.1},
     "sample_period: not with a generated formation"),
    ({"formation": {"robots": 10, "layout": "circle"}, "defaults": {"profile": "epuck"}},
     "defaults.profile: not with a generated formation"),
    ({"formation": {"robots": 10, "layout": "circle"}, "perturbations": [{"time": 1, "robot": "r11"}]},
     "perturbations[1].robot: no robot named 'r11'; the generated robots are r1, ..., r10"),
    ({"formation": {"robots": 10, "layout": "circle"}, "perturbations": [{"time": 1, "robot": 12}]},
     "perturbations[1].robot: expected a robot number in 1..10; got 12"),
])
def test_a_generated_formation_is_validated_with_clear_errors(change, message):
    data = {**ring(10), **change}
    assert message in error_of(data)


def test_robots_listed_or_generated_not_both_nor_neither():
    both = {**ring(5), "robots": [{"pose": [0, 0, 0], "place": [0, 0]}]}
    assert "big.yaml: robots: give the robots or a generated formation, not both; got 1 robot(s) and formation: " \
           "(5 robots)" in error_of(both)
    neither = {k: v for k, v in ring(5).items() if k != "formation"}
    assert error_of(neither) == "big.yaml: robots: required field missing"
    assert error_of({**neither, "robots": []}) == "big.yaml: robots: expected at least 1 item(s); got 0"
    bad = error_of({**ring(5), "formation": {"robots": -1, "layout": "circle"}})
    assert bad == "big.yaml: formation.robots: expected a number > 0; got -1"  # one problem, not two


def test_generated_robots_are_named_and_referred_to_by_number_or_name():
    sc = scenario_from_dict({**ring(12), "perturbations": [{"time": 1, "robot": "r7"}, {"time": 2, "robot": 3},
                                                           {"time": 3, "robot": "12"}]}, "x")
    assert sc.n_robots == 12 and sc.robots == [] and sc.robot_names()[:2] == ["r1", "r2"]
    assert [sc.robot_index(p.robot, "p") for p in sc.perturbations] == [6, 2, 11]
    with pytest.raises(ScenarioError, match="no robot named 'r0'"):
        sc.robot_index("r0", "p")
    system = build_system(sc)
    assert system.names[-1] == "r12" and system.n_robots == 12
    again = scenario_from_dict(sc.to_dict(), "resolved")  # the resolved scenario reproduces the formation
    assert np.array_equal(build_system(again).initial_state, system.initial_state)


# --- layouts, graphs, poses -----------------------------------------------------------------------------------


def test_layouts_place_the_robots_as_documented():
    circle = formation_places(scenario_from_dict(ring(8, radius=None, spacing=0.5), "x"))
    radius = 8 * 0.5 / (2 * np.pi)
    assert np.allclose(np.hypot(*circle.T), radius) and np.allclose(circle[0], [radius, 0])
    assert np.all(np.diff(np.unwrap(np.arctan2(circle[:, 1], circle[:, 0]))) > 0)  # counter-clockwise
    grid = formation_places(scenario_from_dict(ring(7, layout="grid", radius=None, rows=3, spacing=2.0,
                                                    topology="grid"), "x"))
    assert grid[0].tolist() == [-2.0, -2.0] and grid[2].tolist() == [2.0, -2.0] and grid[6].tolist() == [-2.0, 2.0]
    a = formation_places(scenario_from_dict(ring(500, layout="random", radius=None, side=10.0), "x"))
    b = formation_places(scenario_from_dict(ring(500, layout="random", radius=None, side=10.0), "x"))
    c = formation_places(scenario_from_dict(ring(500, layout="random", radius=None, side=10.0, seed=1), "x"))
    assert np.array_equal(a, b) and not np.array_equal(a, c) and np.abs(a).max() <= 5.0


def test_generated_graphs_join_the_documented_neighbours():
    g = build_graph(scenario_from_dict(ring(7, layout="grid", radius=None, rows=3, topology="grid"), "x"))
    # 3 rows of 3, the last holding robot 7 alone: rows 0-1-2, 3-4-5, 6; columns 0-3-6, 1-4, 2-5
    want = {(0, 1), (1, 2), (3, 4), (4, 5), (0, 3), (3, 6), (1, 4), (2, 5)}
    assert {tuple(e) for e in g.edges.tolist()} == want
    sc = scenario_from_dict(ring(300, layout="random", radius=None, side=10.0, topology="geometric",
                                 link_radius=1.0), "x")
    p = formation_places(sc)
    e = build_graph(sc).edges
    d = np.hypot(*(p[:, None] - p[None]).transpose(2, 0, 1))
    iu = np.triu_indices(300, 1)
    assert {tuple(x) for x in e.tolist()} == {(int(i), int(j)) for i, j in zip(*iu, strict=True) if d[i, j] < 1.0}
    assert np.all(np.diff(e[:, 0] * 300 + e[:, 1]) > 0)  # sorted, unique


@pytest.mark.parametrize("extra", [
    [],
    [{"between": [1, 2], "ct_x": 7.0}],  # an edge of the topology, one gain overridden
    [{"between": ["r9", 2], "ct_y": 0.25}, {"between": [4, 1]}, {"between": [3, 4], "ct_theta": 0.0}],
])
def test_the_graph_arrays_are_the_edge_gains_of_the_dict(extra):
    for data in (ring(10), {**{k: v for k, v in ring(10).items() if k != "formation"},
                            "robots": [{"pose": [i, 0, 0], "place": [i, 0]} for i in range(10)],
                            "graph": {"topology": "ring", "coupling": COUPLING}}):
        data = {**data, "graph": {**data["graph"], "edges": extra}}
        sc = scenario_from_dict(data, "x")
        gains = graph_edge_gains(sc)
        keys = sorted(gains)
        edges, arr = graph_edge_arrays(sc)
        assert edges.tolist() == [list(k) for k in keys]
        assert np.array_equal(arr, np.array([gains[k] for k in keys]).reshape(-1, 3))


def test_generated_poses_are_the_desired_poses_at_zero_plus_a_seeded_offset():
    exact = build_system(scenario_from_dict(ring(40, offset=[0, 0, 0]), "x"))
    d = exact.formation.desired(np.zeros(1))
    want = np.stack([d.x[0], d.y[0], d.theta[0]], axis=1)
    assert np.array_equal(exact.initial_state, want)
    a = build_system(scenario_from_dict(ring(40), "x")).initial_state
    b = build_system(scenario_from_dict(ring(40, seed=0), "x")).initial_state  # formation.seed: the scenario's
    c = build_system(scenario_from_dict({**ring(40), "seed": 5}, "x")).initial_state
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    dev = (a - want) / np.array([0.1, 0.1, 0.05])
    assert 0.5 < dev.std() < 1.5 and np.abs(dev.mean()) < 0.5


def test_a_generated_formation_is_the_same_system_as_its_listed_robots():
    """The generated path and the per-robot path give the same numbers, bit for bit."""
    sc = scenario_from_dict({**ring(24), "law": "dynamic", "defaults": {"gains": {"c_x": 1.5, "c_y": 3.0,
                             "c_theta": 2.0, "c_vx": 3, "c_vv": 4, "c_omega": 5}, "mass": 1.7, "velocity": [0.5, 0]}},
                            "x")
    gen = build_system(sc)
    places = formation_places(sc)
    listed = {**{k: v for k, v in sc.to_dict().items() if k != "formation"},
              "robots": [{"pose": [float(v) for v in pose[:3]], "place": [float(x), float(y)]}
                         for pose, (x, y) in zip(gen.initial_state, places, strict=True)],
              "graph": {"topology": "ring", "coupling": COUPLING}}
    lst = build_system(scenario_from_dict(listed, "y"))
    for name in ("initial_state", "mass", "inertia"):
        assert np.array_equal(getattr(gen, name), getattr(lst, name)), name
    for name in ("edges", "ct_x", "ct_y", "ct_theta"):
        assert np.array_equal(getattr(gen.graph, name), getattr(lst.graph, name)), name
    t = np.linspace(0.0, 20.0, 81)
    a, b = gen.formation.desired(t), lst.formation.desired(t)
    for name in ("pos", "theta", "v", "omega", "dv", "domega", "place"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


# --- the fast constant-place path: bit for bit the sympy path ------------------------------------------------

numbers = st.one_of(
    st.floats(allow_nan=False, allow_infinity=False),
    st.integers(min_value=-(2**70), max_value=2**70),
    st.sampled_from([0.0, -0.0, 5e-324, -2.2250738585072014e-308, 1e-310, 1.7976931348623157e308, 0.1, -1]),
)


def _bits(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=float).view(np.uint64)


@settings(max_examples=300, deadline=None)
@given(numbers)
def test_a_number_has_the_value_sympy_gives_it(x):
    fast = number_value(x)
    assert fast is not None
    slow = TimeFunction(x)
    assert _bits(np.array([fast]))[0] == _bits(slow(0.0)[:1])[0]
    assert _bits(np.array([fast]))[0] == _bits(np.array([constant_value(x)]))[0]
    assert slow.derivatives[1:] == (0, 0, 0) and slow.is_constant


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(numbers, numbers), min_size=1, max_size=12),
       st.lists(st.floats(min_value=0.0, max_value=50.0), min_size=1, max_size=5))
def test_constant_places_are_the_numbers_of_their_expressions(pairs, times):
    """Shape's fast path (numbers stay numbers) against one TimeFunction per coordinate (the sympy path)."""
    t = np.array(times)
    fast = Shape(pairs)
    assert fast.is_constant
    slow = np.empty((4, t.size, len(pairs), 2))
    for i, (px, py) in enumerate(pairs):
        slow[:, :, i, 0] = TimeFunction(px, order=3)(t)
        slow[:, :, i, 1] = TimeFunction(py, order=3)(t)
    assert np.array_equal(_bits(fast(t)), _bits(slow))
    arr = Shape(np.array([[float(number_value(x)), float(number_value(y))] for x, y in pairs]))
    assert np.array_equal(_bits(arr(t)), _bits(slow))
    assert [(str(a.expr), str(b.expr)) for a, b in fast.funcs] == [
        (str(TimeFunction(x).expr), str(TimeFunction(y).expr)) for x, y in pairs]


def test_mixed_places_keep_their_expressions():
    pairs = [("1.5*cos(0.2*t)", 0.25), ("pi/3", "-1 - 0.1*t"), (-0.0, 2)]
    shape = Shape(pairs)
    t = np.linspace(0, 9, 10)
    want = np.stack([np.stack([TimeFunction(x)(t), TimeFunction(y)(t)], axis=-1) for x, y in pairs], axis=2)
    assert not shape.is_constant and np.array_equal(_bits(shape(t)), _bits(want))
    assert shape.key() == Shape(pairs).key() != Shape([*pairs[:2], (0.0, 2.5)]).key()
    with pytest.raises(ScenarioError, match=r"robots\[2\].place\[1\]: expected a finite number"):
        Shape(np.array([[0.0, 1.0], [np.inf, 0.0]]))


# --- the heading table: only where needed, and the same numbers ------------------------------------------------


@pytest.mark.parametrize("reference", [
    lambda: UnicycleReference(1.0, "0.2*sin(t)", (0.5, -1.0, 0.3)),  # closed-form heading: quadrature
    lambda: UnicycleReference("1 + 0.1*cos(t)", "0.3*tanh(t - 3)", (0.0, 0.0, 0.0)),  # tanh: integrated by the ODE
    lambda: PathReference("2*t", "sin(0.3*t)"),
])
def test_the_lazy_heading_table_gives_the_numbers_of_the_eager_one(reference):
    shape = [(1.0, 0.0), (0.0, 1.0), ("0.3*sin(t)", -1.0)]
    lazy = Formation(reference(), Shape(shape))
    assert lazy._heading is None  # nothing tabulated per robot until a heading is asked for
    eager = Formation(reference(), Shape(shape))
    eager.continuation_table(0.0)  # tabulated at once, as before issue 18
    t = output_grid(60.0, 0.05)
    a, b = lazy.desired(t), eager.desired(t)
    for name in ("pos", "theta", "v", "omega", "dv", "domega", "place"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    ga, ta = lazy.continuation_table(60.0)
    gb, tb = eager.continuation_table(60.0)
    assert np.array_equal(ga, gb) and np.array_equal(ta, tb)


def test_the_check_never_tabulates_the_headings():
    system = build_system(scenario_from_dict(ring(50), "x"))
    assert check_system(system, output_grid(20.0, 0.05)).ok
    assert system.formation._heading is None
    assert np.all(np.isfinite(system.formation.start_pose()))


# --- at swarm scale ------------------------------------------------------------------------------------------


def _verdicts(report: Any) -> list[tuple[str, bool]]:
    return [(c.name, c.holds) for c in report.conditions]


def test_check_verdicts_do_not_depend_on_n_and_a_1e5_check_fits_a_memory_bound():
    """The same ring at N = 3, 10^3, 10^5: the same verdicts; at 10^5, load + build + check trace far less
    than the eager heading table alone did (804 MB) and than 1 GB (traced by tracemalloc, not timed)."""
    want = _verdicts(check(scenario_from_dict(ring(3), "x")))
    assert want == _verdicts(check(scenario_from_dict(ring(1000), "x")))
    assert all(h for _, h in want)
    tracemalloc.start()
    try:
        sc = scenario_from_dict(ring(100_000), "x")
        report = check(sc)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert _verdicts(report) == want
    assert peak < 256 * 2**20, f"{peak / 2**20:.0f} MB traced"
    pe = next(c for c in report.conditions if "persistently" in c.name)
    assert math.isfinite(pe.values["log_mu"]) and pe.values["geometric_mean"] > 0.05
