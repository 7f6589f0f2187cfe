"""A new user's first hour (issue 12), through the real entry point: honest outcomes and exit codes, a
consistent command line (--force, -o, --version, help texts, order), messages that say what is wrong,
what `vsform paper` skipped, and results in the user's tools (findings.json, CSV, pandas)."""

from __future__ import annotations

import functools
import json
import re
from pathlib import Path

import numpy as np
import pytest
import typer
from conftest import small_yaml
from typer.testing import CliRunner

from vsform import __version__
from vsform.cli import app
from vsform.cli.helptext import ORDER
from vsform.cli.outcome import DIVERGENCE_FACTOR
from vsform.result import load_result

SMALL = small_yaml("first-hour", 4)

RUN_FILES = {"result.nc", "trajectory.csv", "index.csv", "summary.json", "scenario.yaml"}


@pytest.fixture
def small(tmp_path: Path) -> Path:
    path = tmp_path / "small.yaml"
    path.write_text(SMALL)
    return path


def invoke(*args: object, columns: int = 200):
    return CliRunner().invoke(app, [str(a) for a in args], env={"COLUMNS": str(columns)})


def summary_of(directory: Path) -> dict:
    return json.loads((directory / "summary.json").read_text())


# --- 1. honest outcomes -------------------------------------------------------------------------------


def test_a_good_run_exits_0_and_prints_its_divergence_bound(tmp_path, small):
    res = invoke("run", small, "-o", tmp_path / "ok", "--no-figures")
    assert res.exit_code == 0, res.output
    s = summary_of(tmp_path / "ok")
    assert (s["outcome"], s["complete"], s["exit_code"], s["problems"]) == ("ok", True, 0, [])
    d = s["divergence"]
    assert f"divergence bound {d['bound_m']:.3g} m" in res.output
    # the bound as documented: 10 x max(error of a robot standing still at its start + jumps, formation size)
    r = load_result(tmp_path / "ok" / "result.nc")
    still = np.linalg.norm(r.desired[..., :2] - r.pose[0, None, :, :2], axis=-1).max() + np.hypot(0.3, 0.1)
    size = np.hypot(np.ptp(r.place[..., 0], axis=1), np.ptp(r.place[..., 1], axis=1)).max()
    assert d["scale_m"] == pytest.approx(max(still, size), rel=1e-12)
    assert d["bound_m"] == pytest.approx(DIVERGENCE_FACTOR * d["scale_m"], rel=1e-12)
    assert d["max_position_error_m"] == pytest.approx(np.linalg.norm(r.error[..., :2], axis=-1).max(), rel=1e-12)
    assert not d["exceeded"]


def test_a_diverging_run_exits_1_with_its_outputs_written_and_marked(tmp_path, small):
    out = tmp_path / "div"
    res = invoke("run", small, "-o", out, "--no-figures", "--set", "defaults.gains.c_x=-1", "--set", "duration=30")
    assert res.exit_code == 1, res.output
    assert "warning: Theorem 3.1 conditions violated: c^x_i > 0" in res.output
    assert "error: the run diverged: robot" in res.output and "exceeded" in res.output
    assert 'outcome "diverged" in summary.json; exit 1' in res.output
    assert {p.name for p in out.iterdir()} >= RUN_FILES
    s = summary_of(out)
    assert (s["outcome"], s["complete"], s["exit_code"]) == ("diverged", True, 1)
    assert s["divergence"]["exceeded"] and s["divergence"]["max_position_error_m"] > s["divergence"]["bound_m"]
    assert any(p.startswith("Theorem 3.1 conditions violated") for p in s["problems"])


def test_violated_conditions_exit_1_even_when_the_run_converges(tmp_path, small):
    res = invoke("run", small, "-o", tmp_path / "cv", "--no-figures", "--set", "robots[1].gains.c_theta=-0.2",
                 "--set", "duration=1", "--set", "perturbations=[]")
    assert res.exit_code == 1, res.output
    s = summary_of(tmp_path / "cv")
    assert (s["outcome"], s["complete"], s["exit_code"]) == ("conditions_violated", True, 1)
    assert not s["divergence"]["exceeded"]


