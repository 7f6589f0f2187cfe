"""Parameter sweeps (vsform.sweep): plans, seeds, metrics, resumption after a kill, Dask = local."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import yaml
from conftest import triangle_dict

from vsform.errors import ScenarioError
from vsform.sweep import METRICS, Distribution, derived_seed, load_sweep, plan, recovery_time, run_sweep

ROOT = Path(__file__).resolve().parents[1]


def write_sweep(tmp_path: Path, duration: float = 2.0, **extra) -> Path:
    base = triangle_dict(duration=duration, sample_period=0.02, output_step=0.02,
                         perturbations=[{"time": 1.0, "robot": 1, "displacement": [0.6, -0.4]}])
    base.pop("integrator")
    spec = {
        "name": "mini",
        "base": base,
        "cases": {"coupled": {}, "leader_follower": {"leader_follower": {"offset": 0.3}}},
        "grid": {"network.delay": [0, 0.06], "network.loss": [0.0, 0.3]},
        "repeats": 2,
        "seed": 11,
        "metrics": {"baseline_window": 0.5},
    }
    spec.update(extra)
    path = tmp_path / "sweep.yaml"
    path.write_text(yaml.safe_dump(spec, sort_keys=False))
    return path


def test_plan_crosses_cases_grid_samples_and_repeats(tmp_path):
    path = write_sweep(tmp_path, samples={"n": 3, "keys": {"network.jitter": {"uniform": [0, 0.01]}}})
    sweep, base, source = load_sweep(path)
    specs = plan(sweep, base, source)
    assert len(specs) == 2 * 4 * 3 * 2
    assert len({s.run_id for s in specs}) == len(specs)
    assert [s.index for s in specs] == list(range(len(specs)))
    # common random numbers: repeat r has the same derived seed at every point
    assert {s.seed for s in specs if s.repeat == 0} == {derived_seed(11, 0)}
    assert derived_seed(11, 0) != derived_seed(11, 1) != derived_seed(12, 1)
    jitters = sorted({dict(s.values)["network.jitter"] for s in specs})
    assert len(jitters) == 3 and all(0 <= j < 0.01 for j in jitters)
    again = plan(*load_sweep(path))
    assert [s.run_id for s in again] == [s.run_id for s in specs]  # stable: a restart finds its runs
    assert specs[0].overrides[-1] == f"seed={specs[0].seed}"


def test_distributions_draw_within_their_ranges():
    rng = np.random.default_rng(0)
    assert all(1e-3 <= Distribution(loguniform=(1e-3, 1.0)).draw(rng) < 1.0 for _ in range(50))
    assert {Distribution(integers=(2, 4)).draw(rng) for _ in range(200)} == {2, 3, 4}
    assert Distribution(choice=["a"]).draw(rng) == "a"
    with pytest.raises(ValueError, match="exactly one"):
        Distribution(uniform=(0, 1), normal=(0, 1))


def test_bad_sweeps_name_the_field_and_the_run(tmp_path):
    path = write_sweep(tmp_path, gird={"duration": [1]})
    with pytest.raises(ScenarioError, match=r"gird: unknown key \(did you mean 'grid'\?\)"):
        load_sweep(path)
    path = write_sweep(tmp_path, grid={"network.delay": [0, -1]})
    with pytest.raises(ScenarioError, match=r"run 3 of the sweep \(case coupled, network.delay=-1.*network.delay"):
        plan(*load_sweep(path))


def test_recovery_time_of_an_exponential():
    t = np.linspace(0, 10, 10001)
    s = np.where(t < 2, 0.5, 0.5 + 4.0 * np.exp(-1.3 * np.clip(t - 2, 0, None)))
    assert recovery_time(t, s, 2.0, 0.5, 0.05) == pytest.approx(np.log(20) / 1.3, abs=2e-3)
    assert recovery_time(t, np.full_like(t, 0.5), 2.0, 0.5, 0.05) == 0.0
    assert recovery_time(t, 0.5 + t, 2.0, 0.5, 0.05) == np.inf


def test_a_sweep_killed_midway_and_restarted_gives_the_same_table(tmp_path):
    path = write_sweep(tmp_path, duration=3.0)
    whole = run_sweep(path, tmp_path / "whole", workers=1)
    assert whole.ran == whole.total == 16 and whole.diverged == 0
    out = tmp_path / "cut"
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    proc = subprocess.Popen([sys.executable, "-m", "vsform.cli", "sweep", str(path), "--out", str(out),
                             "--workers", "1"], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    runs = out / "runs"
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline and proc.poll() is None:
        if runs.is_dir() and len(list(runs.glob("*.json"))) >= 3:
            break
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done = len(list(runs.glob("*.json")))
    assert 3 <= done < 16, f"the kill came too late: {done} runs were done"
    again = run_sweep(path, out, workers=1)
    assert again.skipped == done and again.ran == 16 - done
    assert (out / "table.csv").read_bytes() == (tmp_path / "whole" / "table.csv").read_bytes()
    assert_same_parquet(out / "table.parquet", tmp_path / "whole" / "table.parquet")


def assert_same_parquet(a: Path, b: Path) -> None:
    ta, tb = pq.read_table(a), pq.read_table(b)
    assert ta.schema.equals(tb.schema)
    np.testing.assert_equal(ta.to_pydict(), tb.to_pydict())  # NaN equal to NaN (not so for Table.equals)


def test_the_pool_and_dask_give_the_same_table_as_one_process(tmp_path):
    distributed = pytest.importorskip("distributed")
    path = write_sweep(tmp_path, repeats=1)
    serial = run_sweep(path, tmp_path / "serial", workers=1)
    pool = run_sweep(path, tmp_path / "pool", workers=2)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False, protocol="tcp",
                                  host="127.0.0.1", dashboard_address=None) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        dask = run_sweep(path, tmp_path / "dask", dask=cluster.scheduler_address)
    ref = (tmp_path / "serial" / "table.csv").read_bytes()
    assert (tmp_path / "pool" / "table.csv").read_bytes() == ref
    assert (tmp_path / "dask" / "table.csv").read_bytes() == ref
    assert_same_parquet(tmp_path / "dask" / "table.parquet", tmp_path / "serial" / "table.parquet")
    assert serial.ran == pool.ran == dask.ran == 8
    rows = serial.rows
    # the table says something: LF and coupled differ, and a lossy link loses messages
    lossy = [r for r in rows if r["network.loss"] == 0.3]
    assert all(0.1 < r["net_loss_rate"] < 0.5 for r in lossy)
    assert all(r["net_loss_rate"] == 0.0 for r in rows if r["network.loss"] == 0.0)
    assert {r["case"] for r in rows} == {"coupled", "leader_follower"}


def test_a_changed_sweep_does_not_reuse_old_runs(tmp_path):
    path = write_sweep(tmp_path, repeats=1, grid={"network.delay": [0]})
    run_sweep(path, tmp_path / "out", workers=1)
    path = write_sweep(tmp_path, repeats=1, grid={"network.delay": [0.02]}, seed=5)
    with pytest.raises(ScenarioError, match="different sweep"):
        run_sweep(path, tmp_path / "out", workers=1)
    res = run_sweep(path, tmp_path / "out", workers=1, force=True)
    assert res.ran == 2 and res.skipped == 0


# ---------------------------------------------------------------------------------------------------
# Batched ensembles of the fixed-step engine (the sweep's `engine` key).


def engine_base(duration: float = 2.0) -> dict:
    """The triangle without network or sampling: a scenario the fixed-step engine implements."""
    base = triangle_dict(duration=duration, output_step=0.05,
                         perturbations=[{"time": 1.0, "robot": 1, "displacement": [0.6, -0.4]}])
    base.pop("integrator")
    return base


def write_engine_sweep(tmp_path: Path, name: str, engine: dict | None, **extra) -> Path:
    spec = {
        "name": name,
        "base": engine_base(),
        "cases": {"coupled": {}, "tracking_only": {"tracking_only": True}, "dynamic": {"law": "dynamic"}},
        "grid": {"robots[1].gains.c_x": [0.8, 2.5], "perturbations[1].robot": [1, 3]},
        "samples": {"n": 2, "keys": {"graph.edges[1].ct_x": {"uniform": [0.5, 3.0]}}},
        "seed": 4,
        "metrics": {"baseline_window": 0.5},
    }
    if engine is not None:
        spec["engine"] = engine
    spec.update(extra)
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(spec, sort_keys=False))
    return path


def test_a_batched_sweep_equals_the_engine_run_by_run(tmp_path):
    """Every row of a sweep in ensembles (two structures, batches of up to 5) is what engine.run and
    run_metrics give for that run alone, exactly; and the Recorded arrays are the Result's."""
    from vsform.config.load import scenario_from_dict
    from vsform.engine import EngineOptions, run
    from vsform.sweep import batches, ensemble_recorded, route, run_metrics, table_columns

    path = write_engine_sweep(tmp_path, "batched", {"kind": "ensemble", "step": 0.01, "batch": 5})
    sweep, base, source = load_sweep(path)
    specs = plan(sweep, base, source)
    units = batches(specs, route(sweep, base, source, specs), sweep.engine, workers=1)
    assert sorted(len(u) for u, _ in units) == [4, 4, 4, 4, 4, 4]  # 16 kinematic (2 cases) in 4, 8 dynamic in 2
    assert sorted(s.index for u, _ in units for s in u) == list(range(24))
    res = run_sweep(path, tmp_path / "out", workers=1)
    assert res.ran == 24 and res.diverged == 0
    assert ("engine", "str") in table_columns(specs, engine=True)
    opt = EngineOptions(step=0.01)
    for spec, row in zip(specs, res.rows, strict=True):
        sc = scenario_from_dict(base, source, spec.overrides)
        alone = run(sc, opt)
        want = run_metrics(alone, sweep.metrics)
        np.testing.assert_equal({k: row[k] for k in want}, want)
        assert row["engine"] == "fixed" and row["status"] == "ok"
        if spec.index % 7 == 0:
            (rec,) = ensemble_recorded([sc], opt)
            for name in ("t", "pose", "place", "error"):
                np.testing.assert_array_equal(getattr(rec, name), getattr(alone, name))
    # The runs differ, except that tracking only ignores the sampled coupling gain (its two samples agree).
    peaks = {(r["case"], r["robots[1].gains.c_x"], r["perturbations[1].robot"]): set() for r in res.rows}
    for r in res.rows:
        peaks[(r["case"], r["robots[1].gains.c_x"], r["perturbations[1].robot"])].add(r["I_peak"])
    assert {k: len(v) for k, v in peaks.items()} == {k: 1 if k[0] == "tracking_only" else 2 for k in peaks}
    assert len(set().union(*peaks.values())) == 20


