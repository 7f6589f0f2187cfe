"""The paths that start other processes or use the fixed-step engine, with a law, plant, reference or
metric of your own (issue 17, item 2): each runs it, or refuses it by name with what to use instead.

- ``vsform launch`` (:func:`vsform.runtime.launch.check_extensions_installed`): its processes find only
  installed entry points. A temporary distribution on disk (a module and a ``*.dist-info`` with
  ``entry_points.txt``, on PYTHONPATH) gives the agents the law; a key registered from Python only is
  refused before anything starts.
- sweeps: ``engine.kind: ensemble`` refuses by name (:func:`vsform.engine.ensemble.unsupported_features`),
  ``auto`` hands the run to ``simulate``; the pool's spawned workers get the Python registrations by
  reference (:mod:`vsform.sweep.execute`), or the sweep is refused first when a factory cannot be named.
- ``vsform tune`` (:func:`vsform.tune.spec.resolve`): refused at load time, exit 2.
"""

from __future__ import annotations

import os
import re
import sys
import textwrap
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from vsform import registry
from vsform.config.load import load_scenario, scenario_from_dict
from vsform.errors import ScenarioError
from vsform.runtime.launch import LaunchOptions, check_extensions_installed, launch
from vsform.sim.run import simulate
from vsform.sweep import load_sweep, run_sweep

ROOT = Path(__file__).resolve().parents[1]
EXPERIMENT = ROOT / "scenarios" / "experiment-coupled.yaml"
SHORT = ["duration=3", "sample_period=0.05", "perturbations[1].time=1.0"]

zenoh_needed = pytest.mark.skipif(
    __import__("importlib").util.find_spec("zenoh") is None, reason="needs eclipse-zenoh (vsform[runtime])")

EP_LAW, EP_PLANT = "vd-cos-ep", "lag-ep"
"""The keys of the temporary distribution's law and plant (not those examples/extending.py registers)."""

MODULE = '''
"""A law of your own, as an installed package would ship it (the vd-cos law of examples/extending.py)."""

import numpy as np


class VdCosLaw:
    """(16) with v_d cos(thetae) feed-forward and omega clipped to +-omega_max."""

    kind = "kinematic"

    def __init__(self, omega_max: float = 2.0) -> None:
        if omega_max <= 0:
            raise ValueError(f"omega_max must be positive; got {omega_max}")
        self.omega_max = omega_max
        self.name = f"vd-cos (omega_max {omega_max:g})"

    def __call__(self, ctx):
        d, s = ctx.desired, ctx.sums
        v = d.v * np.cos(ctx.error[..., 2]) + s[..., 0] - d.omega * s[..., 1]
        omega = np.clip(d.omega + s[..., 2], -self.omega_max, self.omega_max)
        return v, omega


class ActuatorLag:
    """The actuator-lag plant of examples/extending.py: (x, y, theta, v, omega), first-order lags."""

    input = "velocity"
    state_size = 5

    def __init__(self, tau_v: float = 0.1, tau_omega: float = 0.1) -> None:
        self.tau = np.array([tau_v, tau_omega])

    def initial_state(self, pose, velocity):
        return np.concatenate([pose, velocity], axis=-1)

    def derivative(self, t, state, inputs):
        v, w, th = state[..., 3], state[..., 4], state[..., 2]
        acc = (inputs - state[..., 3:5]) / self.tau
        return np.concatenate([np.stack([v * np.cos(th), v * np.sin(th), w], axis=-1), acc], axis=-1)

    def velocity(self, state):
        return state[..., 3:5]
'''


def experiment(**extra: Any) -> Any:
    """The Section-5 case of tests/test_runtime.py (3 s, h = 0.05 s, robot 2 displaced at 1 s), plus ``extra``."""
    d = load_scenario(EXPERIMENT, SHORT).to_dict()
    d.update(extra)
    return scenario_from_dict(d, "test")


@pytest.fixture
def installed(tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    """A distribution 'vsform-ext-probe' on disk: ``vsform_ext_probe.py`` and its dist-info, whose
    entry_points.txt declares ``vd-cos-ep`` in ``vsform.laws``; on sys.path here and on PYTHONPATH for
    the processes a launch starts."""
    site = tmp_path_factory.mktemp("site")
    (site / "vsform_ext_probe.py").write_text(textwrap.dedent(MODULE), encoding="utf-8")
    info = site / "vsform_ext_probe-0.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: vsform-ext-probe\nVersion: 0.0\n", encoding="utf-8")
    (info / "entry_points.txt").write_text(f"[{registry.LAWS}]\n{EP_LAW} = vsform_ext_probe:VdCosLaw\n\n"
                                           f"[{registry.PLANTS}]\n{EP_PLANT} = vsform_ext_probe:ActuatorLag\n",
                                           encoding="utf-8")
    monkeypatch.syspath_prepend(str(site))
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(site), *filter(None, [os.environ.get("PYTHONPATH")])]))
    registry.refresh()
    try:
        yield site
    finally:
        sys.modules.pop("vsform_ext_probe", None)
        monkeypatch.undo()
        registry.refresh()