def test_a_solver_failure_names_the_violated_conditions_first_and_writes_what_it_can(tmp_path, small):
    out = tmp_path / "fail"
    res = invoke("run", small, "-o", out, "--set", "duration=30", "--set", "defaults.gains.c_x=-50",
                 "--set", "perturbations=[]")
    assert res.exit_code == 1, res.output
    text = res.output
    warned = text.index("warning: Theorem 3.1 conditions violated: c^x_i > 0 (must be > 0; robot 1: -50")
    failed = text.index("simulation failed:")
    assert warned < failed and "Traceback" not in text
    assert sorted(p.name for p in out.iterdir()) == ["scenario.yaml", "summary.json"]
    s = summary_of(out)
    assert (s["outcome"], s["complete"], s["exit_code"]) == ("solver_failed", False, 1)
    assert s["failure"]["time_s"] > 0 and s["check"]["ok"] is False
    assert "no result.nc here" in invoke("plot", out).output


# --- 6. a consistent command line -----------------------------------------------------------------------


def test_version():
    res = invoke("--version")
    assert res.exit_code == 0 and res.output.strip() == f"vsform {__version__}"


def _commands() -> dict:
    group = typer.main.get_command(app)
    return {name: group.get_command(None, name) for name in group.list_commands(None)}  # type: ignore[arg-type]


def test_commands_in_the_order_a_user_meets_them():
    names = list(_commands())
    assert names == [n for n in ORDER if n in names]
    assert {"new", "check", "run", "plot", "animate", "report", "paper", "sweep", "launch"} <= set(names)
    assert ORDER.index("tune") == ORDER.index("sweep") + 1  # `vsform tune`, when registered, after sweep
    listed = re.findall(r"^│ (\w+) ", invoke("--help").output, re.M)
    assert [n for n in listed if n in names] == names


def test_every_out_has_o_and_every_writing_command_has_force():
    for name, cmd in _commands().items():
        opts = {o for p in cmd.params for o in getattr(p, "opts", [])}
        if "--out" in opts:
            assert "-o" in opts, name
        if name != "check":
            assert "--force" in opts, f"{name} writes files but has no --force"


@pytest.mark.parametrize("command", [None, *ORDER])
def test_help_has_no_python_placeholders_and_no_broken_lines(command):
    if command is not None and command not in _commands():
        pytest.skip(f"{command} is not registered")
    res = invoke(*([command] if command else []), "--help", columns=100)
    assert res.exit_code == 0, res.output
    for placeholder in ("<bool>", "<list[", "<path>", "<str>", "<int>", "<float>", "{", "}"):
        if command == "sweep" and placeholder in "{}":
            continue  # its help shows a sweep file, whose YAML has mappings
        assert placeholder not in res.output, (command, placeholder, res.output)


def test_help_paragraphs_are_wrapped_by_the_terminal_not_by_the_source():
    wide = invoke("--help", columns=400).output
    assert ("paper    Reproduce the paper: Section 4 (Figures 5-10), the Section-5 trajectory (Figures 12-13), and "
            "the Section-5 experiment with E-Puck robots in the loop (experiment-epuck/).") in wide
    launch = invoke("launch", "--help", columns=400).output
    assert " Writes what `vsform run` writes (result.nc, trajectory.csv, index.csv, summary.json, scenario.yaml, " \
           "figures/) plus runtime.json" in launch
    assert "for this long (default: 5 sample periods)" in launch  # no "[s]" eaten as markup


def test_rerun_with_force_keeps_the_files_it_did_not_write(tmp_path, small):
    out = tmp_path / "run"
    assert invoke("run", small, "-o", out, "--report").exit_code == 0
    assert invoke("animate", out, "--format", "gif", "--frames", "2", "--dpi", "30").exit_code == 0
    gif = (out / "animation.gif").read_bytes()
    (out / "figures" / "my-notes.txt").write_text("mine")
    res = invoke("run", small, "-o", out)
    assert res.exit_code == 2 and "use --force" in res.output
    res = invoke("run", small, "-o", out, "--force", "--set", "duration=3",  # no --report this time
                 "--set", "perturbations=[]")
    assert res.exit_code == 0, res.output
    assert (out / "animation.gif").read_bytes() == gif  # the user's animation is kept ...
    assert (out / "figures" / "my-notes.txt").read_text() == "mine"
    assert "kept 2 file(s)" in res.output and "animation.gif" in res.output
    assert not (out / "report.html").exists()  # ... the earlier run's own report, now stale, is not
    assert load_result(out / "result.nc").t[-1] == 3.0


