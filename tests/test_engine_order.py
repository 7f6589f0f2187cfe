"""The robots' memory order (issue 15, item 2): renumbered inside the engine, never seen outside it.

Each robot's numbers are computed by the same operations in the same order in any numbering (its CSR
row keeps the user's order of neighbours, so the coupling sums add the same terms in the same order),
so every order must give the same bits as the user's own numbering: rings, random geometric and
complete graphs, both laws, the law per stage or held, both backends, threads, ensembles with
perturbations, time-varying places, and the robot named in an error.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from vsform.config.load import scenario_from_dict
from vsform.core.graph import Graph
from vsform.core.law import DynamicGains, TrackingGains
from vsform.core.reference import UnicycleReference
from vsform.engine import HAVE_NUMBA, EngineOptions, Ensemble, Jump, NpySink, fixed, large_formation, run, run_ensemble
from vsform.engine import order as memory_order
from vsform.errors import ScenarioError, SimulationError

needs_numba = pytest.mark.skipif(not HAVE_NUMBA, reason="the compiled path (extra [fast])")
BACKENDS = ["numpy", pytest.param("numba", marks=needs_numba)]
ORDERS = ("rcm", "hilbert")


def _run(ens: Ensemble, order: str, backend: str = "auto", hold: bool = False, threads: int | None = 1,
         step: float = 0.02) -> np.ndarray:
    opt = EngineOptions(step=step, order=order, backend=backend, law_evaluation="hold" if hold else "stage",  # type: ignore[arg-type]
                        threads=threads)
    return np.asarray(run_ensemble(ens, opt).state)


def _same(a: np.ndarray, b: np.ndarray) -> None:
    assert a.shape == b.shape
    assert np.array_equal(a.view(np.uint64), b.view(np.uint64)), "not bit for bit"


def _graph(n: int, edges: np.ndarray, rng: np.random.Generator) -> Graph:
    edges = np.sort(np.asarray(edges, dtype=np.int64).reshape(-1, 2), axis=1)
    m = len(edges)
    return Graph(n, edges, rng.uniform(0.5, 2.0, m), rng.uniform(0.5, 2.0, m), rng.uniform(0.2, 1.0, m))


def _formation(n: int, edges: np.ndarray, law: str = "kinematic", seed: int = 0, duration: float = 0.4,
               jumps: tuple[Jump, ...] = ()) -> Ensemble:
    """N robots, seeded places (scattered, so that the orders really permute), gains, masses, poses."""
    rng = np.random.default_rng(seed)
    half = 0.5 * min(n, 20)  # |omega_vc| p_y < v_vc: no desired speed vanishes
    places = rng.uniform(-half, half, size=(n, 2))
    ref = UnicycleReference(3.0, "0.1*sin(0.5*t)", (0.0, 0.0, 0.0))
    pose = np.concatenate([places + rng.normal(scale=0.5, size=(n, 2)), rng.normal(scale=0.2, size=(n, 1))], 1)
    gains = TrackingGains(rng.uniform(1, 2, n), rng.uniform(1, 2, n), rng.uniform(0.5, 1, n))
    kw: dict = {}
    if law == "dynamic":
        pose = np.concatenate([pose, rng.uniform(0.5, 1.5, (n, 1)), rng.normal(scale=0.1, size=(n, 1))], 1)
        kw = {"dynamic_gains": DynamicGains(rng.uniform(2, 4, n), rng.uniform(3, 5, n), rng.uniform(4, 6, n)),
              "mass": rng.uniform(1, 2, n), "inertia": rng.uniform(0.2, 0.4, n)}
    return Ensemble.from_arrays(law=law, reference=ref, places=places, graph=_graph(n, edges, rng), gains=gains,
                                initial_state=pose, duration=duration, output_step=0.1, jumps=jumps, **kw)


def _ring(n: int) -> np.ndarray:
    k = np.arange(n)
    return np.stack([k, (k + 1) % n], 1)


def _complete(n: int) -> np.ndarray:
    i, j = np.triu_indices(n, 1)
    return np.stack([i, j], 1)


# ------------------------------------------------------------------------------------------------
# The permutation itself.


def test_inverse_and_round_trips():
    rng = np.random.default_rng(3)
    order = rng.permutation(50)
    inv = memory_order.inverse(order)
    assert np.array_equal(inv[order], np.arange(50)) and np.array_equal(order[inv], np.arange(50))
    ens = large_formation(200, "random_geometric", duration=0.1, output_step=0.1)
    lay = memory_order.layout(ens, rng.permutation(200))
    a = rng.normal(size=(4, 2, 200, 3))
    assert np.array_equal(lay.to_user(lay.to_internal(a, 2), 2), a)
    assert np.array_equal(lay.to_internal(ens.initial_state, 1), lay.ensemble.initial_state)
    assert np.array_equal(lay.to_user(lay.ensemble.mass, 1), ens.mass)
    with pytest.raises(ValueError, match="permutation"):
        memory_order.layout(ens, np.zeros(200, dtype=np.int64))


def test_csr_rows_keep_the_users_order_of_neighbours():
    """Internal row r is the user's row order[r], entry by entry, in the same sequence (not re-sorted),
    with the same coupling values: the sums add the same terms in the same order."""
    ens = large_formation(300, "random_geometric", duration=0.1, output_step=0.1)
    order = memory_order.choose(ens, "rcm")
    assert order is not None
    lay = memory_order.layout(ens, order)
    e = lay.ensemble
    assert np.all(np.diff(ens.indices[ens.indptr[0]:ens.indptr[1]]) > 0)  # the user's rows are sorted
    for r in range(ens.n_robots):
        u = order[r]
        old = slice(ens.indptr[u], ens.indptr[u + 1])
        new = slice(e.indptr[r], e.indptr[r + 1])
        assert np.array_equal(order[e.indices[new]], ens.indices[old])
        assert np.array_equal(e.coupling[:, :, new], ens.coupling[:, :, old])
    assert e.indices.dtype == ens.indices.dtype and e.indptr.dtype == ens.indptr.dtype


def test_hilbert_curve_visits_neighbouring_cells():
    """On a full 2^b x 2^b grid the keys are 0 .. 4^b - 1, each step of the curve to an adjacent cell."""
    side = 8
    x, y = np.meshgrid(np.arange(side), np.arange(side))
    xy = np.stack([x.ravel(), y.ravel()], 1).astype(float) + 0.5
    keys = memory_order.hilbert_keys(xy, bits=3)
    assert np.array_equal(np.sort(keys), np.arange(side * side))
    path = xy[np.argsort(keys)]
    assert np.all(np.abs(np.diff(path, axis=0)).sum(axis=1) == 1.0)


def test_orders_make_random_geometric_graphs_local():
    ens = large_formation(5000, "random_geometric", duration=0.1, output_step=0.1)
    before = memory_order.far_fraction(ens.indptr, ens.indices)
    for kind in ORDERS:
        order = memory_order.choose(ens, kind)
        assert order is not None and np.array_equal(np.sort(order), np.arange(5000))
        assert memory_order.far_fraction(ens.indptr, ens.indices, order) < 0.1 * before
    # degree_blocks: within each block the rows have non-decreasing length
    deg = np.diff(ens.indptr)[memory_order.choose(ens, "rcm")]
    blocks = deg[: (5000 // memory_order.BLOCK) * memory_order.BLOCK].reshape(-1, memory_order.BLOCK)
    assert np.all(np.diff(blocks, axis=1) >= 0)


def test_auto_keeps_local_and_small_numberings():
    assert memory_order.choose(large_formation(100, "random_geometric"), "auto") is None  # small
    assert memory_order.choose(large_formation(5000, "ring"), "auto") is None  # already local
    assert memory_order.choose(large_formation(5000, "grid"), "auto") is None
    assert memory_order.choose(large_formation(5000, "random_geometric"), "auto") is not None
    assert memory_order.choose(large_formation(5000, "random_geometric"), "none") is None


def test_unknown_order_is_refused():
    ens = large_formation(10, "ring", duration=0.1, output_step=0.1)
    with pytest.raises(ScenarioError, match=r"engine\.order"):
        run_ensemble(ens, EngineOptions(order="morton"))  # type: ignore[arg-type]


# ------------------------------------------------------------------------------------------------
# Bit for bit the unpermuted run.


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("law", ["kinematic", "dynamic"])
@pytest.mark.parametrize("graph", ["ring", "complete", "random_geometric"])
def test_bit_identical_to_the_users_numbering(backend, law, graph):
    if graph == "random_geometric":
        ens = large_formation(400, "random_geometric", law=law, duration=0.4, output_step=0.1, seed=5)
    else:
        n = 60 if graph == "ring" else 12
        ens = _formation(n, _ring(n) if graph == "ring" else _complete(n), law, seed=2)
    for hold in (False, True):
        ref = _run(ens, "none", backend, hold)
        assert np.all(np.isfinite(ref))
        for kind in ORDERS:
            assert memory_order.choose(ens, kind) is not None  # really permuted
            _same(_run(ens, kind, backend, hold), ref)


@needs_numba
def test_bit_identical_with_threads(monkeypatch):
    """Robots split into parts on the threads, in the internal numbering: still the user's bits."""
    monkeypatch.setattr(fixed, "MIN_WORK", 1)
    monkeypatch.setattr(fixed, "MIN_ROBOTS_PER_PART", 16)
    ens = large_formation(500, "random_geometric", law="dynamic", duration=0.2, output_step=0.1, seed=9)
    ref = _run(ens, "none", "numba", threads=1)
    for kind in ORDERS:
        _same(_run(ens, kind, "numba", threads=None), ref)


