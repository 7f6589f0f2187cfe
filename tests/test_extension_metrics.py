"""Run metrics of your own (issue 17 item 1): one function (vsform.views.metrics.user_metrics) computes a
scenario's registered metrics, and summary.json, the HTML report and sweep tables (adaptive and fixed-step
runs) show the same values; a metric that fails is one line naming it."""

from __future__ import annotations

import dataclasses
import json
import re
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import small_yaml, triangle_dict
from hypothesis import given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

import vsform
from vsform import registry
from vsform.cli import app
from vsform.config.load import load_scenario, scenario_from_dict
from vsform.errors import ScenarioError
from vsform.result import Result, load_result
from vsform.sim.run import simulate
from vsform.views.metrics import MetricError, metric_block, user_metrics


class PeakSpeed(vsform.Metric):
    unit = "m/s"
    description = "the largest speed any robot reached"

    def __call__(self, result: Result) -> float:
        return float(np.max(np.abs(result.velocity[..., 0])))


class FinalSpread(vsform.Metric):
    unit = "m"
    description = "the largest distance between two robots at the end"

    def __call__(self, result: Result) -> np.float64:  # a numpy scalar is one number too
        p = result.pose[-1, :, :2]
        return np.max(np.linalg.norm(p[:, None] - p[None], axis=-1))


class Broken(vsform.Metric):
    def __call__(self, result: Result) -> float:
        return 1.0 / 0.0


class Returns(vsform.Metric):
    def __init__(self, value: object = None) -> None:
        self.value = value

    def __call__(self, result: Result) -> object:
        return self.value


KEYS = {"t-peak-speed": PeakSpeed, "t-final-spread": FinalSpread, "t-broken": Broken}


@pytest.fixture(autouse=True)
def metrics_registered():
    for key, factory in KEYS.items():
        vsform.register(registry.METRICS, key, factory, replace=True)
    yield
    for key in KEYS:
        registry.unregister(registry.METRICS, key)


SMALL = small_yaml("metrics-small", 3, perturbed=False)


def write_scenario(tmp_path: Path, metrics: list[str]) -> Path:
    path = tmp_path / "small.yaml"
    path.write_text(SMALL + f"metrics: {json.dumps(metrics)}\n")
    return path


def invoke(*args: object):
    return CliRunner().invoke(app, [str(a) for a in args])


def _report_values(text: str) -> dict[str, float]:
    return {k: float(v) for k, v in re.findall(r"data-metric='([^']+)' data-value='([^']+)'", text)}


# ------------------------------------------------------------------------------------------ vsform run
def test_summary_json_and_the_report_show_the_values_of_the_metric_on_the_result(tmp_path):
    path = write_scenario(tmp_path, ["t-peak-speed", "t-final-spread"])
    res = invoke("run", path, "-o", tmp_path / "o", "--no-figures", "--report")
    assert res.exit_code == 0, res.output
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    result = load_result(tmp_path / "o" / "result.nc")
    want = {"t-peak-speed": PeakSpeed()(result), "t-final-spread": float(FinalSpread()(result))}
    assert summary["metrics"] == {
        "t-peak-speed": {"value": want["t-peak-speed"], "unit": "m/s",
                         "description": "the largest speed any robot reached"},
        "t-final-spread": {"value": want["t-final-spread"], "unit": "m",
                           "description": "the largest distance between two robots at the end"},
    }
    # the same as on the run in this process (result.nc keeps the float64 arrays exactly)
    assert user_metrics(simulate(load_scenario(path))) == want
    page = (tmp_path / "o" / "report.html").read_text()
    assert _report_values(page) == want
    assert "<h2>Run metrics</h2>" in page and "m/s" in page and "the largest speed any robot reached" in page
    # the summary's own numbers are still listed, the block is not flattened into them
    assert "formation_index.peak" in page and "t-peak-speed.value" not in page