def test_plot_animate_report_and_paper_refuse_to_overwrite_without_force(tmp_path, small):
    out = tmp_path / "run"
    assert invoke("run", small, "-o", out, "--report").exit_code == 0
    (out / "figures" / "keep.txt").write_text("x")
    before = (out / "figures" / "paths.png").stat().st_mtime_ns
    res = invoke("plot", out)
    assert res.exit_code == 2 and "figures/errors.png (and 3 more): exists; use --force" in res.output
    assert (out / "figures" / "paths.png").stat().st_mtime_ns == before
    assert invoke("plot", out, "--force").exit_code == 0
    assert (out / "figures" / "keep.txt").exists() and (out / "figures" / "paths.png").stat().st_mtime_ns != before
    for args in (["animate", out, "-o", out / "a.gif", "--frames", "2", "--dpi", "30"], ["report", out]):
        if args[0] == "animate":
            assert invoke(*args).exit_code == 0
        res = invoke(*args)
        assert res.exit_code == 2 and "exists; use --force" in res.output, res.output
        assert invoke(*args, "--force").exit_code == 0
    paper = tmp_path / "paper"
    paper.mkdir()
    (paper / "notes.txt").write_text("x")
    res = invoke("paper", "-o", paper)
    assert res.exit_code == 2 and "not empty; use --force" in res.output
    assert sorted(p.name for p in paper.iterdir()) == ["notes.txt"]
    assert not [p for p in tmp_path.iterdir() if ".partial" in p.name]


# --- 7. messages ----------------------------------------------------------------------------------------