@pytest.mark.parametrize("backend", BACKENDS)
def test_ensemble_with_perturbations_in_user_order(backend, tmp_path):
    """Members with their own gains and poses, jumps of particular robots: the same bits, the jumps on
    the robots the user named, the streamed file in the user's numbering too."""
    n = 40
    jumps = (Jump(0.1, 0, 7, (1.5, -0.5, 0.3)), Jump(0.2, 1, 31, (-2.0, 1.0, 0.0)), Jump(0.0, 2, 0, (0.5, 0.5, 0.1)))
    base = _formation(n, np.concatenate([_ring(n), [[0, 20], [5, 33], [12, 27]]]), "dynamic", seed=4, jumps=jumps)
    rng = np.random.default_rng(8)
    b = 3
    z0 = np.repeat(base.initial_state, b, axis=0)
    z0[..., :2] += rng.uniform(-1, 1, size=z0[..., :2].shape)
    ens = replace(base, form_of=np.zeros(b, dtype=np.int64), coupling=base.coupling * rng.uniform(0.5, 2, (b, 3, 1)),
                  dynamic_gains=np.repeat(base.dynamic_gains, b, axis=0), mass=np.repeat(base.mass, b, axis=0),
                  inertia=np.repeat(base.inertia, b, axis=0), initial_state=z0)
    ref = _run(ens, "none", backend)
    for kind in ORDERS:
        _same(_run(ens, kind, backend), ref)
        disk = run_ensemble(ens, EngineOptions(step=0.02, order=kind, backend=backend),  # type: ignore[arg-type]
                            sink=NpySink(tmp_path / f"{kind}.npy"))
        _same(np.asarray(disk.state), ref)
    # the jump at t = 0 of member 3 moved robot 1 (index 0) of the user's numbering
    np.testing.assert_allclose(ref[0, 2, 0, :3], z0[2, 0, :3] + [0.5, 0.5, 0.1])
    np.testing.assert_array_equal(ref[0, 2, 1:], z0[2, 1:])


