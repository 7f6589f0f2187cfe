"""The extension points (vsform.core.extension, vsform.registry): a user's law, plant, reference and metric.

What is asserted: the protocol passes a law exactly what the built-in path uses (the paper's law through
it is the paper's law, bit for bit); a variant law changes the trajectory exactly as its formula says, on
the adaptive path, the sampled-data loop and the network model; a variant plant is integrated as its
equations say (against an independent closed loop written here); the compiled path never runs a law it
did not compile (a result never mixes two laws); the theorems are marked not applicable; registration,
parameters and kinds are checked with errors naming the field; models hash whatever their fields hold.
"""

from __future__ import annotations

import importlib.util
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from conftest import triangle_dict
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

import vsform
from vsform import registry
from vsform.build import build_system
from vsform.config.load import scenario_from_dict
from vsform.core.closed_loop import System
from vsform.core.extension import Law, LawContext, Neighbours, PaperLaw, Plant, UnicyclePlant
from vsform.core.tracking import tracking_error
from vsform.errors import ExtensionNotice, ScenarioError, SimulationError
from vsform.sim.integrate import SolverOptions

ROOT = Path(__file__).resolve().parents[1]


def _example():
    spec = importlib.util.spec_from_file_location("example_extending", ROOT / "examples" / "extending.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


EX = _example()


class Clipped(Law):
    """Test variant of (16): the paper's v, omega clipped to +-omega_max (kind kinematic)."""

    kind = "kinematic"

    def __init__(self, omega_max: float = 0.3) -> None:
        self.omega_max = omega_max

    def __call__(self, ctx: LawContext):
        v, w = PaperLaw("kinematic")(ctx)
        return v, np.clip(w, -self.omega_max, self.omega_max)


class Same(Law):
    kind = "kinematic"

    def __call__(self, ctx):
        return PaperLaw("kinematic")(ctx)


class SameDynamic(Law):
    kind = "dynamic"

    def __call__(self, ctx):
        return PaperLaw("dynamic")(ctx)


class TorqueCapped(Law):
    """(36) with |tau| <= tau_max; returns (F, tau) only (v_bar, omega_bar recorded as NaN)."""

    kind = "dynamic"

    def __init__(self, tau_max: float) -> None:
        self.tau_max = tau_max

    def __call__(self, ctx):
        f, tau, _, _ = PaperLaw("dynamic")(ctx)
        return f, np.clip(tau, -self.tau_max, self.tau_max)


class NeighbourMean(Law):
    """(16) written from the neighbours' errors instead of the coupled sums: the same law, checks the
    Neighbours arrays (c_i e_i + sum_j ct_ij (e_i - e_j) recomputed by hand)."""

    kind = "kinematic"

    def __call__(self, ctx):
        g = ctx.gains
        c = np.stack([g.c_x, g.c_y, g.c_theta], axis=-1)
        e = ctx.error
        diff = (e[..., :, None, :] - ctx.neighbour_error) * ctx.neighbours.mask[..., None]
        s = c * e + np.sum(ctx.neighbours.gains * diff, axis=-2)
        d = ctx.desired
        return d.v + s[..., 0] - d.omega * s[..., 1], d.omega + s[..., 2]


class Broken(Law):
    kind = "kinematic"

    def __call__(self, ctx):
        return (np.zeros(7),)


LAWS = {"t-clipped": Clipped, "t-same": Same, "t-same-dyn": SameDynamic, "t-torque": TorqueCapped,
        "t-nbr": NeighbourMean, "t-broken": Broken}
PLANTS = {"t-unicycle": UnicyclePlant}


@pytest.fixture(autouse=True)
def _registered():
    EX.register()
    for key, f in LAWS.items():
        vsform.register(registry.LAWS, key, f, replace=True)
    for key, f in PLANTS.items():
        vsform.register(registry.PLANTS, key, f, replace=True)
    yield


def _sc(d: dict, **extra):
    return scenario_from_dict({**d, **extra})


REFERENCE = SolverOptions("DOP853", 1e-10, 1e-10, compiled=False)


def _run(sc, options=REFERENCE):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ExtensionNotice)
        return vsform.simulate(sc, options=options)


