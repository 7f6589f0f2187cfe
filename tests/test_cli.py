"""The command line: run | check | plot | animate | new, exit codes 0/1/2, atomic outputs, malformed files.

(The first hour of a new user -- outcomes, --force, messages, formats -- is tests/test_first_hour.py.)"""

from __future__ import annotations

import csv
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import small_yaml
from typer.testing import CliRunner

from vsform import cli
from vsform.cli import app
from vsform.config.load import load_scenario
from vsform.config.starter import STARTER_YAML
from vsform.errors import ScenarioError
from vsform.result import formation_index, load_result
from vsform.sim.check import check

ROOT = Path(__file__).resolve().parents[1]
MALFORMED = sorted((ROOT / "tests" / "malformed").iterdir())

SMALL = small_yaml("cli-small", 4)


@pytest.fixture
def small(tmp_path: Path) -> Path:
    path = tmp_path / "small.yaml"
    path.write_text(SMALL)
    return path


def invoke(*args: str):
    return CliRunner().invoke(app, [str(a) for a in args])


def vsform(*args: str, cwd: Path, timeout: float = 120) -> subprocess.CompletedProcess:
    """The installed command line as a user runs it (a separate process)."""
    env = dict(os.environ, MPLBACKEND="Agg", COLUMNS="200")
    return subprocess.run([sys.executable, "-m", "vsform.cli", *map(str, args)], cwd=cwd, capture_output=True,
                          text=True, timeout=timeout, env=env)


def leftovers(directory: Path) -> list[str]:
    return sorted(p.name for p in directory.iterdir() if ".partial" in p.name or p.name.endswith(".old")
                  or ".part." in p.name or p.name.endswith(".tmp"))


# --- each command, each exit code, as a separate process ---------------------------------------------------