def test_a_run_without_metrics_has_an_empty_block_and_no_table(tmp_path):
    path = write_scenario(tmp_path, [])
    res = invoke("run", path, "-o", tmp_path / "o", "--no-figures", "--report")
    assert res.exit_code == 0, res.output
    assert json.loads((tmp_path / "o" / "summary.json").read_text())["metrics"] == {}
    page = (tmp_path / "o" / "report.html").read_text()
    assert "Run metrics" not in page and "formation_index.peak" in page


def test_the_report_reads_the_block_of_its_summary(tmp_path):
    """`vsform report DIR` in a process where the metric is not registered shows the values written
    (computed once, by the process that ran)."""
    path = write_scenario(tmp_path, ["t-peak-speed"])
    assert invoke("run", path, "-o", tmp_path / "o", "--no-figures").exit_code == 0
    value = json.loads((tmp_path / "o" / "summary.json").read_text())["metrics"]["t-peak-speed"]["value"]
    registry.unregister(registry.METRICS, "t-peak-speed")
    res = invoke("report", tmp_path / "o")
    assert res.exit_code == 0, res.output
    assert _report_values((tmp_path / "o" / "report.html").read_text()) == {"t-peak-speed": value}
    # without the summary it must compute them, and says the metric is not registered here
    (tmp_path / "o" / "summary.json").unlink()
    res = invoke("report", tmp_path / "o", "--force")
    assert res.exit_code == 2
    assert re.search(r"metrics\[1\][.a-z]*: no run metric is registered as 't-peak-speed'", res.output), res.output


def test_a_metric_that_raises_is_one_line_naming_it_and_the_run_is_not_lost(tmp_path):
    path = write_scenario(tmp_path, ["t-peak-speed", "t-broken"])
    res = invoke("run", path, "-o", tmp_path / "o", "--no-figures", "--report")
    assert res.exit_code == 2
    lines = [ln for ln in res.output.splitlines() if ln.startswith("error:")]
    assert lines == ["error: the run metric 't-broken' failed: ZeroDivisionError: float division by zero"], res.output
    assert "Traceback" not in res.output
    block = json.loads((tmp_path / "o" / "summary.json").read_text())["metrics"]
    assert block["t-broken"]["value"] is None and "ZeroDivisionError" in block["t-broken"]["error"]
    assert block["t-peak-speed"]["value"] > 0  # the metrics that work, and the run itself, are kept
    assert (tmp_path / "o" / "result.nc").exists()
    assert "ZeroDivisionError" in (tmp_path / "o" / "report.html").read_text()


@pytest.mark.parametrize(("value", "match"), [
    (float("nan"), r"'t-x' returned nan: a run metric is a finite number"),
    (float("inf"), r"'t-x' returned inf"),
    (None, r"'t-x' must return one number; got None"),
    ("3", r"'t-x' must return one number; got '3'"),
    (True, r"'t-x' must return one number; got True"),
    (np.array([1.0, 2.0]), r"'t-x' must return one number; got array"),
    (1 + 2j, r"must return one number"),
])
def test_a_value_that_is_not_one_finite_number_is_refused_by_name(value, match):
    result = simulate(scenario_from_dict(triangle_dict(duration=0.5)))
    with pytest.raises(MetricError, match=match) as info:
        user_metrics(result, metrics={"t-x": Returns(value)})
    assert info.value.key == "t-x" and "\n" not in str(info.value)


def test_numbers_of_any_numeric_type_are_accepted():
    result = simulate(scenario_from_dict(triangle_dict(duration=0.5)))
    for v in (3, np.int32(3), np.float32(3.0), np.array(3.0), 3.0):
        assert user_metrics(result, metrics={"t-x": Returns(v)}) == {"t-x": 3.0}


def test_an_unregistered_key_is_a_scenario_error_naming_the_field():
    sc = scenario_from_dict(triangle_dict(duration=0.5, metrics=["t-peak-speed"]))
    result = simulate(sc)
    registry.unregister(registry.METRICS, "t-peak-speed")
    with pytest.raises(ScenarioError, match=r"metrics\[1\][.a-z]*: no run metric is registered as 't-peak-speed'"):
        user_metrics(result)