# ------------------------------------------------------------------------------------------ the protocol
@pytest.mark.parametrize(("law", "key"), [("kinematic", "t-same"), ("dynamic", "t-same-dyn")])
def test_the_papers_law_through_the_protocol_is_the_papers_law_bit_for_bit(law, key):
    d = triangle_dict(law, duration=8.0)
    a, b = _run(_sc(d)), _run(_sc(d, controller=key))
    assert np.array_equal(a.pose, b.pose) and np.array_equal(a.velocity, b.velocity)
    if law == "dynamic":
        assert np.array_equal(a.force, b.force) and np.array_equal(a.velocity_error, b.velocity_error)


def test_the_neighbours_arrays_give_the_coupled_sums():
    d = triangle_dict(duration=6.0)
    a, b = _run(_sc(d)), _run(_sc(d, controller="t-nbr"))
    assert np.max(np.abs(a.pose - b.pose)) < 1e-9


@pytest.mark.parametrize("law", ["kinematic", "dynamic"])
def test_the_papers_plant_through_the_protocol_is_the_papers_plant(law):
    d = triangle_dict(law, duration=6.0)
    plant = {"type": "t-unicycle", "parameters": {"input": "velocity" if law == "kinematic" else "force"}}
    if law == "dynamic":  # the triangle's law values m = J = 1 (defaults)
        plant["parameters"].update(mass=1.0, inertia=1.0)
    a, b = _run(_sc(d)), _run(_sc(d, plant=plant))
    assert np.max(np.abs(a.pose - b.pose)) < 1e-12


def test_a_variant_law_changes_the_run_exactly_as_its_formula_says():
    d = triangle_dict(duration=10.0)
    paper, mine = _run(_sc(d)), _run(_sc(d, controller={"type": "t-clipped", "parameters": {"omega_max": 0.3}}))
    assert np.max(np.abs(paper.pose - mine.pose)) > 1e-2  # it is another law ...
    sysm = build_system(_sc(d))
    ev = sysm.evaluate(mine.t, mine.pose)  # ... and exactly this one: (16) on the recorded errors, clipped
    assert np.allclose(mine.velocity[..., 0], ev.v, rtol=0, atol=1e-12)
    assert np.allclose(mine.velocity[..., 1], np.clip(ev.omega, -0.3, 0.3), rtol=0, atol=1e-12)
    assert np.max(np.abs(mine.velocity[..., 1])) <= 0.3 + 1e-12 < np.max(np.abs(paper.velocity[..., 1]))


def test_the_example_law_vd_cos_on_the_recorded_errors():
    d = triangle_dict(duration=8.0)
    res = _run(_sc(d, controller={"type": "vd-cos", "parameters": {"omega_max": 50.0}}))
    ev = build_system(_sc(d)).evaluate(res.t, res.pose)
    vd = res.desired_velocity[..., 0]
    expected = ev.v - vd + vd * np.cos(res.error[..., 2])  # (16) with v_d cos(thetae) instead of v_d
    assert np.allclose(res.velocity[..., 0], expected, rtol=0, atol=1e-12)


def test_a_dynamic_variant_law_and_its_missing_nominal_velocities():
    d = triangle_dict("dynamic", duration=6.0)
    paper = _run(_sc(d))
    cap = 0.5 * float(np.max(np.abs(paper.force[..., 1])))
    mine = _run(_sc(d, controller={"type": "t-torque", "parameters": {"tau_max": cap}}))
    assert np.max(np.abs(mine.force[..., 1])) <= cap + 1e-12
    assert np.max(np.abs(mine.pose - paper.pose)) > 1e-3
    assert np.isnan(mine.velocity_error).all()  # the law did not say v_bar, omega_bar: NaN, not a guess


