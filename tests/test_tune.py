"""`vsform tune`: problems with known optima (closed forms derived below), the hard Theorem-3.1 constraint,
the wheel limits of the e-puck, resume after a kill, batched against single runs, and bad tuning files.

Closed forms used (kinematic law (16), a virtual centre on a circle: v_vc = v, omega_vc = omega > 0 constant,
so col(omega_di) is persistently exciting and omega_di = omega for a rigid formation):

P1 (the issue's). One robot, heading error thetae(0) = th0, any trajectory: (16) gives
    d thetae/dt = -c thetae, omega - omega_d = c thetae, so over [0, T]
    J(c) = int thetae^2 + lam int (omega - omega_d)^2 = th0^2 (1 - exp(-2 c T)) (1/c + lam c) / 2,
    minimised (T -> inf) at c* = 1/sqrt(lam), J* = th0^2 sqrt(lam).
P2 (derived here). One robot at its place, heading exact (thetae = 0 stays 0), a lateral offset ye(0) = y0.
    With thetae = 0, (15)-(16) are exactly linear: d xe/dt = -a xe + b ye, d ye/dt = -omega xe with
    a = c^x, b = omega (1 + c^y). J(a) = int (xe^2 + ye^2) dt = z0' P z0 with A'P + PA = -I, which gives
    for z0 = (0, y0):  J(a) = y0^2 / (2 omega) ((b + omega) / a + a / b), minimised at
    a* = sqrt(b (b + omega)) = omega sqrt((1 + c^y)(2 + c^y))  -- an interior optimum without an effort
    term: a large c^x damps xe but starves ye, which only xe drives.
    Over cases omega_k (same y0, c^y): J_k(a) = y0^2/2 ((2 + c^y)/a + a / (omega_k^2 (1 + c^y))), so the mean
    is minimised at a* = sqrt(n (1 + c^y)(2 + c^y) / sum_k omega_k^-2), and the worst case is always the
    smallest omega_k (its J_k is larger for every a): a* = omega_min sqrt((1 + c^y)(2 + c^y)).
P3 (derived here). Two robots, c^theta = c each, one coupling k = c~^theta on their edge, headings
    (th0, -th0): (16) gives d Thetae/dt = -C^theta Thetae with the difference mode's rate mu = c + 2 k, so
    J = Thetae(0)' (C^-1 + lam C) Thetae(0) / 2 = th0^2 (1/mu + lam mu), minimised at k* = (1/sqrt(lam) - c)/2.
"""

from __future__ import annotations

import copy
import json
import math
import re
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import pytest
import typer
import yaml
from typer.testing import CliRunner

from vsform.build import build_system
from vsform.config.load import load_scenario, scenario_from_dict
from vsform.config.overrides import apply_overrides
from vsform.config.tune import FreeGain, Tuning
from vsform.core.conditions import check_system
from vsform.engine import EngineOptions
from vsform.engine import run as engine_run
from vsform.errors import ScenarioError
from vsform.sim.check import check
from vsform.sim.drive import wheel_speeds
from vsform.timebase import output_grid
from vsform.tune import Evaluator, Signals, term_value, tuned_data, tuning_from_dict
from vsform.tune import objective as objective_module
from vsform.tune.search import run_tuning
from vsform.tune.spec import load_tuning

pytest.importorskip("optuna")
pytest.importorskip("cmaes")

ROOT = Path(__file__).resolve().parents[1]


def circle(n: int = 1, omega: float = 0.5, v: float = 1.0, duration: float = 20.0, **extra: Any) -> dict:
    """Robots at places on a rigid formation around a centre on a circle (v, omega constant)."""
    places = [[0.0, 0.0]] if n == 1 else [[0.0, 0.4 * (i - (n - 1) / 2)] for i in range(n)]
    d = {"name": "circle", "duration": duration, "output_step": 0.01,
         "reference": {"type": "unicycle", "v": v, "omega": omega},
         "robots": [{"pose": [*p, 0.0], "place": p, "gains": {"c_x": 1.3, "c_y": 0.7, "c_theta": 0.4}}
                    for p in places]}
    d.update(extra)
    return d