def test_metric_errors_cross_a_process_pool_with_their_key():
    import pickle

    err = pickle.loads(pickle.dumps(MetricError("the run metric 'k' failed: X", "k")))
    assert isinstance(err, MetricError) and err.key == "k" and str(err) == "the run metric 'k' failed: X"


# ------------------------------------------------------------------------------------------ property
def _synthetic(velocity: np.ndarray, pose: np.ndarray, scenario: dict) -> Result:
    n_t, n = velocity.shape[:2]
    z3 = np.zeros((n_t, n, 3))
    return Result(t=np.arange(n_t, dtype=float), pose=pose, velocity=velocity, desired=z3,
                  desired_velocity=np.zeros((n_t, n, 2)), error=z3, place=np.zeros((n_t, n, 2)), force=None,
                  velocity_error=None, names=tuple(f"r{i}" for i in range(n)), law="kinematic", scenario=scenario)


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 6), st.integers(1, 5), st.data())
def test_the_value_is_the_metric_called_on_the_result(n_t, n, data):
    finite = st.floats(-1e6, 1e6, allow_nan=False)
    velocity = np.array(data.draw(st.lists(finite, min_size=n_t * n * 2, max_size=n_t * n * 2))).reshape(n_t, n, 2)
    pose = np.array(data.draw(st.lists(finite, min_size=n_t * n * 3, max_size=n_t * n * 3))).reshape(n_t, n, 3)
    keys = data.draw(st.lists(st.sampled_from(["t-peak-speed", "t-final-spread"]), unique=True))
    result = _synthetic(velocity, pose, {"metrics": keys})
    direct = {k: float(KEYS[k]()(result)) for k in keys}
    assert user_metrics(result) == direct
    assert {k: b["value"] for k, b in metric_block(result).items()} == direct
    assert list(user_metrics(result)) == keys  # in the scenario's order


# ------------------------------------------------------------------------------------------ sweeps
def _sweep(tmp_path: Path, name: str, base: dict, **extra) -> Path:
    spec = {"name": name, "base": base, "grid": {"robots[1].gains.c_x": [0.8, 2.5]}, "seed": 3, **extra}
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(spec, sort_keys=False))
    return path


def _engine_base(law: str = "kinematic", **extra) -> dict:
    base = triangle_dict(law, duration=1.0, output_step=0.05, **extra)
    base.pop("integrator")
    return base


def test_a_sweep_table_has_a_column_per_metric_with_the_values_of_the_runs(tmp_path):
    from vsform.sweep import load_sweep, plan, run_sweep
    from vsform.sweep.planning import scenario_of
    from vsform.views.report import write_sweep_report
    from vsform.views.table import read_rows, read_table_roles

    base = triangle_dict(duration=1.0, output_step=0.05, metrics=["t-peak-speed", "t-final-spread"])
    path = _sweep(tmp_path, "adaptive", base)
    out = run_sweep(path, tmp_path / "out", workers=1)
    sweep, data, source = load_sweep(path)
    specs = plan(sweep, data, source)
    assert out.ran == 2
    for spec, row in zip(specs, out.rows, strict=True):
        result = simulate(scenario_of(spec, data, source))
        assert row["t-peak-speed"] == PeakSpeed()(result)
        assert row["t-final-spread"] == float(FinalSpread()(result))
    assert out.rows[0]["t-final-spread"] != out.rows[1]["t-final-spread"]  # the runs differ
    csv_rows = read_rows(tmp_path / "out" / "table.csv")
    assert [r["t-peak-speed"] for r in csv_rows] == [r["t-peak-speed"] for r in out.rows]
    params, metrics = read_table_roles(tmp_path / "out")
    assert params == ["robots[1].gains.c_x"] and metrics[-2:] == ["t-peak-speed", "t-final-spread"]
    page = write_sweep_report(tmp_path / "out" / "table.csv", tmp_path / "sweep.html").read_text()
    (shown,) = re.findall(r"metrics: ([^<]*)</p>", page)
    assert shown.split(", ")[-2:] == ["t-peak-speed", "t-final-spread"]