def test_an_actuator_lag_plant_against_an_independent_closed_loop():
    """(16) on a unicycle whose (v, omega) follow the commands with first-order lags, integrated here
    from the equations alone (errors (14), sums of (18)-(20) by hand) and by vsform."""
    d = triangle_dict(duration=6.0)
    tv, tw = 0.3, 0.15
    res = _run(_sc(d, plant={"type": "actuator-lag", "parameters": {"tau_v": tv, "tau_omega": tw}}))
    sysm = build_system(_sc(d))
    g, graph = sysm.gains, sysm.graph
    c = np.stack([g.c_x, g.c_y, g.c_theta], axis=-1)
    n = sysm.n_robots

    def rhs(t, y):
        z = y.reshape(n, 5)
        dm = sysm.formation.desired(np.array([t]))
        e = tracking_error(z[None, :, :3], dm.x, dm.y, dm.theta)[0]
        s = c * e
        for (i, j), cx, cy, ct in zip(graph.edges, graph.ct_x, graph.ct_y, graph.ct_theta, strict=True):
            w = np.array([cx, cy, ct])
            s[i] += w * (e[i] - e[j])
            s[j] += w * (e[j] - e[i])
        vc = dm.v[0] + s[:, 0] - dm.omega[0] * s[:, 1]
        wc = dm.omega[0] + s[:, 2]
        v, w, th = z[:, 3], z[:, 4], z[:, 2]
        return np.stack([v * np.cos(th), v * np.sin(th), w, (vc - v) / tv, (wc - w) / tw], axis=-1).ravel()

    z0 = np.concatenate([sysm.initial_state, np.zeros((n, 2))], axis=1)
    sol = solve_ivp(rhs, (0, 6.0), z0.ravel(), method="DOP853", t_eval=res.t, rtol=1e-11, atol=1e-11)
    ref = sol.y.T.reshape(-1, n, 5)
    assert np.max(np.abs(ref[..., :3] - res.pose)) < 1e-7
    assert np.max(np.abs(ref[..., 3:5] - res.velocity)) < 1e-7  # the result records the plant's velocities


# ----------------------------------------------------------------------- every path: runs it, or refuses
def test_the_sampled_loop_runs_the_variant_law_and_plant():
    d = triangle_dict(duration=3.0)
    own = {"controller": {"type": "t-clipped", "parameters": {"omega_max": 0.3}},
           "plant": {"type": "actuator-lag", "parameters": {"tau_v": 0.3, "tau_omega": 0.15}}}
    cont = _run(_sc(d, **own))
    gaps = [np.max(np.abs(cont.pose - _run(_sc(d, sample_period=h, **own)).pose)) for h in (0.004, 0.002)]
    assert 1.6 < gaps[0] / gaps[1] < 2.4  # the sampled loop tends to the continuous one, O(h): it runs both
    paper = _run(_sc(d, sample_period=0.002))
    assert np.max(np.abs(paper.pose - cont.pose)) > 10 * gaps[1]


def test_the_network_model_runs_the_variant_law_robot_by_robot():
    """Perfect links: each robot's law from its neighbours' messages (System.robot_law) equals the whole
    formation's law (System.evaluate) -- for a user's law as for (16)."""
    d = triangle_dict(duration=3.0)
    own = {"controller": {"type": "t-clipped", "parameters": {"omega_max": 0.3}}, "sample_period": 0.01}
    plain = _run(_sc(d, **own))
    net = _run(_sc(d, network={"delay": 0.0}, **own))
    assert "network" in net.info
    assert np.max(np.abs(plain.pose - net.pose)) < 1e-12


def test_the_compiled_path_never_mixes_two_laws():
    """A System whose evaluate is overridden (the 0.1 way to try a law): with compiled=True the
    trajectory and the recorded velocities come from the same law (the compiled loop is not used)."""
    from vsform.record import record
    from vsform.sim.integrate import integrate

    class Doubled(System):
        def evaluate(self, t, state, desired=None):
            ev = super().evaluate(t, state, desired)
            from dataclasses import replace
            return replace(ev, v=2 * ev.v, derivative=ev.derivative * np.array([2.0, 2.0, 1.0]))

    sc = _sc(triangle_dict(duration=3.0))
    base = build_system(sc)
    sysd = Doubled(**{f: getattr(base, f) for f in base.__dataclass_fields__})
    assert not sysd.is_paper
    grid = np.linspace(0, 3.0, 601)
    with pytest.warns(ExtensionNotice, match="Doubled"):
        states, stats = integrate(sysd, grid, 3.0, SolverOptions("DOP853", 1e-10, 1e-10, compiled=True))
    assert stats["compiled"] is False
    res = record(sysd, grid, states, {}, {})
    # the trajectory moves at the recorded speed: dx/dt = v cos(theta) by a central difference
    dt = grid[1] - grid[0]
    dx = (res.pose[2:, :, 0] - res.pose[:-2, :, 0]) / (2 * dt)
    gap = np.abs(dx - (res.velocity[1:-1, :, 0] * np.cos(res.pose[1:-1, :, 2])))
    assert np.max(gap) < 0.05  # a mix (law (16)'s path, the doubled speeds recorded) would be off by |v| ~ 1 m/s