def test_yaml_and_toml_syntax_errors_name_the_file_with_line_column_and_caret(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: a: b\nduration: 3\n")
    res = invoke("check", bad)
    assert res.exit_code == 2
    lines = res.output.splitlines()
    assert lines[0] == f"error: {bad}: invalid YAML: mapping values are not allowed here"
    assert lines[1] == "  at line 1, column 8:"
    assert lines[2] == "    name: a: b" and lines[3] == "    " + " " * 7 + "^"
    assert "<unicode string>" not in res.output
    toml = tmp_path / "bad.toml"
    toml.write_text("name = 'x'\nduration 3\n")
    lines = invoke("check", toml).output.splitlines()
    assert lines[0].startswith(f"error: {toml}: invalid TOML: ") and lines[1] == "  at line 2, column 10:"
    assert lines[2] == "    duration 3" and lines[3].index("^") == 4 + 9


def test_a_scenario_given_to_sweep_and_a_sweep_given_to_run_say_what_they_are(tmp_path, small):
    res = invoke("sweep", small, "--dry-run")
    assert res.exit_code == 2
    assert f"{small}: this is a scenario, not a sweep file: run it with `vsform run {small}`" in res.output
    assert "unknown key" not in res.output
    sweep = tmp_path / "sweep.yaml"
    sweep.write_text("base: small.yaml\ngrid: {duration: [3, 4]}\n")
    res = invoke("run", sweep)
    assert res.exit_code == 2 and "this is a sweep file, not a scenario: run it with `vsform sweep" in res.output
    assert invoke("sweep", sweep, "--dry-run").exit_code == 0


def test_a_robot_appended_by_set_is_blamed_on_the_set(tmp_path, small):
    res = invoke("run", small, "-o", tmp_path / "x", "--set", "robots[4].pose=[1, 2, 0]")
    assert res.exit_code == 2
    assert ("robots[4].place: required field missing (robots[4] was added by --set 'robots[4].pose=[1, 2, 0]')"
            in res.output), res.output
    assert not (tmp_path / "x").exists()


# --- 8 and 9. what vsform paper skipped; findings.json ----------------------------------------------------


@pytest.mark.slow
def test_paper_with_the_light_core_says_what_it_skipped_and_writes_findings_json(tmp_path, monkeypatch):
    import vsform.studies.paper as paper_module

    monkeypatch.setattr(paper_module, "mujoco_available", lambda: False)  # as without the [physics] extra
    # the model-mismatch study is the experiment's longest part and has no MuJoCo case: leave it out here
    monkeypatch.setattr(paper_module, "run_experiment", functools.partial(paper_module.run_experiment,
                                                                          mismatch=False))
    out = tmp_path / "paper"
    res = invoke("paper", "-o", out)
    assert res.exit_code == 0, res.output
    text = " ".join(res.output.split())
    assert "skipped the Section-5 experiment's MuJoCo cases" in text and 'pip install "vsform[physics]"' in text
    assert not [p for p in (out / "experiment-epuck").iterdir() if p.name.startswith("mujoco")]
    doc = json.loads((out / "findings.json").read_text())
    assert doc["version"] == 2
    assert len(doc["skipped"]) == 1 and "mujoco" in doc["skipped"][0]["why"] and doc["skipped"][0]["how"]
    found = doc["findings"]
    assert doc["summary"] == {"held": sum(f["holds"] for f in found), "measured": len(found),
                              "not_held": [f["id"] for f in found if not f["holds"]]}
    assert f"{doc['summary']['held']}/{doc['summary']['measured']} findings hold" in text
    for f in found:
        assert set(f) == {"id", "claim", "source", "criterion", "threshold", "measured", "verdict", "holds"}
        assert f["criterion"] and f["threshold"] and f["measured"]
        assert f["verdict"] == ("holds" if f["holds"] else "does not hold")
    f1 = next(f for f in found if f["id"] == "F1")
    assert f1["threshold"] == {"ratio_below": 0.01} and f1["holds"] == (f1["measured"]["ratio"] < 0.01)


# --- 9. results in the user's tools -------------------------------------------------------------------------


def test_csv_floats_are_shortest_round_trip_decimals_and_exact(tmp_path, small):
    out = tmp_path / "csv"
    assert invoke("run", small, "-o", out, "--no-figures").exit_code == 0
    r = load_result(out / "result.nc")
    for name in ("trajectory.csv", "index.csv"):
        lines = (out / name).read_text().splitlines()[1:]
        times = [line.split(",", 1)[0] for line in lines]
        assert all(t == repr(float(t)) for t in times)  # shortest round trip: "0.1", not "0.10000000000000001"
        assert "0.1" in times and not any(len(t) > 19 for t in times)
        cells = [c for line in lines for c in line.split(",")]
        assert all(c == repr(float(c)) or c.isdigit() for c in cells)
    table = np.loadtxt(out / "trajectory.csv", delimiter=",", skiprows=1).reshape(r.n_t, r.n_robots, -1)
    assert np.array_equal(table[:, 0, 0], r.t) and np.array_equal(table[..., 2:5], r.pose)
    assert np.array_equal(table[..., 7:10], r.error)


def test_result_to_pandas_is_a_long_table_of_every_quantity(tmp_path, small):
    out = tmp_path / "pd"
    assert invoke("run", small, "-o", out, "--no-figures", "--set", "law=dynamic", "--set", "defaults.gains.c_vx=2",
                  "--set", "defaults.gains.c_vv=2", "--set", "defaults.gains.c_omega=2").exit_code == 0
    r = load_result(out / "result.nc")
    df = r.to_pandas()
    assert len(df) == r.n_t * r.n_robots
    assert list(df.columns[:3]) == ["t", "robot", "robot_number"]
    assert set(df.columns[3:]) == {"x", "y", "theta", "v", "omega", "x_d", "y_d", "theta_d", "v_d", "omega_d",
                                   "xe", "ye", "thetae", "px", "py", "F", "tau", "ve", "omegae"}
    assert list(df["robot"][:3]) == ["left", "mid", "right"] and list(df["robot_number"][:3]) == [1, 2, 3]
    mid = df[df["robot"] == "mid"]
    assert np.array_equal(mid["t"].to_numpy(), r.t) and np.array_equal(mid["y"].to_numpy(), r.pose[:, 1, 1])
    assert np.array_equal(mid["tau"].to_numpy(), r.force[:, 1, 1])
    assert np.array_equal(mid["omegae"].to_numpy(), r.velocity_error[:, 1, 1])
    ds = r.to_xarray()
    assert np.array_equal(ds["pose"].sel(pose_component="x").values.ravel(), df["x"].to_numpy())


def test_readme_quick_start_says_how_long_the_tests_take():
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    quick = readme.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    assert "pytest" in quick and re.search(r"about \d+ minutes", quick), quick
    assert "exit" in readme and "diverged" in readme and "divergence bound" in readme