def test_batches_ship_through_the_pool_and_dask(tmp_path):
    distributed = pytest.importorskip("distributed")
    path = write_engine_sweep(tmp_path, "ship", {"kind": "ensemble", "step": 0.025},
                              cases={"coupled": {}, "dynamic": {"law": "dynamic"}}, samples=None)
    serial = run_sweep(path, tmp_path / "serial", workers=1)
    pool = run_sweep(path, tmp_path / "pool", workers=2)  # two structures, each in 2 batches
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False, protocol="tcp",
                                  host="127.0.0.1", dashboard_address=None) as cluster:
        dask = run_sweep(path, tmp_path / "dask", dask=cluster.scheduler_address, workers=2)
    ref = (tmp_path / "serial" / "table.csv").read_bytes()
    assert (tmp_path / "pool" / "table.csv").read_bytes() == ref
    assert (tmp_path / "dask" / "table.csv").read_bytes() == ref
    assert serial.ran == pool.ran == dask.ran == 8


def test_auto_batches_what_the_engine_implements_and_nothing_without_a_step(tmp_path):
    from vsform.sweep import fingerprint

    cases = {"coupled": {}, "networked": {"sample_period": 0.02, "network": {"delay": 0.04}}}
    grid = {"robots[1].gains.c_x": [0.8, 2.5]}
    auto = run_sweep(write_engine_sweep(tmp_path, "auto", {"step": 0.01}, cases=cases, grid=grid, samples=None),
                     tmp_path / "auto", workers=1)
    assert [(r["case"], r["engine"]) for r in auto.rows] == [("coupled", "fixed")] * 2 + [("networked", "adaptive")] * 2
    adaptive = run_sweep(write_engine_sweep(tmp_path, "adaptive", {"kind": "adaptive", "step": 0.01}, cases=cases,
                                            grid=grid, samples=None), tmp_path / "adaptive", workers=1)
    assert "engine" not in adaptive.rows[0]  # kind adaptive: the step is not used, no column
    for a, b in zip(auto.rows[2:], adaptive.rows[2:], strict=True):  # the runs auto left to simulate: the same
        assert {k: a[k] for k in METRICS} == pytest.approx({k: b[k] for k in METRICS}, nan_ok=True, rel=0, abs=0)
    for a, b in zip(auto.rows[:2], adaptive.rows[:2], strict=True):  # fixed step vs adaptive: integration error
        assert a["I_peak"] == pytest.approx(b["I_peak"], rel=1e-5)
        assert a["I_peak"] != b["I_peak"]
    # No step: no fixed-step run, no engine column, and the fingerprint of a sweep without the key.
    (tmp_path / "a").mkdir()
    plain = write_engine_sweep(tmp_path / "a", "same", None, cases=cases, grid=grid, samples=None)
    stated = write_engine_sweep(tmp_path, "same", {"kind": "auto"}, cases=cases, grid=grid, samples=None)
    res = run_sweep(stated, tmp_path / "stated", workers=1)
    assert "engine" not in res.rows[0]
    assert fingerprint(*load_sweep(plain)[:2]) == fingerprint(*load_sweep(stated)[:2])
    rec = json.loads(next((tmp_path / "stated" / "runs").glob("*.json")).read_text())
    assert rec["engine"] == "adaptive"