def test_simulate_says_once_that_a_user_law_is_not_compiled():
    sc = _sc(triangle_dict(duration=1.0), controller="t-same")
    with pytest.warns(ExtensionNotice, match="law 't-same'.*not compiled"):
        res = vsform.simulate(sc)
    assert res.info["solver"]["compiled"] is False
    assert res.info["solver"]["closed_loop"] == ["law 't-same'"]


def test_a_law_that_returns_the_wrong_thing_is_named():
    with pytest.raises(SimulationError, match=r"t-broken.*must return"):
        _run(_sc(triangle_dict(duration=1.0), controller="t-broken"))


def test_the_theorems_are_marked_not_applicable_to_another_law():
    d = triangle_dict(duration=5.0)
    paper = vsform.check(_sc(d))
    mine = vsform.check(_sc(d, controller="t-clipped"))
    assert paper.applies and not mine.applies and mine.ok and not mine.violated
    assert "not applicable to law 't-clipped'" in mine.text() and "[     n/a]" in mine.text()
    assert mine.to_dict()["applicable"] is False
    d["robots"][0]["gains"]["c_x"] = -1.0
    assert vsform.check(_sc(d, controller="t-clipped")).ok  # no verdict on a law the theorem is not about
    assert not vsform.check(_sc(d)).ok


# ------------------------------------------------------------------------------- references and metrics
def test_a_registered_reference_drives_the_centre_and_its_derivatives_are_exact():
    ref = EX.Lemniscate(a=20.0, w=0.05)
    t = np.linspace(0.5, 100.0, 400)
    s, h = ref.sample(t), 1e-4
    sp, sm = ref.sample(t + h), ref.sample(t - h)
    for k in range(3):  # each order against a central difference of the one below
        assert np.allclose((sp.pos[k] - sm.pos[k]) / (2 * h), s.pos[k + 1], atol=1e-6)
        assert np.allclose((sp.theta[k] - sm.theta[k]) / (2 * h), s.theta[k + 1], atol=1e-6)
    assert np.all(np.abs(np.diff(s.theta[0])) < 0.5)  # continued, never wrapped
    d = triangle_dict(duration=5.0)
    d["robots"][0]["place"] = [0.0, 0.0]
    res = _run(_sc(d, reference={"type": "lemniscate", "parameters": {"a": 20.0, "w": 0.05}}))
    assert np.allclose(res.desired[:, 0, :2], ref.sample(res.t).pos[0], atol=1e-12)


def test_the_example_runs_and_its_variant_differs():
    out = EX.main()
    assert out["final_error_paper"] < 0.5 and abs(out["final_error_mine"] - out["final_error_paper"]) > 1e-3


# ----------------------------------------------------------------------------- registration and schema
def test_registration_rules():
    with pytest.raises(ScenarioError, match="vsform's own"):
        vsform.register(registry.LAWS, "kinematic", Same)
    with pytest.raises(ScenarioError, match="already registered"):
        vsform.register(registry.LAWS, "t-same", Clipped)
    with pytest.raises(ScenarioError, match="key"):
        vsform.register(registry.LAWS, "has space", Same)
    with pytest.raises(ScenarioError, match="unknown group"):
        vsform.register("vsform.nope", "x", Same)
    vsform.register(registry.LAWS, "t-tmp", Same)
    assert "t-tmp" in registry.keys(registry.LAWS)
    registry.unregister(registry.LAWS, "t-tmp")
    assert "t-tmp" not in registry.keys(registry.LAWS)