def p1(lam: float = 0.25, th0: float = 1.0, **search: Any) -> dict:
    base = circle()
    base["robots"][0]["pose"][2] = -th0  # thetae(0) = theta_d(0) - theta(0) = th0
    return {"base": base, "gains": [{"gain": "c_theta", "bounds": [0.1, 20]}],
            "objective": {"terms": [{"type": "error_integral", "component": "heading"},
                                    {"type": "effort", "signal": "omega", "weight": lam}]},
            "search": {"trials": 81, "batch": 8, **search}}


def p2(c_y: float = 1.0, y0: float = 0.5, omega: float = 0.5, **search: Any) -> dict:
    base = circle(omega=omega, duration=40.0)
    base["robots"][0]["pose"] = [0.0, -y0, 0.0]  # theta_d(0) = 0: ye(0) = y0, xe(0) = thetae(0) = 0
    base["robots"][0]["gains"]["c_y"] = c_y
    return {"base": base, "gains": [{"gain": "c_x", "bounds": [0.1, 20]}],
            "objective": {"terms": [{"type": "error_integral", "component": "position"}]},
            "search": {"trials": 81, "batch": 8, **search}}


def j_p2(a: float, c_y: float, y0: float, omega: float) -> float:
    b = omega * (1 + c_y)
    return y0**2 / (2 * omega) * ((b + omega) / a + a / b)


def p3(c: float = 0.5, lam: float = 0.25, th0: float = 0.6, **search: Any) -> dict:
    base = circle(n=2, graph={"edges": [{"between": [1, 2], "ct_x": 0.8, "ct_y": 1.2, "ct_theta": 0.3}]})
    base["robots"][0]["pose"][2], base["robots"][1]["pose"][2] = -th0, th0
    for r in base["robots"]:
        r["gains"]["c_theta"] = c
    return {"base": base, "gains": [{"gain": "ct_theta", "edges": [[1, 2]], "bounds": [0.01, 10]}],
            "objective": {"terms": [{"type": "error_integral", "component": "heading"},
                                    {"type": "effort", "signal": "omega", "weight": lam}]},
            "search": {"trials": 81, "batch": 8, **search}}


# --------------------------------------------------------------------------------------- known optima
def test_p1_heading_gain_optimum_and_closed_form(tmp_path: Path) -> None:
    lam, th0, T = 0.25, 1.0, 20.0
    run = run_tuning(tuning_from_dict(p1(lam, th0)), tmp_path)
    h = 0.01
    for r in run.trials:  # J is the closed form to the trapezoid's error (2 c h)^2 / 12 (integrands ~ exp(-2 c t))
        c = float(r.values[0])
        exact = th0**2 * (1 - math.exp(-2 * c * T)) * (1 / c + lam * c) / 2
        assert abs(r.outcome.objective - exact) <= 1.5 * (2 * c * h) ** 2 / 12 * exact + 1e-9
    best = run.best
    assert best is not None
    assert abs(best.values[0] - 1 / math.sqrt(lam)) <= 0.01 * (1 / math.sqrt(lam))  # c* = 2 within 1 %
    assert best.outcome.objective <= th0**2 * math.sqrt(lam) * (1 + 2e-3)  # J* = 0.5 within 0.2 %


def test_p2_lateral_gain_optimum_and_closed_form(tmp_path: Path) -> None:
    c_y, y0, omega = 1.0, 0.5, 0.5
    run = run_tuning(tuning_from_dict(p2(c_y, y0, omega)), tmp_path)
    for r in run.trials:
        a = float(r.values[0])
        if 0.5 <= a <= 5:  # decays well within the 40 s; trapezoid error ~1e-5
            assert r.outcome.objective == pytest.approx(j_p2(a, c_y, y0, omega), rel=1e-4)
    a_star = omega * math.sqrt((1 + c_y) * (2 + c_y))
    assert run.best is not None
    assert run.best.values[0] == pytest.approx(a_star, rel=0.01)
    assert run.best.outcome.objective <= j_p2(a_star, c_y, y0, omega) * (1 + 2e-3)


