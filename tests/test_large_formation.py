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


# --- vsform run at swarm scale (issue 18 item 4): the engine, one index, bounded outputs, sampled figures ----------


def test_the_rule_sends_a_large_generated_formation_to_the_fixed_step_engine():
    from vsform.sim.run import ENGINE_FROM, engine_route, engine_step

    assert engine_step(scenario_from_dict(ring(ENGINE_FROM - 1), "x")) is None  # solve_ivp, as before
    assert engine_step(scenario_from_dict(ring(ENGINE_FROM), "x")) == 0.01  # output_step 0.05: h = 0.01
    assert engine_step(scenario_from_dict({**ring(2000), "output_step": 0.015, "duration": 3.0}, "x")) == 0.0075
    assert engine_step(scenario_from_dict({**ring(2000), "output_step": 0.015}, "x")) == 0.005  # 20 s: 0.0075 no
    assert engine_step(scenario_from_dict({**ring(2000), "integrator": {"max_step": 0.005}}, "x")) == 0.005
    route = engine_route(scenario_from_dict(ring(2000), "x"))
    assert route is not None and "fixed-step engine" in route.describe() and "h = 0.01 s" in route.describe()
    with pytest.raises(ScenarioError, match=r"duration: a generated formation of 2000 robots .* duration = "
                                            r"20.005 s is not a multiple of it"):
        engine_step(scenario_from_dict({**ring(2000), "duration": 20.005, "integrator": {"max_step": 0.01}}, "x"))


def test_a_generated_file_is_a_scenario_not_a_sweep():
    from vsform.config.load import expect_kind, file_kind

    assert file_kind(ring(10)) == "scenario"
    with pytest.raises(ScenarioError, match="this is a scenario, not a sweep file"):
        expect_kind(ring(10), "big.yaml", "sweep")


def test_the_engine_keys_a_formation_by_its_shape_without_a_function_per_robot():
    from vsform.engine.ensemble import Ensemble, formation_key

    a, b = (build_system(scenario_from_dict(ring(3000), "x")) for _ in range(2))
    assert formation_key(a) == formation_key(b)
    assert "funcs" not in a.formation.shape.__dict__  # no TimeFunction built per robot
    ens = Ensemble.from_systems([a, b], 20.0, 0.05)
    assert len(ens.formations) == 1 and ens.formations[0].places is not None
    moved = build_system(scenario_from_dict(ring(3000, radius=2.5), "x"))
    assert formation_key(moved) != formation_key(a)


def test_a_result_is_saved_streamed_as_the_file_xarray_writes_and_its_csv_byte_for_byte(tmp_path):
    import xarray as xr

    from vsform.io import write_table
    from vsform.result import CHECKSUM_ATTR, content_checksum, load_result
    from vsform.sim.run import simulate

    for law in ("kinematic", "dynamic"):
        r = simulate(scenario_from_dict({**ring(7), "duration": 1.0, "output_step": 0.25, "law": law}, "x"))
        r.save(tmp_path / "mine.nc")
        ds = r.to_xarray()
        ds.attrs["vsform_format"] = 2
        ds.attrs[CHECKSUM_ATTR] = content_checksum(ds)
        ds.to_netcdf(tmp_path / "xr.nc", engine="scipy")
        with xr.open_dataset(tmp_path / "mine.nc", engine="scipy") as a, \
                xr.open_dataset(tmp_path / "xr.nc", engine="scipy") as b:
            assert a.identical(b)
            for name in b.variables:
                assert a[name].attrs == b[name].attrs and a[name].encoding["dtype"] == b[name].encoding["dtype"]
        back = load_result(tmp_path / "mine.nc")
        for name in ("t", "pose", "velocity", "desired", "desired_velocity", "error", "place", "force"):
            x, y = getattr(r, name), getattr(back, name)
            assert (x is None and y is None) or np.array_equal(x, y)
        cols, table = r.trajectory_table()
        write_table(tmp_path / "ref.csv", cols, table, int_columns={1})
        for rows in (1, 5, 7, 20, 65536):  # within a sample, whole samples, all at once
            r._write_trajectory(tmp_path / "t.csv", block_rows=rows)
            assert (tmp_path / "t.csv").read_bytes() == (tmp_path / "ref.csv").read_bytes(), rows


def test_saving_holds_no_copy_of_the_result(tmp_path):
    from vsform.result import Result

    n_t, n = 60, 20_000  # 144 MB of arrays
    rng = np.random.default_rng(1)
    pose = rng.standard_normal((n_t, n, 3))
    r = Result(t=np.arange(n_t) * 0.1, pose=pose, velocity=pose[..., :2].copy(), desired=pose.copy(),
               desired_velocity=pose[..., :2].copy(), error=pose.copy(), place=pose[..., :2].copy(), force=None,
               velocity_error=None, names=tuple(f"r{i + 1}" for i in range(n)), law="kinematic")
    arrays = sum(a.nbytes for a in (r.pose, r.velocity, r.desired, r.desired_velocity, r.error, r.place))
    tracemalloc.start()
    try:
        r.save(tmp_path / "big.nc")
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < arrays / 4, f"{peak / 2**20:.0f} MB traced saving {arrays / 2**20:.0f} MB"