def test_entry_points_are_found_and_loaded(tmp_path, monkeypatch):
    pkg = tmp_path / "site"
    (pkg / "mylab_laws").mkdir(parents=True)
    (pkg / "mylab_laws" / "__init__.py").write_text(
        "import vsform\nclass Half(vsform.Law):\n    kind = 'kinematic'\n"
        "    def __call__(self, ctx):\n        d, s = ctx.desired, ctx.sums\n"
        "        return d.v + 0.5 * s[..., 0] - d.omega * s[..., 1], d.omega + s[..., 2]\n")
    info = pkg / "mylab_laws-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: mylab-laws\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[vsform.laws]\nhalf = mylab_laws:Half\nbad = mylab_laws:Missing\n")
    monkeypatch.syspath_prepend(str(pkg))
    registry.refresh()
    try:
        entry = registry.lookup(registry.LAWS, "half")
        assert entry.origin == "entry point" and entry.value == "mylab_laws:Half"
        res = _run(_sc(triangle_dict(duration=2.0), controller="half"))
        assert res.pose.shape[1] == 3
        with pytest.raises(ScenarioError, match=r"entry point mylab_laws:Missing.*cannot be loaded"):
            _sc(triangle_dict(duration=2.0), controller="bad")
    finally:
        sys.modules.pop("mylab_laws", None)
        registry._registered[registry.LAWS].pop("half", None)
        registry.refresh()


@pytest.mark.parametrize(("extra", "match"), [
    ({"controller": "nope"}, r"controller\.type: no control law is registered as 'nope'"),
    ({"controller": {"type": "t-clipped", "parameters": {"omega_maxx": 1}}},
     r"controller\.parameters\.omega_maxx: unknown parameter; got 1 \(the control law 't-clipped' takes: omega_max\)"),
    ({"controller": {"type": "t-clipped", "parameters": {"omega_max": "fast"}}},
     r"controller\.parameters\.omega_max: .*valid number.*got 'fast'"),
    ({"controller": {"type": "vd-cos", "parameters": {"omega_max": -1}}},
     r"controller\.parameters: .*refused.*positive"),
    ({"controller": "t-same-dyn"},
     r"controller: the law 't-same-dyn' is a dynamic law; the scenario's law is kinematic"),
    ({"plant": {"type": "actuator-lag", "parameters": {"tau_v": 0.1}}, "law": "dynamic"},
     r"plant\.type: the plant 'actuator-lag' takes 'velocity' inputs"),
    ({"plant": {"type": "ideal", "parameters": {"a": 1}}}, r"plant\.parameters: only a registered plant"),
    ({"plant": {"type": "actuator-lag", "mass": 2.0}}, r"mass: a registered plant"),
    ({"plant": {"type": "ideal", "timestep": 0.002}}, r"plant: timestep: a setting of the mujoco plant"),
    ({"reference": {"type": "circle"}},
     r"reference\.type: expected one of 'unicycle', 'path' or the key of a registered one \(known: .*lemniscate"),
    ({"metrics": ["nope"]}, r"metrics\[1\]\.type: no run metric is registered as 'nope'"),
])
def test_bad_extension_keys_name_the_field(extra, match):
    d = triangle_dict("dynamic" if extra.get("law") == "dynamic" else "kinematic", duration=2.0)
    with pytest.raises(ScenarioError, match=match):
        _sc(d, **extra)


def test_models_hash_whatever_their_fields_hold():
    d = triangle_dict(duration=2.0)
    a = _sc(d, controller={"type": "t-clipped", "parameters": {"omega_max": 0.3}}, metrics=["peak-speed"])
    b = _sc(d, controller={"type": "t-clipped", "parameters": {"omega_max": 0.3}}, metrics=["peak-speed"])
    c = _sc(d, controller={"type": "t-clipped", "parameters": {"omega_max": 0.4}}, metrics=["peak-speed"])
    assert a == b and hash(a) == hash(b) and len({a, b, c}) == 2
    ref = _sc(d, reference={"type": "lemniscate", "parameters": {"a": 20.0, "w": 0.05}}).reference
    assert {ref: 1}[ref] == 1  # a dict parameter in a model used as a cache key