def test_p3_coupling_optimum_per_edge(tmp_path: Path) -> None:
    c, lam, th0 = 0.5, 0.25, 0.6
    run = run_tuning(tuning_from_dict(p3(c, lam, th0)), tmp_path)
    k_star = (1 / math.sqrt(lam) - c) / 2
    for r in run.trials:
        mu = c + 2 * float(r.values[0])
        if mu <= 5:
            assert r.outcome.objective == pytest.approx(th0**2 * (1 / mu + lam * mu), rel=2e-3)
    assert run.best is not None
    assert run.best.values[0] == pytest.approx(k_star, rel=0.01)
    assert run.best.outcome.objective <= th0**2 * 2 * math.sqrt(lam) * (1 + 2e-3)


@pytest.mark.parametrize("aggregate", ["mean", "worst"])
def test_p2_robust_over_cases_mean_and_worst(tmp_path: Path, aggregate: str) -> None:
    c_y, y0, w1, w2 = 1.0, 0.5, 0.5, 1.0
    data = p2(c_y, y0, w1)
    data["cases"] = {"slow": {}, "fast": {"reference.omega": w2}}
    data["objective"]["aggregate"] = aggregate
    run = run_tuning(tuning_from_dict(data), tmp_path)
    k = (1 + c_y) * (2 + c_y)
    a_star = math.sqrt(2 * k / (w1**-2 + w2**-2)) if aggregate == "mean" else min(w1, w2) * math.sqrt(k)
    assert run.best is not None
    assert run.best.values[0] == pytest.approx(a_star, rel=0.01)
    r = run.best.outcome
    a = float(run.best.values[0])
    assert r.cases == pytest.approx((j_p2(a, c_y, y0, w1), j_p2(a, c_y, y0, w2)), rel=1e-4)
    assert r.objective == pytest.approx(np.mean(r.cases) if aggregate == "mean" else max(r.cases), rel=1e-12)


# ------------------------------------------------------------------------------------------ constraints
def triangle_tuning(**extra: Any) -> dict:
    """A triangle on a turning centre, per-robot and per-edge gains free (c_y down to Remark 4's -1)."""
    base = {
        "name": "tri", "duration": 12.0, "output_step": 0.05,
        "reference": {"type": "unicycle", "v": "1.3 + 0.2*cos(0.5*t)", "omega": "0.35*sin(0.7*t) + 0.1"},
        "robots": [
            {"pose": [-0.9, -0.8, 0.5], "place": [-1.5, -0.8], "gains": {"c_x": 1.7, "c_y": 2.3, "c_theta": 0.9}},
            {"pose": [1.6, -1.4, -0.4], "place": [1.4, -0.9], "gains": {"c_x": 2.1, "c_y": 1.3, "c_theta": 1.3}},
            {"pose": [0.4, 2.2, 0.2], "place": [0.1, 1.7], "gains": {"c_x": 1.2, "c_y": 3.1, "c_theta": 0.7}}],
        "graph": {"topology": "path", "coupling": {"ct_x": 2.5, "ct_y": 1.5, "ct_theta": 0.7}},
        "perturbations": [{"time": 6.0, "robot": 1, "displacement": [0.8, -0.6]}],
    }
    d = {"base": base,
         "gains": [{"gain": "c_x", "bounds": [0.05, 10]}, {"gain": "c_y", "bounds": [-0.9, 10], "log": False},
                   {"gain": "c_theta", "tie": "all", "bounds": [0.05, 5]},
                   {"gain": "ct_x", "bounds": [0.01, 10]},
                   {"gain": "ct_theta", "edges": [[2, 3]], "bounds": [0.01, 5]}],
         "objective": {"terms": [{"type": "index_integral", "window": [6, 12]}, {"type": "index_peak"},
                                 {"type": "effort", "signal": "v", "weight": 0.01}]},
         "search": {"trials": 17, "batch": 8}}
    d.update(extra)
    return d