@pytest.mark.parametrize("backend", BACKENDS)
def test_time_varying_places(backend):
    """Places that move (expressions of t): permuted where they are evaluated, same bits."""
    robots = [{"name": f"r{k}", "pose": [float(k % 4) * 2.0, float(k // 4) * 2.0 - 1.0, 0.1 * k],
               "place": [f"{(k * 7) % 5 - 2} + 0.3*sin(0.5*t + {k})", f"{(k * 3) % 4 - 1.5} + 0.2*t"],
               "gains": {"c_x": 1.0 + 0.1 * k, "c_y": 2.0, "c_theta": 0.8}} for k in range(9)]
    edges = [{"between": [a + 1, b + 1], "ct_x": 1.2, "ct_y": 0.9, "ct_theta": 0.5}
             for a, b in [(0, 5), (5, 2), (2, 8), (8, 1), (1, 6), (6, 3), (3, 7), (7, 4), (0, 4)]]
    sc = scenario_from_dict({"name": "moving", "duration": 0.6, "output_step": 0.1, "law": "dynamic",
                             "reference": {"type": "unicycle", "v": 2.0, "omega": 0.2},
                             "robots": robots, "graph": {"edges": edges}}, "test")
    ens = Ensemble.from_scenarios([sc])
    assert ens.formations[0].places is None
    ref = _run(ens, "none", backend)
    for kind in ORDERS:
        assert memory_order.choose(ens, kind) is not None
        _same(_run(ens, kind, backend), ref)


def _named_scenario(law: str = "kinematic"):
    """Ten named robots on a graph whose numbering is scrambled (so that RCM really renumbers)."""
    rng = np.random.default_rng(11)
    robots = []
    for k in range(10):
        r = {"name": f"bot-{chr(97 + k)}", "pose": [float(rng.uniform(-6, 6)), float(rng.uniform(-6, 6)), 0.2],
             "place": [float(rng.uniform(-5, 5)), float(rng.uniform(-5, 5))],
             "gains": {"c_x": 1.3, "c_y": 1.9, "c_theta": 0.7}}
        if law == "dynamic":
            r["gains"].update({"c_vx": 3.0, "c_vv": 4.0, "c_omega": 5.0})
        robots.append(r)
    pairs = [(0, 7), (7, 3), (3, 9), (9, 1), (1, 5), (5, 8), (8, 2), (2, 6), (6, 4), (4, 0), (3, 5)]
    edges = [{"between": [a + 1, b + 1], "ct_x": 1.5, "ct_y": 0.8, "ct_theta": 0.4} for a, b in pairs]
    return scenario_from_dict({"name": "named", "duration": 1.0, "output_step": 0.1, "law": law,
                               "reference": {"type": "unicycle", "v": 1.5, "omega": "0.2*sin(t)"},
                               "robots": robots, "graph": {"edges": edges},
                               "perturbations": [{"time": 0.5, "robot": "bot-d", "displacement": [1.0, -1.0]}]},
                              "test")


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("law", ["kinematic", "dynamic"])
def test_run_results_are_in_the_users_numbering(backend, law):
    """vsform.engine.run: the Result's robots (names, poses, errors, velocities, forces) are the user's."""
    sc = _named_scenario(law)
    ens = Ensemble.from_scenarios([sc])
    assert memory_order.choose(ens, "rcm") is not None
    ref = run(sc, EngineOptions(step=0.01, order="none", backend=backend))  # type: ignore[arg-type]
    assert ref.names == tuple(f"bot-{chr(97 + k)}" for k in range(10))
    for kind in ORDERS:
        res = run(sc, EngineOptions(step=0.01, order=kind, backend=backend))  # type: ignore[arg-type]
        assert res.names == ref.names
        for name in ("pose", "velocity", "desired", "desired_velocity", "error", "place", "force", "velocity_error"):
            a, b = getattr(res, name), getattr(ref, name)
            if a is None:
                assert b is None
                continue
            _same(np.asarray(a), np.asarray(b))
    # the perturbation moved bot-d (robot 4) at t = 0.5: its pose jumps there, the others' do not
    k = int(np.argmin(np.abs(ref.t - 0.5)))
    jump = ref.pose[k, :, :2] - ref.pose[k - 1, :, :2]
    assert np.argmax(np.hypot(*jump.T)) == 3


# ------------------------------------------------------------------------------------------------
# Errors name the user's robot.


@pytest.mark.parametrize("backend", BACKENDS)
def test_vanishing_speed_names_the_users_first_robot(backend):
    """All desired speeds vanish at once (the VC stops at t = 0.2 s without turning: every robot's desired
    velocity is the VC's): robot 1 is named, as in the user's numbering, whichever comes first inside."""
    n = 30
    ens = _formation(n, _ring(n), seed=6, duration=0.6)
    f = ens.formations[0]
    ens = replace(ens, formations=(replace(f, reference=UnicycleReference("1 - 5*t", 0.0, (0.0, 0.0, 0.0))),))
    for kind in ("none", *ORDERS):
        order = memory_order.choose(ens, kind)
        assert kind == "none" or order[0] != 0
        with pytest.raises(SimulationError, match=r"robot 1 vanishes at t = 0\.2") as err:
            run_ensemble(ens, EngineOptions(step=0.02, order=kind, backend=backend))  # type: ignore[arg-type]
        assert err.value.robot == 1


@pytest.mark.parametrize("backend", BACKENDS)
def test_vanishing_speed_of_one_robot_names_it(backend):
    """Only robot 17's desired speed vanishes (its place is where the turning VC's motion cancels)."""
    n = 30
    ens = _formation(n, _ring(n), seed=6, duration=2.0)
    f = ens.formations[0]
    places = np.array(f.places)
    # VC: v = 1, omega = 0.5: a place at (0, 2) moves with v - omega * py = 0 in the VC frame
    places[16] = (0.0, 2.0)
    ens = replace(ens, formations=(replace(f, reference=UnicycleReference(1.0, 0.5, (0.0, 0.0, 0.0)),
                                           places=places),))
    for kind in ("none", *ORDERS):
        with pytest.raises(SimulationError, match=r"robot 17 vanishes at t = 0 s") as err:
            run_ensemble(ens, EngineOptions(step=0.02, order=kind, backend=backend))  # type: ignore[arg-type]
        assert err.value.robot == 17


# ------------------------------------------------------------------------------------------------
# A property: random graphs, any order, the same bits.


@needs_numba
@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(n=st.integers(5, 40), density=st.floats(0.02, 0.4), seed=st.integers(0, 2**16),
       law=st.sampled_from(["kinematic", "dynamic"]), kind=st.sampled_from(ORDERS))
def test_property_random_graphs(n, density, seed, law, kind):
    rng = np.random.default_rng(seed)
    i, j = np.triu_indices(n, 1)
    keep = rng.random(i.size) < density
    edges = np.stack([i[keep], j[keep]], 1)
    ens = _formation(n, edges, law, seed=seed, duration=0.2)
    order = memory_order.choose(ens, kind)
    out = _run(ens, kind, "numba")
    _same(out, _run(ens, "none", "numba"))
    if order is not None:
        lay = memory_order.layout(ens, order)
        assert np.array_equal(lay.to_user(lay.ensemble.initial_state, 1), ens.initial_state)