def test_subprocess_run_check_plot_animate_new(tmp_path, small):
    r = vsform("run", small, "--out", "out", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "Traceback" not in r.stderr
    out = tmp_path / "out"
    assert {p.name for p in out.iterdir()} == {"result.nc", "trajectory.csv", "index.csv", "summary.json",
                                               "scenario.yaml", "figures"}
    assert sorted(p.name for p in (out / "figures").iterdir()) == ["errors.png", "index.png", "inputs.png",
                                                                    "paths.png"]
    r = vsform("check", small, cwd=tmp_path)
    assert r.returncode == 0 and "all conditions hold" in r.stdout
    for f in (out / "figures").iterdir():
        f.unlink()
    r = vsform("plot", out, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert len(list((out / "figures").glob("*.png"))) == 4
    r = vsform("animate", out, "--format", "gif", "--frames", "4", "--dpi", "40", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert (out / "animation.gif").read_bytes()[:6] == b"GIF89a"
    r = vsform("new", "mine.yaml", cwd=tmp_path)
    assert r.returncode == 0 and (tmp_path / "mine.yaml").read_text() == STARTER_YAML
    r = vsform("new", "mine.yaml", cwd=tmp_path)
    assert r.returncode == 2 and "--force" in r.stderr


def test_subprocess_exit_codes_1_and_2(tmp_path, small):
    r = vsform("check", small, "--set", "robots[2].gains.c_x=-1", cwd=tmp_path)
    assert r.returncode == 1
    assert "VIOLATED" in r.stdout and "violated: c^x_i > 0: must be > 0; robot 2: -1" in r.stderr
    r = vsform("check", ROOT / "tests" / "malformed" / "pose-two-numbers.yaml", cwd=tmp_path)
    assert r.returncode == 2
    assert "robots[2].pose: expected 3 numbers (x, y, theta); got 2" in r.stderr and "Traceback" not in r.stderr
    r = vsform("run", small, "--out", "bad", "--set", "duration=30", "--set", "defaults.gains.c_x=-50",
               "--set", "perturbations=[]", cwd=tmp_path)
    assert r.returncode == 1, r.stderr
    assert re.search(r"robot \d+ is not finite at t = [\d.]+ s", r.stderr), r.stderr
    assert "Traceback" not in r.stderr
    # the failure is written down, not hidden: summary.json (marked) and scenario.yaml, no result
    assert sorted(p.name for p in (tmp_path / "bad").iterdir()) == ["scenario.yaml", "summary.json"]
    summary = json.loads((tmp_path / "bad" / "summary.json").read_text())
    assert (summary["outcome"], summary["complete"], summary["exit_code"]) == ("solver_failed", False, 1)
    assert leftovers(tmp_path) == []
    r = vsform("--debug", "check", ROOT / "tests" / "malformed" / "law-typo.yaml", cwd=tmp_path)
    assert r.returncode != 0 and "Traceback" in r.stderr and "ScenarioError" in r.stderr
    r = vsform("paper", "--help", cwd=tmp_path)
    assert r.returncode == 0 and "--out" in r.stdout


def test_subprocess_ctrl_c_leaves_nothing_half_written(tmp_path):
    """SIGINT in the middle of a long run: exit 130, no output directory, no temporary files."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "vsform.cli", "run", ROOT / "scenarios" / "grid-20.yaml", "--out", "long",
         "--set", "duration=2000", "--set", "output_step=1",
         "--set", "integrator={method: RK23, rtol: 1.0e-12, atol: 1.0e-12}"],  # minutes of work
        cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env=dict(os.environ, MPLBACKEND="Agg", COLUMNS="200"),
    )
    try:
        deadline = time.time() + 30
        while time.time() < deadline and proc.poll() is None and not any(
                ".partial" in p.name for p in tmp_path.iterdir()):
            time.sleep(0.05)
        assert any(".partial" in p.name for p in tmp_path.iterdir()), "the run never started writing"
        time.sleep(1.0)
        assert proc.poll() is None, proc.communicate()
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err
    assert not (tmp_path / "long").exists()
    assert leftovers(tmp_path) == []


# --- vsform run -------------------------------------------------------------------------------------------


def test_run_outputs(tmp_path, small):
    out = tmp_path / "o"
    res = invoke("run", small, "--out", out, "--no-figures")
    assert res.exit_code == 0, res.output
    with open(out / "trajectory.csv") as f:
        rows = list(csv.reader(f))
    assert rows[0] == ["t", "robot", "x", "y", "theta", "v", "omega", "xe", "ye", "thetae"]
    assert len(rows) == 1 + 41 * 3 and [r[1] for r in rows[1:4]] == ["1", "2", "3"]
    index = np.loadtxt(out / "index.csv", delimiter=",", skiprows=1)
    assert (out / "index.csv").read_text().splitlines()[0] == "t,I"
    result = load_result(out / "result.nc")
    assert np.array_equal(index[:, 1], formation_index(result))
    summary = json.loads((out / "summary.json").read_text())
    sc = load_scenario(small)
    assert summary["check"] == json.loads(json.dumps(check(sc).to_dict()))
    assert summary["check"]["ok"] is True and summary["n_robots"] == 3
    fi = summary["formation_index"]
    assert fi["final"] == index[-1, 1] and fi["peak"] == index[:, 1].max()
    assert [s["from_s"] for s in fi["segments"]] == [0.0, 2.0]
    assert [r["name"] for r in summary["robots"]] == ["left", "mid", "right"]
    pos = np.linalg.norm(result.error[-1, :, :2], axis=-1)
    assert [r["final_position_error_m"] for r in summary["robots"]] == pos.tolist()
    assert not (out / "figures").exists()


def test_resolved_scenario_reproduces_the_run_bit_for_bit(tmp_path, small):
    a, b = tmp_path / "a", tmp_path / "b"
    assert invoke("run", small, "--out", a, "--no-figures", "--set", "robots[mid].gains.c_x=2.2",
                  "--set", "output_step=0.05").exit_code == 0
    text = (a / "scenario.yaml").read_text()
    assert "--set robots[mid].gains.c_x=2.2" in text
    resolved = yaml.safe_load(text)
    assert resolved["robots"][1]["gains"]["c_x"] == 2.2 and resolved["integrator"]["method"] == "LSODA"
    assert invoke("run", a / "scenario.yaml", "--out", b, "--no-figures").exit_code == 0
    assert (a / "trajectory.csv").read_bytes() == (b / "trajectory.csv").read_bytes()
    assert (a / "index.csv").read_bytes() == (b / "index.csv").read_bytes()
    ra, rb = load_result(a / "result.nc"), load_result(b / "result.nc")
    for name in ("t", "pose", "velocity", "desired", "desired_velocity", "error", "place"):
        assert np.array_equal(getattr(ra, name), getattr(rb, name)), name
    def body(t: str) -> str:
        return "\n".join(line for line in t.splitlines() if not line.startswith("#"))

    assert body((b / "scenario.yaml").read_text()) == body(text)


def test_existing_output_needs_force(tmp_path, small):
    out = tmp_path / "o"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    res = invoke("run", small, "--out", out)
    assert res.exit_code == 2 and "exists and is not empty; use --force" in res.output
    assert [p.name for p in out.iterdir()] == ["keep.txt"]
    res = invoke("run", small, "--out", out, "--force", "--no-figures")
    assert res.exit_code == 0, res.output
    # --force replaces what a run writes and keeps the rest (a re-run never deletes a file it did not write)
    assert (out / "keep.txt").read_text() == "mine" and (out / "result.nc").exists()
    assert "kept 1 file(s)" in res.output and "keep.txt" in res.output
    empty = tmp_path / "empty"
    empty.mkdir()
    assert invoke("run", small, "--out", empty, "--no-figures").exit_code == 0
    (tmp_path / "file").write_text("x")
    assert invoke("run", small, "--out", tmp_path / "file").exit_code == 2
    assert leftovers(tmp_path) == []


def test_interrupted_run_leaves_old_output_untouched(tmp_path, small, monkeypatch):
    out = tmp_path / "o"
    assert invoke("run", small, "--out", out, "--no-figures").exit_code == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    import sys as _sys

    def interrupted(sc, *, options=None, progress=None):
        raise KeyboardInterrupt

    monkeypatch.setattr(_sys.modules["vsform.cli"], "simulate", interrupted)
    res = invoke("run", small, "--out", out, "--force")
    assert res.exit_code == 130 and "interrupted" in res.output
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert leftovers(tmp_path) == []


def test_failure_while_writing_leaves_nothing(tmp_path, small, monkeypatch):

    def broken(*args, **kwargs):
        raise ScenarioError("figures: broken on purpose")

    monkeypatch.setattr(cli, "standard_figures", broken)
    res = invoke("run", small, "--out", tmp_path / "o")
    assert res.exit_code == 2 and "broken on purpose" in res.output
    assert not (tmp_path / "o").exists() and leftovers(tmp_path) == []


def test_run_default_directory_and_overrides(tmp_path, small, monkeypatch):
    monkeypatch.chdir(tmp_path)
    res = invoke("run", small, "--no-figures", "-s", "name=renamed", "-s", "duration=2", "-s", "perturbations=[]")
    assert res.exit_code == 0, res.output
    assert load_result(tmp_path / "runs" / "renamed" / "result.nc").t[-1] == 2.0
    res = invoke("run", small, "--set", "duraton=2")
    assert res.exit_code == 2 and "did you mean 'duration'?" in res.output and "(from --set 'duraton=2')" in res.output
    res = invoke("run", tmp_path / "missing.yaml")
    assert res.exit_code == 2 and "no such file" in res.output


def test_progress_bar_only_for_runs_longer_than_the_delay():
    quick = cli.LazyProgress("x", delay=3600)
    quick(0.5, 1.0)
    assert quick.bar is None
    slow = cli.LazyProgress("x", delay=0.0)
    slow(0.5, 1.0)
    assert slow.bar is not None
    slow.close()
    assert slow.bar is None


def test_run_warns_when_a_condition_is_violated(tmp_path, small):
    res = invoke("run", small, "--out", tmp_path / "o", "--no-figures", "--set", "robots[1].gains.c_theta=-0.2",
                 "--set", "duration=1", "--set", "perturbations=[]")
    assert res.exit_code == 1  # written, but not covered by the theorem
    assert "warning: Theorem 3.1 conditions violated: c^theta_i > 0" in res.output
    assert json.loads((tmp_path / "o" / "summary.json").read_text())["outcome"] == "conditions_violated"


# --- vsform check ---------------------------------------------------------------------------------------------


def test_check_report_and_json(small):
    res = invoke("check", small)
    assert res.exit_code == 0
    assert res.output.startswith("Theorem 3.1 (kinematic law): all conditions hold")
    res = invoke("check", small, "--json", "--set", "law=dynamic", "--set", "defaults.gains.c_vx=2",
                 "--set", "defaults.gains.c_vv=2", "--set", "defaults.gains.c_omega=2")
    assert res.exit_code == 0, res.output
    assert json.loads(res.output)["theorem"] == "3.2"
    res = invoke("check", small, "--set", "reference.omega=0")
    assert res.exit_code == 1 and "persistently exciting" in res.output and "straight-line" in res.output


@pytest.mark.parametrize("path", MALFORMED, ids=[p.name for p in MALFORMED])
def test_malformed_files_exit_2_naming_the_field(path, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    text = path.read_text()
    field = re.search(r"^# expect: (.*)$", text, re.M).group(1)
    rule = re.search(r"^# message: (.*)$", text, re.M).group(1)
    for command in (["check", path], ["run", path, "--out", tmp_path / "o"]):
        res = invoke(*command)
        assert res.exit_code == 2, res.output
        message = res.output.replace(str(path), "FILE")
        assert message.startswith("error: FILE: "), message
        assert field in message and rule in message, message
        assert "Traceback" not in message
    assert not (tmp_path / "o").exists()
    assert not (tmp_path / "vsform-pwned").exists()


def test_at_least_30_malformed_files():
    assert len(MALFORMED) >= 30


# --- vsform plot, animate, new ----------------------------------------------------------------------------------


@pytest.fixture
def run_dir(tmp_path, small) -> Path:
    out = tmp_path / "run"
    assert invoke("run", small, "--out", out, "--no-figures").exit_code == 0
    return out


def test_plot_redraws_figures(run_dir, tmp_path):
    res = invoke("plot", run_dir)
    assert res.exit_code == 0, res.output
    assert sorted(p.name for p in (run_dir / "figures").iterdir()) == ["errors.png", "index.png", "inputs.png",
                                                                        "paths.png"]
    res = invoke("plot", run_dir / "result.nc", "--out", tmp_path / "figs")
    assert res.exit_code == 0 and len(list((tmp_path / "figs").glob("*.png"))) == 4
    res = invoke("plot", tmp_path)
    assert res.exit_code == 2 and "no result.nc" in res.output


@pytest.mark.parametrize("fmt", ["mp4", "gif"])
def test_animate_formats(run_dir, fmt):
    res = invoke("animate", run_dir, "--format", fmt, "--frames", "6", "--dpi", "50", "--fps", "10")
    assert res.exit_code == 0, res.output
    path = run_dir / f"animation.{fmt}"
    data = path.read_bytes()
    if fmt == "gif":
        from PIL import Image

        assert data[:6] == b"GIF89a"
        with Image.open(path) as im:
            assert im.n_frames == 6
    else:
        import imageio_ffmpeg

        assert data[4:8] == b"ftyp"
        assert imageio_ffmpeg.count_frames_and_secs(str(path))[0] == 6
    assert leftovers(run_dir) == []


def test_animate_rejects_bad_options(run_dir):
    res = invoke("animate", run_dir, "--format", "avi")
    assert res.exit_code == 2 and "--format: expected one of mp4, gif; got 'avi'" in res.output
    res = invoke("animate", run_dir, "--frames", "0")
    assert res.exit_code == 2


def test_new_writes_starters(tmp_path):
    for name in ("a.yaml", "b.toml"):
        res = invoke("new", tmp_path / name)
        assert res.exit_code == 0, res.output
        assert check(load_scenario(tmp_path / name)).ok
    assert invoke("new", tmp_path / "a.yaml").exit_code == 2
    assert invoke("new", tmp_path / "a.yaml", "--force").exit_code == 0
    assert load_scenario(tmp_path / "a.yaml") == load_scenario(tmp_path / "b.toml")
    assert STARTER_YAML.count("#") > 20  # commented


def test_unwritable_output_paths_exit_2_without_traceback(tmp_path, small, run_dir):
    (tmp_path / "afile").write_text("x")
    for args in (["run", small, "--out", tmp_path / "afile" / "sub", "--no-figures"],
                 ["animate", run_dir, "--format", "gif", "--frames", "2", "--out", tmp_path],
                 ["plot", run_dir, "--out", tmp_path / "afile" / "figs"]):
        res = invoke(*args)
        assert res.exit_code == 2, res.output
        assert res.output.startswith("error: ") and "Traceback" not in res.output, res.output
    assert leftovers(tmp_path) == [] and leftovers(run_dir) == []


def test_help_shows_the_extras_names():
    for command in ("run", "paper", "sweep"):
        res = CliRunner().invoke(app, [command, "--help"], env={"COLUMNS": "300"})
        assert "[viewer]" in res.output, res.output


def test_debug_shows_the_traceback(small):
    res = CliRunner().invoke(app, ["--debug", "check", str(small), "--set", "law=x"])
    assert isinstance(res.exception, ScenarioError)


# --- animation helpers ---------------------------------------------------------------------------------------


def test_frame_indices_and_outline():
    from vsform.views.animate import frame_indices, structure_outline

    idx = frame_indices(1001, 200)
    assert idx[0] == 0 and idx[-1] == 1000 and len(idx) == 200 and np.all(np.diff(idx) > 0)
    assert frame_indices(5, 200).tolist() == [0, 1, 2, 3, 4]
    square = np.array([[1, 1], [-1, 1], [0, 0], [-1, -1], [1, -1]], dtype=float)
    ring = structure_outline(square)
    assert len(ring) == 5 and np.array_equal(ring[0], ring[-1])
    assert {tuple(p) for p in ring[:-1]} == {(1, 1), (-1, 1), (-1, -1), (1, -1)}
    line = structure_outline(np.array([[0, 0], [1, 1], [2, 2.0]]))
    assert {tuple(p) for p in line} == {(0.0, 0.0), (2.0, 2.0)}


def test_run_with_report_writes_a_self_contained_page(tmp_path, small):
    out = tmp_path / "r"
    res = invoke("run", str(small), "--out", str(out), "--no-figures", "--report")
    assert res.exit_code == 0, res.output
    html = (out / "report.html").read_text(encoding="utf-8")
    assert "<script" in html and "http://" not in html.split("<body", 1)[-1][:2000]
    assert leftovers(tmp_path) == []


def test_check_and_run_exit_1_quickly_when_a_desired_speed_vanishes(tmp_path, small):
    for args in (("check", str(small)), ("run", str(small), "--out", str(tmp_path / "o"), "--no-figures")):
        res = invoke(*args, "--set", 'reference={type: path, x: "3*sin(0.2*t)", y: "0"}', "--set", "duration=20")
        assert res.exit_code == 1, res.output
        assert "passes through zero" in res.output
    assert json.loads((tmp_path / "o" / "summary.json").read_text())["outcome"] == "solver_failed"
    assert not (tmp_path / "o" / "result.nc").exists()


def test_user_mistakes_on_names_and_paths_exit_2_with_a_plain_message(small, tmp_path):
    """Output under a file, a wrong suffix for `new` or `animate --out`, markup-like text in a name."""
    (tmp_path / "afile").write_text("x")
    r = invoke("run", small, "--out", tmp_path / "afile" / "sub")
    assert r.exit_code == 2 and "cannot write" in r.output and "afile" in r.output and "Errno" not in r.output
    r = invoke("new", tmp_path / "mine.json")
    assert r.exit_code == 2 and "expected a name ending in .yaml, .yml or .toml" in r.output
    assert not (tmp_path / "mine.json").exists()
    r = invoke("run", small, "--out", tmp_path / "run", "--set", "name=my[b]run", "--set", "duration=2.5")
    assert r.exit_code == 0 and "my[b]run:" in r.output
    r = invoke("animate", tmp_path / "run", "--format", "gif", "--out", tmp_path / "a.mp4")
    assert r.exit_code == 2 and "ends in .mp4 but --format is gif" in r.output
    r = invoke("animate", tmp_path / "run", "--out", tmp_path / "a.gif", "--frames", "3")
    assert r.exit_code == 0 and (tmp_path / "a.gif").read_bytes()[:3] == b"GIF"


def test_summary_decay_rate_follows_the_envelope():
    """A decaying signal with a late bump: the rate stays positive (it is the envelope's), and an exact
    exponential gives its own rate."""
    import numpy as np

    from vsform.cli import _decay

    t = np.linspace(0.0, 20.0, 2001)
    pure = 3.0 * np.exp(-0.7 * t)
    assert _decay(t, pure, 0.0, 20.0)["decay_rate_per_s"] == pytest.approx(0.7, rel=1e-9)
    bumped = pure + 1.0 * np.exp(-((t - 15.0) ** 2))
    d = _decay(t, bumped, 0.0, 20.0)
    assert 0.0 < d["decay_rate_per_s"] < 0.7 and d["peak"] == pytest.approx(3.0)


def test_summary_has_the_loop_and_network_counters(small, tmp_path):
    r = invoke("run", small, "--out", tmp_path / "net", "--set", "sample_period=0.05",
               "--set", "network={delay: 0.05, loss: 0.3, timeout: 1.0}")
    assert r.exit_code == 0, r.output
    summary = json.loads((tmp_path / "net" / "summary.json").read_text())
    assert summary["loop"]["loop"] == "sampled" and summary["loop"]["frames"] > 0
    net = summary["network"]
    assert net["messages_sent"] > 0 and 0.2 < net["messages_lost"] / net["messages_sent"] < 0.4