@pytest.fixture
def example() -> Iterator[Any]:
    """examples/extending.py's four registered from Python (this process only)."""
    sys.path.insert(0, str(ROOT / "examples"))
    try:
        import extending

        extending.register()
        yield extending
    finally:
        sys.path.remove(str(ROOT / "examples"))
        for group, key in ((registry.LAWS, "vd-cos"), (registry.PLANTS, "actuator-lag"),
                           (registry.REFERENCES, "lemniscate"), (registry.METRICS, "peak-speed")):
            registry.unregister(group, key)


# ------------------------------------------------------------------------------------------- launch
@pytest.mark.parametrize(("extra", "field", "key"), [
    ({"controller": {"type": "vd-cos", "parameters": {"omega_max": 0.5}}}, "controller", "vd-cos"),
    ({"plant": {"type": "actuator-lag", "parameters": {"tau_v": 0.2}}}, "plant.type", "actuator-lag"),
    ({"reference": {"type": "lemniscate", "parameters": {"a": 1.0}}}, "reference.type", "lemniscate"),
    ({"metrics": ["peak-speed"]}, "metrics[1]", "peak-speed"),
], ids=["controller", "plant", "reference", "metric"])
def test_launch_refuses_by_name_what_is_registered_from_python_only(
        tmp_path: Path, example: Any, extra: dict[str, Any], field: str, key: str) -> None:
    """The agents, the world and the recorder could not find it: refused before anything starts (no
    output directory, no process), naming the field, the key and the two ways out."""
    sc = experiment(**extra)
    out = tmp_path / "run"
    with pytest.raises(ScenarioError) as err:
        launch(sc, out, LaunchOptions())
    text = str(err.value)
    assert text.startswith(f"{field}: {key!r} is registered from Python"), text
    assert "vsform launch cannot run it" in text and "entry point in the group" in text
    assert "vsform.simulate" in text and "\n" not in text
    assert not out.exists()


def test_an_entry_point_law_is_accepted_by_the_launch_check(installed: Path) -> None:
    sc = experiment(controller={"type": EP_LAW})
    check_extensions_installed(sc)
    assert registry.lookup(registry.LAWS, EP_LAW).origin == "entry point"


@zenoh_needed
def test_lockstep_launch_runs_an_entry_point_plant_as_simulate_does(tmp_path: Path, installed: Path) -> None:
    """The world drives the actuator-lag plant (5 states) and each agent reads a robot's state at the plant's
    state_size: the lockstep run equals simulate() (1e-9) and differs from the ideal unicycle."""
    from vsform.result import load_result

    sc = experiment(plant={"type": EP_PLANT, "parameters": {"tau_v": 0.2}})
    outcome = launch(sc, tmp_path / "lockstep", LaunchOptions())
    res = load_result(tmp_path / "lockstep" / "result.nc")
    sim = simulate(sc)
    assert outcome.complete and res.info["complete"]
    for name in ("pose", "velocity", "error"):
        np.testing.assert_allclose(getattr(res, name), getattr(sim, name), rtol=0, atol=1e-9, err_msg=name)
    assert np.abs(res.pose - simulate(experiment()).pose).max() > 1e-3


@zenoh_needed
def test_lockstep_launch_runs_an_entry_point_law_as_simulate_does(tmp_path: Path, installed: Path) -> None:
    """Each agent builds the scenario, finds the law by its entry point and runs it for its robot
    (System.robot_law): the lockstep run equals simulate() of the same scenario to the tolerance of
    tests/test_runtime.py (1e-9), and differs from the paper's law (so the agents did run the variant)."""
    from vsform.result import load_result

    sc = experiment(controller={"type": EP_LAW, "parameters": {"omega_max": 0.4}})
    pids: dict[str, int] = {}
    outcome = launch(sc, tmp_path / "lockstep", LaunchOptions(), on_start=pids.update)
    for pid in pids.values():  # the launcher ends every process it started
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)
    res = load_result(tmp_path / "lockstep" / "result.nc")
    sim = simulate(sc)
    paper = simulate(experiment())
    assert outcome.complete and res.info["complete"]
    np.testing.assert_array_equal(res.t, sim.t)
    for name in ("pose", "velocity", "error"):
        np.testing.assert_allclose(getattr(res, name), getattr(sim, name), rtol=0, atol=1e-9, err_msg=name)
    assert np.abs(res.pose - paper.pose).max() > 1e-3