def test_ensemble_sweeps_refuse_what_does_not_fit(tmp_path):
    cases = {"coupled": {}, "networked": {"sample_period": 0.02, "network": {"delay": 0.04}}}
    path = write_engine_sweep(tmp_path, "bad", {"kind": "ensemble", "step": 0.01}, cases=cases, samples=None)
    with pytest.raises(ScenarioError, match=r"run 5 of the sweep \(case networked.*sample_period \(and network\): "
                                            r"the fixed-step engine does not implement"):
        run_sweep(path, tmp_path / "bad", workers=1)
    assert not (tmp_path / "bad").exists()  # refused before anything ran
    path = write_engine_sweep(tmp_path, "step", {"step": 0.03}, samples=None)
    with pytest.raises(ScenarioError, match=r"run 1 of the sweep.*engine.step: the duration 2 s is not a multiple"):
        run_sweep(path, tmp_path / "step", workers=1)
    path = write_engine_sweep(tmp_path, "nostep", {"kind": "ensemble"})
    with pytest.raises(ScenarioError, match=r"engine.*step: required with kind: ensemble"):
        load_sweep(path)


def test_batches_are_balanced_bounded_and_in_plan_order():
    from vsform.sweep import BATCH_BYTES, EngineSpec, Route, RunSpec, batches

    def spec(k: int) -> RunSpec:
        return RunSpec(k, f"r{k}", None, (), 0, 0, ())

    specs = [spec(k) for k in range(23)]
    routes = [Route(None) if k % 5 == 4 else Route(("s", k % 2), 1000) for k in range(23)]
    for batch, workers in [(None, 1), (4, 1), (4, 3), (100, 8), (1, 2)]:
        units = batches(specs, routes, EngineSpec(step=0.01, batch=batch), workers)
        assert sorted(s.index for u, _ in units for s in u) == list(range(23))  # each run once
        assert [u[0].index for u, _ in units] == sorted(u[0].index for u, _ in units)
        for u, rs in units:
            if rs[0].structure is None:
                assert len(u) == 1
            else:
                assert len({r.structure for r in rs}) == 1 and len(u) <= (batch or 256)
        fixed = [len(u) for u, rs in units if rs[0].structure is not None]
        for key in (("s", 0), ("s", 1)):
            sizes = [len(u) for u, rs in units if rs[0].structure == key]
            assert max(sizes) - min(sizes) <= 1 and len(sizes) >= min(workers, sum(sizes))
        assert sum(fixed) == 19
    big = [Route(("s",), BATCH_BYTES // 3) for _ in range(7)]
    assert sorted(len(u) for u, _ in batches(specs[:7], big, EngineSpec(step=0.01), 1)) == [2, 2, 3]  # memory bound


def test_a_batched_sweep_killed_midway_and_restarted_gives_the_same_table(tmp_path):
    """Batches of 2 (records written as each batch ends), killed after a few; the restart runs the rest
    in other batches, and the table is byte for byte that of the sweep run whole in large batches."""
    base = engine_base(duration=10.0)
    common = {"name": "cut", "base": base, "grid": {"robots[1].gains.c_x": [0.8, 1.2, 1.6, 2.0, 2.4],
                                                    "graph.edges[1].ct_x": [0.5, 1.5, 2.5, 3.5]},
              "metrics": {"baseline_window": 0.5}}
    whole_path = tmp_path / "whole.yaml"
    whole_path.write_text(yaml.safe_dump({**common, "engine": {"kind": "ensemble", "step": 0.002}}))
    cut_path = tmp_path / "cut.yaml"
    cut_path.write_text(yaml.safe_dump({**common, "engine": {"kind": "ensemble", "step": 0.002, "batch": 2}}))
    whole = run_sweep(whole_path, tmp_path / "whole", workers=1)
    assert whole.ran == whole.total == 20 and whole.diverged == 0
    out = tmp_path / "cut"
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    proc = subprocess.Popen([sys.executable, "-m", "vsform.cli", "sweep", str(cut_path), "--out", str(out),
                             "--workers", "1"], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    runs = out / "runs"
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline and proc.poll() is None:
        if runs.is_dir() and len(list(runs.glob("*.json"))) >= 2:
            break
        time.sleep(0.005)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done = len(list(runs.glob("*.json")))
    assert 2 <= done < 20, f"the kill came too late: {done} runs were done"
    again = run_sweep(cut_path, out, workers=1)
    assert again.skipped == done and again.ran == 20 - done
    assert (out / "table.csv").read_bytes() == (tmp_path / "whole" / "table.csv").read_bytes()
    assert_same_parquet(out / "table.parquet", tmp_path / "whole" / "table.parquet")


def test_a_member_that_diverges_does_not_take_its_batch_with_it(tmp_path):
    """One batch of 4; in two runs the desired speed vanishes at t = 2 s: those rows are 'diverged' (NaN),
    the other two are what engine.run gives alone."""
    from vsform.config.load import scenario_from_dict
    from vsform.engine import EngineOptions, run
    from vsform.sweep import run_metrics

    base = engine_base(duration=4.0)
    base["robots"] = [{**r, "place": [0, 0]} for r in base["robots"]]
    spec = {"name": "vanish", "base": base, "grid": {"reference.v": [1.3, "1 - 0.5*t"],
                                                     "robots[1].gains.c_x": [1.0, 2.0]},
            "engine": {"kind": "ensemble", "step": 0.01}}
    path = tmp_path / "vanish.yaml"
    path.write_text(yaml.safe_dump(spec))
    res = run_sweep(path, tmp_path / "out", workers=1)
    assert [r["status"] for r in res.rows] == ["ok", "ok", "diverged", "diverged"] and res.diverged == 2
    assert all(np.isnan(r["I_peak"]) for r in res.rows[2:])
    sweep, base_data, source = load_sweep(path)
    for s, row in zip(plan(sweep, base_data, source)[:2], res.rows[:2], strict=True):
        want = run_metrics(run(scenario_from_dict(base_data, source, s.overrides), EngineOptions(step=0.01)),
                           sweep.metrics)
        np.testing.assert_equal({k: row[k] for k in want}, want)
    errors = [json.loads(p.read_text())["error"] for p in (tmp_path / "out" / "runs").glob("*.json")]
    assert sum("vanishes at t = 2" in (e or "") for e in errors) == 2


def test_workers_build_the_scenarios_the_planner_did_not_ship(tmp_path, monkeypatch):
    import vsform.sweep as sweep_module

    path = write_engine_sweep(tmp_path, "ship", {"kind": "ensemble", "step": 0.025}, samples=None,
                              cases={"coupled": {}})
    shipped = run_sweep(path, tmp_path / "shipped", workers=1)
    monkeypatch.setattr(sweep_module.planning, "SHIP_BYTES", 1)  # the first run's scenario only: its batch rebuilds all
    sweep, base, source = load_sweep(path)
    routes = sweep_module.route(sweep, base, source, plan(sweep, base, source))
    assert [bool(r.scenario) for r in routes] == [True, False, False, False]
    built = run_sweep(path, tmp_path / "built", workers=1)
    assert built.ran == shipped.ran == 4
    assert (tmp_path / "built" / "table.csv").read_bytes() == (tmp_path / "shipped" / "table.csv").read_bytes()


def test_report_run_reproduces_its_row(tmp_path):
    """--report-run rebuilds a run from the plan: its re-simulation has the row's metrics exactly."""
    import csv

    from vsform.result import formation_index, load_result
    from vsform.sweep import report_runs, run_sweep

    base = Path(__file__).resolve().parents[1] / "scenarios" / "experiment-coupled.yaml"
    (tmp_path / "base.yaml").write_text(base.read_text())
    (tmp_path / "sweep.yaml").write_text(
        "name: tiny\nbase: base.yaml\nset: {duration: 36}\ngrid:\n  graph.coupling.ct_x: [1, 2.5]\n"
    )
    res = run_sweep(tmp_path / "sweep.yaml", tmp_path / "out", workers=1)
    rows = list(csv.DictReader(res.table_csv.open()))
    row = rows[1]
    (page,) = report_runs(tmp_path / "sweep.yaml", tmp_path / "out", [row["run_id"]])
    assert page.name == "report.html" and page.stat().st_size > 100_000
    again = load_result(page.parent / "result.nc")
    assert float(row["I_peak"]) == formation_index(again)[again.t >= 30.0].max()
    with pytest.raises(ScenarioError, match="no run 'nope'"):
        report_runs(tmp_path / "sweep.yaml", tmp_path / "out", ["nope"])


# ---------------------------------------------------------------------------------------------------
# Review fixes: metrics.after within every run's duration, numbers YAML 1.1 reads as text, numbering.


def test_metrics_after_past_the_duration_is_refused_before_any_run(tmp_path):
    from typer.testing import CliRunner

    from vsform.cli import app
    from vsform.sweep import describe_plan

    path = write_sweep(tmp_path, duration=2.0, metrics={"after": 30})
    message = f"{path}: metrics.after: expected a time within the duration 2 s; got 30"
    for call in (lambda: run_sweep(path, tmp_path / "out", workers=1), lambda: describe_plan(path)):
        with pytest.raises(ScenarioError) as err:
            call()
        assert str(err.value) == message
    assert not (tmp_path / "out").exists()  # refused before anything was written
    for args in (["--dry-run"], ["--out", str(tmp_path / "cli"), "--workers", "1"]):
        r = CliRunner().invoke(app, ["sweep", str(path), *args])
        assert r.exit_code == 2 and "metrics.after: expected a time within the duration 2 s; got 30" in r.output
        assert "Traceback" not in r.output
    assert not (tmp_path / "cli").exists()
    # Each run's own duration, after its overrides: the grid shortens runs 3 and 4 (of 4) to 1.2 s.
    path = write_sweep(tmp_path, duration=2.0, metrics={"after": 1.5}, cases={}, repeats=1,
                       grid={"duration": [2.0, 1.2], "network.delay": [0, 0.06]})
    with pytest.raises(ScenarioError, match=r"metrics.after: expected a time within the duration 1.2 s of run 3 "
                                            r"\(duration=1.2, network.delay=0, repeat 1\); got 1.5$"):
        plan(*load_sweep(path), path=path)
    # The same check on the fixed-step engine's path (route), and an `after` at the end is accepted.
    eng = write_engine_sweep(tmp_path, "late", {"kind": "ensemble", "step": 0.01}, metrics={"after": 2.5})
    with pytest.raises(ScenarioError, match=r"late.yaml: metrics.after: expected a time within the duration 2 s"):
        run_sweep(eng, tmp_path / "late", workers=1)
    plan(*load_sweep(write_sweep(tmp_path, duration=2.0, metrics={"after": 2.0})))


def test_run_metrics_refuses_an_empty_window():
    from conftest import triangle

    from vsform.sim.run import simulate
    from vsform.sweep import MetricOptions, run_metrics

    result = simulate(triangle(duration=0.5))
    assert np.isfinite(run_metrics(result, MetricOptions(after=0.5))["I_peak"])  # the last sample alone
    with pytest.raises(ScenarioError, match=r"metrics.after: expected a time within the duration 0.5 s; got 3 "
                                            r"\(no output sample"):
        run_metrics(result, MetricOptions(after=3.0))


def test_coerce_number_reads_what_yaml_1_1_leaves_as_text():
    from vsform.sweep import coerce_number

    assert yaml.safe_load("[1.0e5, 1e-3]") == ["1.0e5", "1e-3"]  # the trap: PyYAML's floats
    for text, number in [("1.0e5", 1e5), ("1e-3", 1e-3), ("-2.5E+2", -250.0), (".5", 0.5), ("3.", 3.0),
                         (" 1e5 ", 1e5)]:
        assert coerce_number(text) == number and isinstance(coerce_number(text), float)
    for same in ["3", "inf", "nan", "1_000.0", "1e999", "1 - 0.5*t", "e5", "robot 1", "", 7, None, [1.0]]:
        assert coerce_number(same) is same


def test_numbers_as_text_become_numeric_columns_and_runs_count_from_one(tmp_path):
    from vsform.sweep import describe_plan

    base = engine_base(duration=1.5)
    spec = {"name": "text", "base": base, "grid": {"robots[1].gains.c_x": [0.8, "2.5e0"]},
            "samples": {"n": 1, "keys": {"graph.edges[1].ct_x": {"choice": ["1.5e0"]}}}, "repeats": 2, "seed": 3,
            "metrics": {"baseline_window": 0.5}}
    path = tmp_path / "text.yaml"
    path.write_text(yaml.safe_dump(spec, sort_keys=False))
    assert yaml.safe_load(path.read_text())["grid"]["robots[1].gains.c_x"] == [0.8, "2.5e0"]  # text to PyYAML
    sweep, base_data, source = load_sweep(path)
    assert sweep.grid["robots[1].gains.c_x"] == [0.8, 2.5]
    specs = plan(sweep, base_data, source)
    assert "robots[1].gains.c_x=2.5" in specs[2].overrides and "graph.edges[1].ct_x=1.5" in specs[2].overrides
    res = run_sweep(path, tmp_path / "out", workers=1)
    text = (tmp_path / "out" / "table.csv").read_text()
    assert '"' not in text
    schema = pq.read_table(tmp_path / "out" / "table.parquet").schema
    assert str(schema.field("robots[1].gains.c_x").type) == "double"
    assert str(schema.field("graph.edges[1].ct_x").type) == "double"
    assert [r["robots[1].gains.c_x"] for r in res.rows] == [0.8, 0.8, 2.5, 2.5]
    # run and repeat numbered from 1, as --dry-run and the messages do; seeds of repeat r: derived_seed(r - 1)
    assert [(r["run"], r["repeat"]) for r in res.rows] == [(1, 1), (2, 2), (3, 1), (4, 2)]
    assert all(r["seed"] == derived_seed(3, r["repeat"] - 1) for r in res.rows)
    listing = describe_plan(path).splitlines()
    for r in res.rows:
        assert any(line.split()[:2] == [str(r["run"]), r["run_id"]] and f"repeat {r['repeat']}" in line
                   for line in listing)
    # the run files keep their 0-based plan positions (so a sweep begun before resumes into the same table)
    rec = json.loads((tmp_path / "out" / "runs" / f"{res.rows[3]['run_id']}.json").read_text())
    assert (rec["run"], rec["repeat"]) == (3, 1)


def test_pool_workers_share_the_cores_between_their_engines():
    """Each of w pool workers runs its fixed-step engine on cpu_count // w threads (not every core each);
    in one process the engine takes all of them."""
    import os

    from vsform.sweep.execute import engine_options
    from vsform.sweep.spec import EngineSpec

    spec = EngineSpec(step=0.01)
    assert engine_options(spec).threads is None
    assert engine_options(spec, 2).threads == max(1, (os.cpu_count() or 1) // 2)
    assert engine_options(spec, 10_000).threads == 1