def test_theorem_conditions_never_violated_by_a_simulated_candidate(tmp_path: Path, monkeypatch) -> None:
    """Every candidate that reaches the engine passes the full check of Theorem 3.1; one outside the region
    is rejected without being simulated; and every trial's scenario passes `vsform check`."""
    problem = tuning_from_dict(triangle_tuning())
    simulated: list[Any] = []
    real = objective_module.Evaluator.evaluate_systems

    def spy(self: Evaluator, candidates: Any) -> Any:
        simulated.extend(s for systems in candidates for s in systems)
        return real(self, candidates)

    monkeypatch.setattr(objective_module.Evaluator, "evaluate_systems", spy)
    run = run_tuning(problem, tmp_path)
    t = output_grid(12.0, 0.05)
    assert len(simulated) == len(run.trials) + 1  # the trials and the baseline
    for s in simulated:
        assert check_system(s, t).ok
    for r in run.trials[:6]:
        sc = load_dict_scenario(tuned_data(problem, r.values))
        assert check(sc).ok
        C = build_system(sc).matrices
        for M in (C.C_x, C.C_y, C.C_theta):  # couplings symmetric per edge
            assert abs(M - M.T).max() == 0
    ev = Evaluator(problem)
    bad = problem.start().copy()
    bad[3] = -0.5  # c^y_1 = -0.5: admissible by Remark 4 (c^y_i > -1)
    assert ev.evaluate([bad])[0].state == "complete"
    bad[3] = -1.5  # c^y_1 < -1: outside Remark 4
    bad[0] = -0.2  # c^x_1 < 0
    simulated.clear()
    out = ev.evaluate([bad])[0]
    assert out.state == "rejected" and not simulated
    assert "c^x_i > 0" in out.message and "c^y_i > -1" in out.message


def load_dict_scenario(data: dict) -> Any:
    return scenario_from_dict(data, "tuned")


def epuck_lateral(**search: Any) -> dict:
    """P2 at e-puck scale: the unconstrained optimum of c^x would drive the wheels past 1000 steps/s."""
    data = p2(c_y=1.0, y0=0.2, omega=0.25)
    base = data["base"]
    base["reference"]["v"] = 0.05
    base["duration"] = 60.0
    base["output_step"] = 0.02
    data["gains"] = [{"gain": "c_x", "bounds": [0.05, 20]}, {"gain": "c_y", "bounds": [0.05, 20]}]
    data["constraints"] = {"wheels": {"profile": "epuck", "max_saturated_share": 0.0}}
    data["search"] = {"trials": 49, "batch": 8, **search}
    return data


def test_wheel_limits_of_the_epuck_hold_for_the_tuned_gains(tmp_path: Path) -> None:
    problem = tuning_from_dict(epuck_lateral())
    run = run_tuning(problem, tmp_path)
    best = run.best
    assert best is not None and best.outcome.saturated_share == 0.0
    assert 0.8 < best.outcome.peak_wheel_ratio <= 1.0  # the constraint binds: the optimum sits at the limit
    feasible = [r for r in run.trials if r.outcome.state == "complete" and r.outcome.feasible]
    infeasible = [r for r in run.trials if r.outcome.state == "complete" and not r.outcome.feasible]
    assert infeasible, "the unconstrained optimum should saturate the wheels"
    assert all(r.outcome.peak_wheel_ratio <= 1.0 for r in feasible)
    assert all(r.told > max(f.outcome.objective for f in feasible if f.batch < r.batch) for r in infeasible
               if any(f.batch < r.batch for f in feasible))  # never told better than a feasible trial before it
    # independently: the tuned scenario, run by the engine, keeps both wheels of the e-puck within 2 pi rad/s
    sc = load_dict_scenario(tuned_data(problem, best.values))
    res = engine_run(sc, EngineOptions(step=0.01, output_step=0.02))
    right, left = wheel_speeds(res.velocity[..., 0], res.velocity[..., 1], 0.0205, 0.053)
    assert np.maximum(abs(right), abs(left)).max() <= 2 * math.pi * (1 + 1e-12)


# ------------------------------------------------------------------------------------- resume, batches
class KilledError(Exception):
    pass


def _names(problem: Any) -> list[str]:
    return [p.name for p in problem.parameters]