def test_the_fixed_step_engine_measures_the_metric_on_its_result(tmp_path):
    from vsform.engine import EngineOptions, run
    from vsform.sweep import load_sweep, plan, run_sweep
    from vsform.sweep.planning import scenario_of

    path = _sweep(tmp_path, "fixed", _engine_base(metrics=["t-peak-speed"]), engine={"kind": "ensemble", "step": 0.01})
    out = run_sweep(path, tmp_path / "out", workers=1)
    sweep, data, source = load_sweep(path)
    for spec, row in zip(plan(sweep, data, source), out.rows, strict=True):
        assert row["engine"] == "fixed" and row["status"] == "ok"
        alone = run(scenario_of(spec, data, source), EngineOptions(step=0.01))
        assert row["t-peak-speed"] == PeakSpeed()(alone)


def test_a_fixed_step_run_of_the_dynamic_law_needs_its_states():
    from vsform.engine import EngineOptions, Ensemble, run, run_ensemble
    from vsform.sweep import MetricOptions, ensemble_recorded, run_metrics

    sc = scenario_from_dict(_engine_base("dynamic", metrics=["t-peak-speed"]))
    opt = EngineOptions(step=0.01)
    (rec,) = ensemble_recorded([sc], opt)
    if rec.states is None:  # only the poses kept: refused by name, not a wrong number
        with pytest.raises(MetricError, match=r"'t-peak-speed' reads a whole Result.*engine.kind: adaptive"):
            run_metrics(rec, MetricOptions())
    states = run_ensemble(Ensemble.from_scenarios([sc]), opt).member(0)
    got = run_metrics(dataclasses.replace(rec, states=states), MetricOptions())
    assert got["t-peak-speed"] == PeakSpeed()(run(sc, opt))


def test_a_metric_named_as_a_builtin_column_is_refused(tmp_path):
    from vsform.sweep import load_sweep, plan, table_columns
    from vsform.views.table import registered_metric_columns

    vsform.register(registry.METRICS, "I_peak", PeakSpeed, replace=True)
    try:
        path = _sweep(tmp_path, "clash", triangle_dict(duration=1.0, metrics=["I_peak"]))
        sweep, data, source = load_sweep(path)
        with pytest.raises(ScenarioError, match="'I_peak' has the name of a column of vsform's own"):
            table_columns(plan(sweep, data, source), base=data)
        vsform.register(registry.METRICS, "duration", PeakSpeed, replace=True)  # a grid key of the sweep
        path = _sweep(tmp_path, "param", triangle_dict(duration=1.0, metrics=["duration"]), grid={"duration": [1, 2]})
        sweep, data, source = load_sweep(path)
        with pytest.raises(ScenarioError, match="'duration' has the name of a column of the sweep's table"):
            table_columns(plan(sweep, data, source), base=data)
    finally:
        registry.unregister(registry.METRICS, "I_peak")
        registry.unregister(registry.METRICS, "duration")
    assert registered_metric_columns({"metrics": ["a"]}, [["b", "a"], "c"]) == ["a", "b", "c"]


def test_metrics_set_by_the_sweep_add_their_columns(tmp_path):
    from vsform.sweep import load_sweep, plan, table_columns, table_roles

    path = _sweep(tmp_path, "set", triangle_dict(duration=1.0), set={"metrics": ["t-peak-speed"]})
    sweep, data, source = load_sweep(path)
    cols = table_columns(plan(sweep, data, source), base=data)
    assert cols[-1] == ("t-peak-speed", "float")
    assert table_roles(sweep, data)[1][-1] == "t-peak-speed"