@settings(max_examples=25, deadline=None)
@given(st.integers(1, 9), st.floats(0.1, 5.0), st.data())
def test_neighbours_pad_and_gather_every_edge(n, gain, data):
    pairs = [(i, j) for i in range(n) for j in range(n) if i != j]
    chosen = data.draw(st.lists(st.sampled_from(pairs), unique=True, max_size=len(pairs))) if pairs else []
    rows = np.array([p[0] for p in chosen], dtype=np.int64)
    cols = np.array([p[1] for p in chosen], dtype=np.int64)
    nb = Neighbours.of(rows, cols, np.full((len(chosen), 3), gain), n)
    values = np.arange(n * 3, dtype=float).reshape(n, 3) + 1.0
    got = nb.gather(values)
    for i in range(n):
        mine = sorted(c for r, c in chosen if r == i)
        assert sorted(nb.index[i][nb.mask[i]].tolist()) == mine
        assert np.allclose(got[i][nb.mask[i]], values[nb.index[i][nb.mask[i]]])
        assert np.all(got[i][~nb.mask[i]] == 0) and np.all(nb.gains[i][~nb.mask[i]] == 0)


def test_a_plant_with_a_wrong_initial_state_is_named():
    class Short(Plant):
        input = "velocity"
        state_size = 4

        def initial_state(self, pose, velocity):
            return pose

    vsform.register(registry.PLANTS, "t-short", Short, replace=True)
    with pytest.raises(ScenarioError, match=r"initial_state returned shape \(3, 3\); expected \(3, 4\)"):
        build_system(_sc(triangle_dict(duration=1.0), plant="t-short"))


# ------------------------------------------------------------------------------ a compiled user law (item 3)
def test_a_pointwise_law_is_compiled_and_equals_its_reference_path():
    pytest.importorskip("numba")
    from vsform.engine.adaptive import FusedClosedLoop

    d = triangle_dict(duration=6.0)
    sc = _sc(d, controller={"type": "vd-cos", "parameters": {"omega_max": 0.8}})
    system = build_system(sc)
    fused = FusedClosedLoop.build(system, sc.duration)
    assert fused is not None and fused.user is not None and not fused.has_jacobian
    rng = np.random.default_rng(5)
    for t in (0.0, 1.3, 4.9):  # the compiled right-hand side is System.evaluate's, state by state
        z = system.initial_state + rng.normal(scale=0.5, size=system.initial_state.shape)
        want = system.evaluate(np.array([t]), z[None]).derivative.ravel()
        assert np.allclose(fused.rhs(t, z.ravel()), want, rtol=0, atol=1e-12)
    with warnings.catch_warnings():
        warnings.simplefilter("error", ExtensionNotice)  # compiled: no notice
        fast = vsform.simulate(sc, options=SolverOptions("DOP853", 1e-10, 1e-10, compiled=True))
    slow = _run(sc)
    assert fast.info["solver"]["compiled"] is True and "estimated" in fast.info["solver"]["jacobian"]
    assert np.max(np.abs(fast.pose - slow.pose)) < 1e-8


def test_a_law_without_a_pointwise_form_is_not_compiled():
    from vsform.engine.adaptive import FusedClosedLoop, compilable_law

    system = build_system(_sc(triangle_dict(duration=2.0), controller="t-clipped"))
    assert compilable_law(system) is None and FusedClosedLoop.build(system, 2.0) is None


def test_the_command_line_imports_registrations_and_runs_the_example(tmp_path):
    from typer.testing import CliRunner

    from vsform.cli import app

    runner = CliRunner()
    ex, yaml_file = str(ROOT / "examples" / "extending.py"), str(ROOT / "examples" / "extending.yaml")
    res = runner.invoke(app, ["--import", ex, "run", yaml_file, "-o", str(tmp_path / "o"), "--no-figures"])
    assert res.exit_code == 0, res.output
    assert "not compiled" in res.output  # the plant of its own: the reference path, said in one line
    import json
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summary["metrics"]["peak-speed"]["unit"] == "m/s"
    assert summary["check"]["applicable"] is False
    res = runner.invoke(app, ["--import", str(tmp_path / "nope.py"), "check", yaml_file])
    assert res.exit_code == 2 and "--import" in res.output and "no such file" in res.output
    bad = tmp_path / "bad_ext.py"
    bad.write_text("raise RuntimeError('half-written plugin')\n")
    res = runner.invoke(app, ["--import", str(bad), "check", yaml_file])
    assert res.exit_code == 2 and "RuntimeError: half-written plugin" in res.output and "Traceback" not in res.output