# -------------------------------------------------------------------------------- fixed-step engine
@pytest.mark.parametrize(("extra", "field", "what"), [
    ({"controller": {"type": "vd-cos"}}, "controller", "a control law of your own"),
    ({"plant": {"type": "actuator-lag"}}, "plant.type", "a plant of your own"),
    ({"reference": {"type": "lemniscate"}}, "reference.type", "a virtual centre of your own"),
], ids=["controller", "plant", "reference"])
def test_the_engine_refuses_a_law_plant_or_reference_of_your_own_by_name(
        example: Any, extra: dict[str, Any], field: str, what: str) -> None:
    """Its kernels run only (16)/(36) on (10)/(29); a registered reference would run, but members with
    different parameters would share one centre (formations are told apart by Reference.describe())."""
    from vsform.engine import EngineOptions, unsupported_features
    from vsform.engine import run as engine_run

    sc = scenario_from_dict({**sweep_base(), **extra}, "test")
    assert [(p, w.split(" (")[0]) for p, w, _ in unsupported_features(sc)] == [(field, what)]
    key = extra[field.split(".")[0]]["type"]
    with pytest.raises(ScenarioError, match=rf"{re.escape(field)}: .*does not implement {what}.*{key}"):
        engine_run(sc, EngineOptions(step=0.01))


def test_the_engine_accepts_metrics_of_your_own(example: Any) -> None:
    from vsform.engine import unsupported_features

    assert unsupported_features(scenario_from_dict({**sweep_base(), "metrics": ["peak-speed"]}, "test")) == []


# ------------------------------------------------------------------------------------------- sweeps
def sweep_base(**extra: Any) -> dict[str, Any]:
    """A triangle behind a turning unicycle centre, robots off their places, robot 1 displaced at 1 s."""
    d: dict[str, Any] = {
        "name": "tri", "duration": 3.0, "output_step": 0.05,
        "reference": {"type": "unicycle", "v": 1.0, "omega": 0.2},
        "defaults": {"gains": {"c_x": 1.0, "c_y": 2.0, "c_theta": 1.5}},
        "robots": [{"place": [0, 0], "pose": [-1, 0.5, 0.3]}, {"place": [-1, 1], "pose": [-2, 2, 0]},
                   {"place": [-1, -1], "pose": [-1.5, -1, -0.2]}],
        "graph": {"topology": "ring", "coupling": {"ct_x": 1.0, "ct_y": 1.0, "ct_theta": 1.0}},
        "perturbations": [{"time": 1.0, "robot": 1, "displacement": [0.3, -0.2]}],
    }
    d.update(extra)
    return d


def write_sweep(tmp_path: Path, base: dict[str, Any], engine: dict[str, Any] | None = None) -> Path:
    spec: dict[str, Any] = {"name": "own-law", "base": base, "grid": {"controller.parameters.omega_max": [0.3, 2.0]},
                            "metrics": {"baseline_window": 0.5}}
    if engine is not None:
        spec["engine"] = engine
    path = tmp_path / "sweep.yaml"
    path.write_text(yaml.safe_dump(spec, sort_keys=False), encoding="utf-8")
    return path


def test_a_sweep_over_a_law_of_your_own_runs_it_in_spawned_workers(tmp_path: Path, example: Any) -> None:
    """Two workers (spawned: they register vd-cos again from examples/extending.py, by reference): each
    row is run_metrics of simulate() of its variant, the engine column says adaptive (kind auto hands a
    law of your own to simulate), the table shows omega_max, and the two variants differ."""
    from vsform.sweep import run_metrics
    from vsform.sweep.execute import reference_of

    assert reference_of(registry.lookup(registry.LAWS, "vd-cos")).module == "extending"
    base = sweep_base(controller={"type": "vd-cos", "parameters": {"omega_max": 1.0}})
    path = write_sweep(tmp_path, base, {"kind": "auto", "step": 0.01})
    res = run_sweep(path, tmp_path / "out", workers=2)
    assert res.ran == 2 and res.diverged == 0
    sweep, _, _ = load_sweep(path)
    for row, omega_max in zip(res.rows, (0.3, 2.0), strict=True):
        assert row["controller.parameters.omega_max"] == omega_max and row["engine"] == "adaptive"
        variant = {**base, "controller": {"type": "vd-cos", "parameters": {"omega_max": omega_max}}}
        want = run_metrics(simulate(scenario_from_dict(variant, "test")), sweep.metrics)
        np.testing.assert_allclose([row[k] for k in want], list(want.values()), rtol=1e-12, atol=0, equal_nan=True)
    assert res.rows[0]["I_peak"] != res.rows[1]["I_peak"]
    table = (tmp_path / "out" / "table.csv").read_text(encoding="utf-8").splitlines()
    assert "controller.parameters.omega_max" in table[0] and len(table) == 3