@pytest.mark.parametrize("sampler", ["cmaes", "tpe"])
def test_resume_after_a_kill_gives_the_same_trials(tmp_path: Path, sampler: str) -> None:
    data = p2()
    data["gains"].append({"gain": "c_y", "bounds": [0.1, 10]})
    data["search"] = {"trials": 33, "batch": 8, "sampler": sampler}
    problem = tuning_from_dict(data)
    whole = run_tuning(problem, tmp_path / "whole")

    def kill(p: Any) -> None:
        if p.done >= 17 and not p.replayed:
            raise KilledError

    with pytest.raises(KilledError):
        run_tuning(problem, tmp_path / "killed", progress=kill)
    with open(tmp_path / "killed" / "journal.jsonl", "a", encoding="utf-8") as f:
        f.write('{"kind": "batch", "index": 3, "trials": [{"numb')  # a kill in the middle of a write
    resumed = run_tuning(problem, tmp_path / "killed")
    assert resumed.evaluated == 33 - 17
    names = _names(problem)
    assert [r.to_dict(names) for r in resumed.trials] == [r.to_dict(names) for r in whole.trials]
    # more trials continue a finished run; another tuning in the same directory is refused
    more = run_tuning(problem, tmp_path / "killed", trials=41)
    assert more.evaluated == 8 and len(more.trials) == 41
    other = tuning_from_dict(p1(trials=9))
    with pytest.raises(ScenarioError, match="another tuning"):
        run_tuning(other, tmp_path / "killed")
    assert len(run_tuning(other, tmp_path / "killed", force=True).trials) == 9


def test_a_journal_from_another_optimiser_is_refused(tmp_path: Path) -> None:
    problem = tuning_from_dict(p1(trials=17))
    run_tuning(problem, tmp_path)
    path = tmp_path / "journal.jsonl"
    lines = path.read_text().splitlines()
    rec = json.loads(lines[3])
    rec["trials"][0]["params"]["c_theta[1]"] += 1e-9
    lines[3] = json.dumps(rec)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(ScenarioError, match="another optimiser"):
        run_tuning(problem, tmp_path)


@pytest.mark.parametrize("law", ["kinematic", "dynamic"])
def test_batched_evaluation_equals_single_runs(tmp_path: Path, law: str) -> None:
    data = triangle_tuning(cases={"push-1": {}, "push-3": {"perturbations[1].robot": 3}},
                           constraints={"wheels": {"profile": {"wheel_radius": 0.05, "axle_length": 0.3,
                                                                "max_wheel_speed": 60, "max_wheel_torque": 2.0}},
                                        "min_distance": 0.1})
    if law == "dynamic":  # the dynamic law (36): its gains, the force and torque, the torque limit
        data["base"]["law"] = "dynamic"
        data["gains"] += [{"gain": "c_vv", "bounds": [0.5, 10]}, {"gain": "c_omega", "tie": "all", "bounds": [0.5, 10]},
                          {"gain": "c_vx", "robots": [2], "bounds": [0.5, 10]}]
        data["objective"]["terms"] += [{"type": "effort", "signal": "force", "weight": 0.1},
                                       {"type": "effort", "signal": "torque", "window": [6, 12]}]
    problem = tuning_from_dict(data)
    ev = Evaluator(problem)
    rng = np.random.default_rng(7)
    lo, hi = problem.lows(), problem.highs()
    rows = lo + (hi - lo) * rng.uniform(0.1, 0.6, size=(5, problem.dimension))
    batch = ev.evaluate(rows)
    for row, got in zip(rows, batch, strict=True):
        alone = ev.evaluate([row])[0]
        assert got.state == alone.state == "complete"
        scale = max(1.0, abs(alone.objective))
        assert abs(got.objective - alone.objective) <= 1e-9 * scale
        assert np.allclose(got.terms, alone.terms, rtol=1e-9, atol=1e-12)
        # the same candidate as a scenario file, run alone by the engine and measured on its Result
        for k, case in enumerate(problem.cases):
            sc = load_dict_scenario(tuned_data(problem, row))
            sc = load_dict_scenario(apply_overrides(sc.to_dict(), case.overrides))
            res = engine_run(sc, problem.options)
            s = Signals.of_result(res)
            terms = [term_value(t, s, problem.after_of(case, getattr(t, "after", None)) if hasattr(t, "after")
                                else None) for t in problem.tuning.objective.terms]
            j = sum(t.weight * v for t, v in zip(problem.tuning.objective.terms, terms, strict=True))
            assert abs(j - got.cases[k]) <= 1e-9 * max(1.0, abs(j))