def test_a_large_run_draws_a_seeded_sample_of_its_robots_with_the_perturbed_ones():
    from vsform.result import Result
    from vsform.views.plot import sample_of
    from vsform.views.style import FIGURE_ROBOTS, robot_sample

    assert robot_sample(FIGURE_ROBOTS) is None
    a = robot_sample(5000, keep=[4321])
    assert a is not None and a.size == FIGURE_ROBOTS and 4321 in a and np.array_equal(a, robot_sample(5000, [4321]))
    n = 1000
    z = np.zeros((3, n, 3))
    r = Result(t=np.arange(3.0), pose=z, velocity=z[..., :2], desired=z, desired_velocity=z[..., :2], error=z,
               place=z[..., :2], force=None, velocity_error=None, names=tuple(f"r{i + 1}" for i in range(n)),
               law="kinematic", scenario={"name": "s", "perturbations": [
                   {"time": 1.0, "robot": 777, "delta": [1, 0, 0]}, {"time": 2.0, "robot": "r900"}]})
    s = sample_of(r)
    assert s is not None and s.n_robots == FIGURE_ROBOTS and {"r777", "r900"} <= set(s.names)
    robots = [p["robot"] for p in s.scenario["perturbations"]]
    assert [s.names[k - 1] for k in robots] == ["r777", "r900"]


def test_vsform_run_of_2000_generated_robots_end_to_end(tmp_path, monkeypatch):
    """`vsform run` (in process) of a 2000-robot generated ring: the engine runs it, each index is computed once,
    summary.json has formation_index_edges and a bounded robot table, the figures say they show a sample, and
    result.nc is what vsform.simulate gives."""
    import json

    import yaml
    from PIL import Image
    from typer.testing import CliRunner

    import vsform.result as result_module
    from vsform.cli import app
    from vsform.config.load import load_scenario
    from vsform.result import load_result
    from vsform.sim.run import simulate

    path = tmp_path / "big.yaml"
    path.write_text(yaml.safe_dump({**ring(2000), "duration": 4.0, "output_step": 0.5}))
    calls = {"full": 0, "edges": 0}
    full, edges = result_module.formation_index_of, result_module.edge_formation_index_of

    def count_full(*a: Any, **k: Any) -> Any:
        calls["full"] += 1
        return full(*a, **k)

    def count_edges(*a: Any, **k: Any) -> Any:
        calls["edges"] += 1
        return edges(*a, **k)

    monkeypatch.setattr(result_module, "formation_index_of", count_full)
    monkeypatch.setattr(result_module, "edge_formation_index_of", count_edges)
    out = tmp_path / "run"
    res = CliRunner().invoke(app, ["run", str(path), "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert calls == {"full": 1, "edges": 1}  # summary, index.csv, the index figure and the console share them
    assert "run on the fixed-step engine" in res.output and "showing 200 of 2000 robots" in res.output
    assert "I_E (over the graph's 2000 edges) peak" in res.output

    summary = json.loads((out / "summary.json").read_text())
    edge, full43 = summary["formation_index_edges"], summary["formation_index"]
    assert edge["edges"] == 2000 and full43 is not None and 0 < edge["peak"] <= full43["peak"]
    index = np.loadtxt(out / "index.csv", delimiter=",", skiprows=1)
    assert (out / "index.csv").read_text().splitlines()[0] == "t,I,I_E"
    assert edge["final"] == index[-1, 2] and full43["final"] == index[-1, 1]
    assert len(summary["robots"]) == 100 and summary["robot_statistics"]["robots"] == 2000
    worst = [r["max_position_error_m"] for r in summary["robots"]]
    stats = summary["robot_statistics"]["max_position_error_m"]
    assert worst == sorted(worst, reverse=True) and worst[0] == stats["max"]
    assert summary["solver"]["driver"] == "vsform.engine" and summary["solver"]["step"] == 0.01
    assert {"check", "build", "engine", "record", "index", "write", "figures"} <= set(summary["timings_s"])

    for stem in ("paths", "errors", "inputs"):
        with Image.open(out / "figures" / f"{stem}.png") as im:
            assert "showing 200 of 2000 robots" in im.text["Description"], stem

    got = load_result(out / "result.nc")
    want = simulate(load_scenario(path))
    for name in ("t", "pose", "velocity", "desired", "desired_velocity", "error", "place"):
        assert np.array_equal(getattr(got, name), getattr(want, name)), name
    assert got.names == want.names and got.info["solver"]["driver"] == "vsform.engine"


def test_a_run_on_the_engine_is_sized_by_its_heading_table_not_a_jacobian():
    from vsform.sim.budget import TooLargeError, check_fits, estimate

    sc = scenario_from_dict({**ring(100_000), "integrator": {"method": "BDF"}}, "x")
    adaptive, engine = estimate(sc), estimate(sc, engine=True)
    assert adaptive.solver_bytes > 10**12  # BDF's dense Jacobian of 3e5 states
    assert engine.solver_bytes == 16 * 100_000 * (20.0 / 0.01 + 200)  # the table, held twice while it grows
    assert engine.total_bytes < adaptive.total_bytes
    with pytest.raises(TooLargeError, match="continuation table"):
        check_fits(sc, available=engine.total_bytes - 1, engine=True)