def test_an_ensemble_sweep_refuses_a_law_of_your_own_by_name(tmp_path: Path, example: Any) -> None:
    base = sweep_base(controller={"type": "vd-cos"})
    path = write_sweep(tmp_path, base, {"kind": "ensemble", "step": 0.01})
    with pytest.raises(ScenarioError, match=r"run 1 of the sweep .*controller: the fixed-step engine does not "
                       r"implement a control law of your own.*'vd-cos'.*engine\.kind: auto"):
        run_sweep(path, tmp_path / "out", workers=1)


def test_a_factory_the_workers_cannot_import_is_refused_before_any_run(tmp_path: Path, example: Any) -> None:
    """A law defined inside a function cannot be named by reference: with two workers, refused by name
    before any run starts; in this process (workers=1) the same sweep runs."""

    class Local(example.VdCosLaw):
        pass

    registry.register(registry.LAWS, "vd-cos-local", Local)
    try:
        path = write_sweep(tmp_path, sweep_base(controller={"type": "vd-cos-local"}))
        with pytest.raises(ScenarioError, match=r"sweep\.yaml: run 1 \(controller.parameters.omega_max=0.3, "
                           r"repeat 1\): controller: 'vd-cos-local' is registered from Python, and the sweep's "
                           r"worker processes cannot import it \(.*defined inside a function\).*workers=1"):
            run_sweep(path, tmp_path / "pool", workers=2)
        assert not list((tmp_path / "pool").glob("runs/*.json"))
        assert run_sweep(path, tmp_path / "serial", workers=1).ran == 2
    finally:
        registry.unregister(registry.LAWS, "vd-cos-local")


# --------------------------------------------------------------------------------------------- tune
def write_tuning(tmp_path: Path, base: dict[str, Any], **extra: Any) -> Path:
    data = {"name": "own", "base": base, "gains": [{"gain": "c_theta", "bounds": [0.2, 5.0]}],
            "objective": {"terms": [{"type": "error_integral", "component": "heading"}]},
            "search": {"trials": 4, "batch": 2}, **extra}
    path = tmp_path / "tune.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


@pytest.mark.parametrize(("base", "cases", "label", "field", "key"), [
    ({"controller": {"type": "vd-cos", "parameters": {"omega_max": 0.5}}}, None, "base", "controller", "vd-cos"),
    ({"plant": {"type": "actuator-lag"}}, None, "base", "plant.type", "actuator-lag"),
    ({}, {"plain": {}, "figure8": {"reference": {"type": "lemniscate", "parameters": {"a": 2.0}}}},
     "cases.figure8", "reference.type", "lemniscate"),
], ids=["controller", "plant", "reference-in-a-case"])
def test_tune_refuses_a_law_plant_or_reference_of_your_own_at_load_time(
        tmp_path: Path, example: Any, base: dict[str, Any], cases: dict[str, Any] | None, label: str, field: str,
        key: str) -> None:
    """The candidates run on the fixed-step engine: refused by name when the file is read, exit 2 from
    the command line with one line (no Traceback), and nothing written."""
    from typer.testing import CliRunner

    from vsform.cli import app
    from vsform.tune.spec import load_tuning

    path = write_tuning(tmp_path, sweep_base(**base), **({"cases": cases} if cases else {}))
    want = (rf"{re.escape(str(path))}: {re.escape(label)}: {re.escape(field)}: vsform tune: the candidates run on "
            rf"the fixed-step engine, which runs only the paper's law \(16\)/\(36\).*'{key}' is a .* of your own")
    with pytest.raises(ScenarioError, match=want):
        load_tuning(path)
    out = tmp_path / "out"
    res = CliRunner().invoke(app, ["tune", str(path), "--out", str(out)])
    assert res.exit_code == 2, res.output
    assert "Traceback" not in res.output and f"{field}: vsform tune:" in " ".join(res.output.split())
    assert not out.exists()


def test_tune_accepts_metrics_of_your_own(tmp_path: Path, example: Any) -> None:
    from vsform.tune.spec import load_tuning

    assert load_tuning(write_tuning(tmp_path, sweep_base(metrics=["peak-speed"]))).cases[0].scenario.metrics == [
        "peak-speed"]