def test_decay_rate_term_is_the_slowest_robots_rate() -> None:
    """thetae_i(t) = thetae_i(0) exp(-c_i t) exactly under (16) without coupling: the term is -min_i c_i."""
    data = p1()
    base = data["base"]
    base["robots"].append(copy.deepcopy(base["robots"][0]))
    base["robots"][1]["place"] = [0.0, 0.5]
    base["robots"][1]["pose"] = [0.0, 0.5, -0.7]
    base["robots"][0]["gains"]["c_theta"], base["robots"][1]["gains"]["c_theta"] = 0.8, 0.45
    data["objective"] = {"terms": [{"type": "decay_rate", "signal": "heading_error", "window": [1, 15]}]}
    out = Evaluator(tuning_from_dict(data)).baseline()
    assert out.objective == pytest.approx(-0.45, rel=1e-6)


# ------------------------------------------------------------------------------------------- bad files
BAD = [
    (lambda d: d.update(gainz=[]), ["gainz", "unknown key", "did you mean 'gains'"]),
    (lambda d: d["gains"][0].update(bounds=[0, 5]), ["gains[1].bounds", "Theorem 3.1/3.2", "low > 0", "got 0"]),
    (lambda d: d["gains"].append({"gain": "c_y", "bounds": [-1.5, 2], "log": False}),
     ["gains[2].bounds", "c^y_i > -1", "got -1.5"]),
    (lambda d: d["gains"].append({"gain": "ct_x", "bounds": [0.1, 1]}), ["gains[2].gain", "no edge", "ct_x"]),
    (lambda d: d["gains"].append({"gain": "c_vx", "bounds": [0.1, 1]}), ["gains[2].gain", "dynamic law", "c_vx"]),
    (lambda d: d["gains"][0].update(robots=[4]), ["gains[1].robots[1]", "robot number in 1..1", "got 4"]),
    (lambda d: d["gains"][0].update(edges=[[1, 2]]), ["gains[1].edges", "per-robot gain"]),
    (lambda d: d["objective"]["terms"].append({"type": "index_peak"}),
     ["objective.terms[3].after", "no perturbation", "got null"]),
    (lambda d: d["objective"]["terms"].append({"type": "recovery", "after": 1}),
     ["objective.terms[3].type", "expected one of", "recovery_time"]),
    (lambda d: d["objective"]["terms"].append({"after": 1}), ["objective.terms[3]", "expected a 'type' key"]),
    (lambda d: d["objective"]["terms"].append({"type": "index_integral", "window": [5, 50]}),
     ["objective.terms[3].window", "within the run", "[5.0, 50.0]"]),
    (lambda d: d.update(cases={"lossy": {"sample_period": 0.01}}),
     ["cases.lossy", "sample_period", "fixed-step engine does not implement"]),
    (lambda d: d.update(engine={"step": 0.03}), ["engine.step", "not a multiple", "got step 0.03"]),
    (lambda d: d.update(engine={"step": 0.2, "output_step": 0.2}),
     ["engine.step", "stability", "c^theta_i", "got step 0.2"]),
    (lambda d: d.update(base="missing.yaml"), ["base:", "missing.yaml", "no such file"]),
    (lambda d: d["search"].update(sampler="nelder"), ["search.sampler", "expected one of", "nelder"]),
    (lambda d: d.update(constraints={"wheels": {"profile": "epuk"}}), ["constraints.wheels.profile", "epuck"]),
]


@pytest.mark.parametrize("change,expected", BAD)
def test_bad_tuning_files_get_clear_errors(tmp_path: Path, change: Any, expected: list[str]) -> None:
    data = p1()
    change(data)
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    with pytest.raises(ScenarioError) as info:
        load_tuning(path)
    msg = str(info.value)
    assert msg.startswith(str(path)), msg
    for part in expected:
        assert part in msg, msg


def tune_app() -> typer.Typer:
    """The tune command registered as cli/__init__ registers it, under a root with --debug."""
    from vsform.cli.tune import tune

    app = typer.Typer(add_completion=False)

    @app.callback()
    def main(debug: Annotated[bool, typer.Option("--debug")] = False) -> None:
        pass

    app.command("tune")(tune)
    return app


def test_cli_bad_file_is_one_line_and_exit_2(tmp_path: Path) -> None:
    data = p1()
    data["gains"][0]["bounds"] = [-1, 5]
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    res = CliRunner().invoke(tune_app(), ["tune", str(path)])
    assert res.exit_code == 2
    assert "Traceback" not in res.output and "gains[1].bounds" in res.output


def test_cli_tunes_writes_outputs_and_the_tuned_file_runs_and_checks(tmp_path: Path) -> None:
    from vsform.cli import app as vsform_app

    data = p3(trials=17)
    path = tmp_path / "tune.yaml"
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    out = tmp_path / "out"
    res = CliRunner().invoke(tune_app(), ["tune", str(path), "--out", str(out), "--report"])
    assert res.exit_code == 0, res.output
    for name in ("tuned.yaml", "trials.csv", "summary.json", "convergence.png", "before_after.png", "report.html",
                 "journal.jsonl"):
        assert (out / name).stat().st_size > 0, name
    text = (out / "tuned.yaml").read_text()
    assert text.startswith("# Gains tuned by vsform") and "Best: trial" in text
    summary = json.loads((out / "summary.json").read_text())
    assert summary["check"]["ok"] and summary["trials"] == 17
    tuned = load_scenario(out / "tuned.yaml")
    assert tuned.graph.edges[0].ct_theta == pytest.approx(summary["parameters"][0]["tuned"])
    assert CliRunner().invoke(vsform_app, ["check", str(out / "tuned.yaml")]).exit_code == 0
    run = CliRunner().invoke(vsform_app, ["run", str(out / "tuned.yaml"), "--out", str(tmp_path / "run"),
                                          "--no-figures"])
    assert run.exit_code == 0, run.output
    header = (out / "trials.csv").read_text().splitlines()[0]
    assert header.startswith("trial,batch,state,feasible,objective,told,ct_theta[1-2]")


@pytest.mark.slow  # a LocalCluster's start: ~15 s on a shared 2-core machine
def test_dask_local_cluster_gives_the_same_trials(tmp_path: Path) -> None:
    pytest.importorskip("distributed")
    data = p1(trials=9)
    data["engine"] = {"backend": "numpy"}  # the worker need not load the compiled kernels
    problem = tuning_from_dict(data)
    here = run_tuning(problem, tmp_path / "here")
    there = run_tuning(problem, tmp_path / "dask", dask="local", workers=1)
    names = _names(problem)
    assert [r.to_dict(names) for r in there.trials] == [r.to_dict(names) for r in here.trials]


# ----------------------------------------------------------------------------------- docs and examples
def test_the_example_and_the_studys_tuning_files_load() -> None:
    files = [*sorted((ROOT / "examples").glob("tune*.yaml")),
             *sorted((ROOT / "studies" / "tuning").glob("tune-*.yaml"))]
    assert len(files) >= 4
    for path in files:
        problem = load_tuning(path)
        assert problem.dimension >= 1, path


def test_docs_name_every_key_of_the_tuning_file() -> None:
    text = (ROOT / "docs" / "tune.md").read_text(encoding="utf-8")
    from vsform.config import tune as schema

    models = [Tuning, FreeGain, schema.Objective, schema.IndexIntegral, schema.IndexPeak, schema.RecoveryTime,
              schema.DecayRate, schema.Effort, schema.ErrorIntegral, schema.Constraints, schema.Wheels, schema.Search,
              schema.EngineSettings]
    missing = [f"{m.__name__}.{k}" for m in models for k in m.model_fields
               if not re.search(rf"`([\w.]+\.)?{k}`", text)]
    assert not missing, missing
