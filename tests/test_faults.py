"""Faults injected on purpose (issue 19, items 2-4): signals to a real `vsform sweep` with a process pool,
damaged stores (truncated and bit-flipped files, by hypothesis), runs too large for the machine.

Bounded in time: each subprocess has a deadline, and whatever it started is killed at the end (by pid).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import triangle_dict
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from vsform.config.load import scenario_from_dict
from vsform.errors import ScenarioError
from vsform.sim.budget import BYTES_PER_ROBOT_SAMPLE, TooLargeError, check_fits, estimate, output_samples
from vsform.sim.run import simulate
from vsform.sweep import (
    SweepInterrupted,
    SweepWarning,
    fingerprint,
    load_sweep,
    plan,
    planning,
    record_checksum,
    run_sweep,
    scan_records,
    stop_signals,
)
from vsform.timebase import output_grid

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": str(ROOT / "src"), "MPLBACKEND": "Agg"}


def write_sweep(directory: Path, duration: float, delays: list[float], repeats: int = 2,
                grid: dict | None = None) -> Path:
    base = triangle_dict(duration=duration, sample_period=0.02, output_step=0.02,
                         perturbations=[{"time": duration / 2, "robot": 1, "displacement": [0.5, -0.3]}])
    base.pop("integrator")
    spec = {"name": "faults", "base": base, "grid": grid or {"network.delay": delays}, "repeats": repeats, "seed": 3,
            "metrics": {"baseline_window": duration / 4}}
    path = directory / "sweep.yaml"
    path.write_text(yaml.safe_dump(spec, sort_keys=False))
    return path


# ---------------------------------------------------------------------------------------------------
# Item 2: signals to a sweep on the process pool


def _children() -> dict[int, list[int]]:
    kids: dict[int, list[int]] = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
                ppid = int(stat[stat.rindex(")") + 2:].split()[1])
            except (OSError, ValueError):
                continue
            kids.setdefault(ppid, []).append(int(d.name))
    return kids


def descendants(pid: int) -> list[int]:
    """Every live process below ``pid`` (from /proc)."""
    kids, out, todo = _children(), [], [pid]
    while todo:
        for c in kids.get(todo.pop(), []):
            out.append(c)
            todo.append(c)
    return out


def alive(pids: list[int]) -> list[int]:
    """Those of ``pids`` still running (zombies count as gone)."""
    out = []
    for p in pids:
        try:
            state = Path(f"/proc/{p}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except (OSError, IndexError):
            continue
        if state != "Z":
            out.append(p)
    return out


def start_pool_sweep(tmp_path: Path, name: str) -> tuple[subprocess.Popen, Path, Path]:
    """`vsform sweep --workers 2` in a subprocess, its output to files (orphans holding a pipe would hang
    the test); returns once a run file is written, the workers running."""
    # three short runs, then three long ones: the sweep is surely running when the first run file appears
    path = write_sweep(tmp_path, duration=0.6, delays=[], repeats=3, grid={"duration": [0.6, 40.0]})
    out = tmp_path / name
    log = tmp_path / f"{name}.log"
    with log.open("w") as f:
        proc = subprocess.Popen([sys.executable, "-m", "vsform.cli", "sweep", str(path), "--out", str(out),
                                 "--workers", "2"], env=ENV, stdout=f, stderr=subprocess.STDOUT)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and proc.poll() is None:
        if (out / "runs").is_dir() and any((out / "runs").glob("*.json")):
            break
        time.sleep(0.02)
    assert proc.poll() is None, f"the sweep ended before the signal: {log.read_text()[-2000:]}"
    return proc, out, log


def stop(proc: subprocess.Popen, pids: list[int]) -> None:
    """Clean up after a test: the processes it started that are still there, by pid."""
    for p in alive(pids):
        with contextlib.suppress(OSError):
            os.kill(p, signal.SIGKILL)
    if proc.poll() is None:
        proc.kill()
    proc.wait(timeout=30)


def wait_gone(pids: list[int], seconds: float) -> list[int]:
    deadline = time.monotonic() + seconds
    while alive(pids) and time.monotonic() < deadline:
        time.sleep(0.05)
    return alive(pids)


def test_a_sigkilled_pool_sweep_leaves_no_worker_and_no_resource_tracker(tmp_path):
    proc, out, _ = start_pool_sweep(tmp_path, "killed")
    below = descendants(proc.pid)
    try:
        workers = [p for p in below if "spawn_main" in Path(f"/proc/{p}/cmdline").read_text()]
        assert len(workers) == 2, below
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
        # the kernel kills the workers (PR_SET_PDEATHSIG); the resource tracker then reads EOF and ends
        assert wait_gone(below, 15) == [], f"left behind: {alive(below)}"
        assert any((out / "runs").glob("*.json"))  # what finished is kept
    finally:
        stop(proc, below)


def test_sigterm_stops_a_pool_sweep_like_sigint_with_its_table_and_resumes(tmp_path):
    proc, out, log = start_pool_sweep(tmp_path, "termed")
    below = descendants(proc.pid)
    try:
        proc.send_signal(signal.SIGTERM)
        code = proc.wait(timeout=60)
        assert code == 130, log.read_text()[-2000:]  # as for Ctrl-C
        assert "interrupted by SIGTERM" in log.read_text() and "the same command resumes" in log.read_text()
        assert wait_gone(below, 15) == [], f"left behind: {alive(below)}"
    finally:
        stop(proc, below)
    done = sorted(p.stem for p in (out / "runs").glob("*.json"))
    table = (out / "table.csv").read_text().splitlines()
    assert 1 <= len(done) < 6 and len(table) == 1 + len(done)  # the table of what finished, written whole
    sweep, base, source = load_sweep(tmp_path / "sweep.yaml")
    scan = scan_records(out, plan(sweep, base, source), fingerprint(sweep, base))
    assert sorted(scan.done) == done and not scan.damaged and not scan.foreign  # a restart resumes from them


def test_sigterm_in_process_raises_sweep_interrupted_after_writing_the_table(tmp_path):
    path = write_sweep(tmp_path, duration=0.6, delays=[0, 0.02], repeats=2)

    def progress(done: int, total: int) -> None:
        if done == 1:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5)  # the handler raises here, long before this ends

    before = signal.getsignal(signal.SIGTERM)
    with pytest.raises(SweepInterrupted) as info:
        run_sweep(path, tmp_path / "out", workers=1, progress=progress)
    assert signal.getsignal(signal.SIGTERM) == before  # restored
    exc = info.value
    assert exc.signal_name == "SIGTERM" and (exc.done, exc.total) == (1, 4)
    assert "interrupted by SIGTERM: 1 of 4 runs done" in str(exc) and "resumes" in str(exc)
    assert len((tmp_path / "out" / "table.csv").read_text().splitlines()) == 2
    assert isinstance(exc, KeyboardInterrupt)  # callers that catch Ctrl-C catch it


def test_stop_signals_ignores_a_second_signal_while_stopping():
    with pytest.raises(KeyboardInterrupt), stop_signals() as how:
        try:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5)
        finally:
            os.kill(os.getpid(), signal.SIGINT)  # during the clean-up: ignored
            time.sleep(0.05)
    assert how == {"signal": "SIGTERM"}


def test_a_worker_dies_with_its_parent():
    """die_with_parent in a grandchild whose parent is SIGKILLed: the kernel ends it at once."""
    code = ("import os, sys, time; from vsform.sweep import die_with_parent; "
            "print(die_with_parent(os.getppid()), flush=True); time.sleep(60)")
    middle = ("import subprocess, sys, time; p = subprocess.Popen([sys.executable, '-c', sys.argv[1]]); "
              "print(p.pid, flush=True); time.sleep(60)")
    proc = subprocess.Popen([sys.executable, "-c", middle, code], env=ENV, stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    child = int(proc.stdout.readline())
    try:
        how = proc.stdout.readline().strip()  # the grandchild, once the call is made
        assert how == ("prctl" if sys.platform.startswith("linux") else "poll")
        proc.kill()
        proc.wait(timeout=10)
        assert wait_gone([child], 10) == []
    finally:
        stop(proc, [child])


# ---------------------------------------------------------------------------------------------------
# Item 3: a damaged store is told apart from a different sweep, and rebuilt


@pytest.fixture(scope="module")
def finished(tmp_path_factory) -> Path:
    """A finished sweep of 4 short runs (its directory: sweep.yaml, out/)."""
    d = tmp_path_factory.mktemp("finished")
    path = write_sweep(d, duration=0.6, delays=[0, 0.02], repeats=2)
    res = run_sweep(path, d / "out", workers=1)
    assert res.ran == 4 and res.diverged == 0 and res.notes == ()
    return d


def damage(data: bytes, how: tuple[str, int]) -> bytes:
    kind, k = how
    if kind == "truncate":
        return data[: k % len(data)]
    k %= 8 * len(data)
    b = bytearray(data)
    b[k // 8] ^= 1 << (k % 8)
    return bytes(b)


damages = st.tuples(st.sampled_from(["truncate", "flip"]), st.integers(0, 2**31))


def _copy(finished: Path, into: str) -> Path:
    shutil.copytree(finished / "out", Path(into) / "out")
    return Path(into) / "out"


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(how=damages)
def test_a_damaged_sweep_json_is_rebuilt_from_the_intact_runs(finished, how):
    with tempfile.TemporaryDirectory() as tmp:
        out = _copy(finished, tmp)
        stamp = out / "sweep.json"
        original = stamp.read_bytes()
        stamp.write_bytes(damage(original, how))
        notes: list[str] = []
        res = run_sweep(finished / "sweep.yaml", out, workers=1, notify=notes.append)  # never "different sweep"
        assert res.ran == 0 and res.skipped == 4  # nothing ran again, and no --force
        assert (out / "table.csv").read_bytes() == (finished / "out" / "table.csv").read_bytes()
        assert stamp.read_bytes() == original  # written again, whole
        if notes:
            assert len(notes) == 1 and "sweep.json is damaged" in notes[0] and "rebuilt" in notes[0]
            assert "4 of 4 runs intact" in notes[0]
        else:  # a flip that leaves the same content (1e-05 / 1E-05): nothing was damaged
            assert json.loads(damage(original, how)) == json.loads(original)
        assert res.notes == tuple(notes)


@settings(max_examples=4, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(how=damages, which=st.integers(0, 3))
def test_a_damaged_run_file_runs_again(finished, how, which):
    with tempfile.TemporaryDirectory() as tmp:
        out = _copy(finished, tmp)
        run_file = sorted((out / "runs").glob("*.json"))[which]
        original = run_file.read_bytes()
        run_file.write_bytes(damage(original, how))
        notes: list[str] = []
        res = run_sweep(finished / "sweep.yaml", out, workers=1, notify=notes.append)
        assert (out / "table.csv").read_bytes() == (finished / "out" / "table.csv").read_bytes()
        if notes:
            assert res.ran == 1 and res.skipped == 3
            assert "1 damaged run file(s)" in notes[0] and run_file.name in notes[0]
        else:  # the same content read back: intact
            assert res.ran == 0 and json.loads(damage(original, how)) == json.loads(original)


def test_a_lost_sweep_json_and_old_records_are_recovered_without_force(finished, tmp_path):
    out = _copy(finished, str(tmp_path))
    (out / "sweep.json").unlink()
    for p in (out / "runs").glob("*.json"):  # records as written before they carried checksums
        rec = json.loads(p.read_text())
        del rec["checksum"], rec["sweep_fingerprint"]
        p.write_text(json.dumps(rec))
    with pytest.warns(SweepWarning, match="sweep.json is missing beside 4 run file.*4 of 4 runs intact.*written befo"):
        res = run_sweep(finished / "sweep.yaml", out, workers=1)
    assert res.ran == 0 and (out / "table.csv").read_bytes() == (finished / "out" / "table.csv").read_bytes()


def test_an_intact_different_sweep_is_still_refused_and_a_stamped_foreign_run_is_not_used(finished, tmp_path):
    out = _copy(finished, str(tmp_path))
    other = tmp_path / "other"
    other.mkdir()
    path = write_sweep(other, duration=0.6, delays=[0, 0.02, 0.04], repeats=2)  # another grid: another sweep
    with pytest.raises(ScenarioError, match="different sweep"):
        run_sweep(path, out, workers=1)
    # the same sweep, damaged stamp, one run file claiming another sweep: not used, not deleted
    run_file = sorted((out / "runs").glob("*.json"))[0]
    rec = json.loads(run_file.read_text())
    rec["sweep_fingerprint"] = "0" * 64
    rec["checksum"] = record_checksum(rec)
    run_file.write_text(json.dumps(rec))
    (out / "sweep.json").write_text("{")
    notes: list[str] = []
    res = run_sweep(finished / "sweep.yaml", out, workers=1, notify=notes.append)
    assert res.ran == 1 and "1 run file(s) of another sweep not used (1 of them for runs of this plan" in notes[0]
    assert (out / "table.csv").read_bytes() == (finished / "out" / "table.csv").read_bytes()


# ---------------------------------------------------------------------------------------------------
# Item 4: a run too large for the machine is refused before it starts


def big(n_robots: int = 1000) -> dict:
    """A run of n robots on a circle and 9e6 output samples (within the schema's cap on samples): 8.6 TiB
    at 1000 robots, more than any machine that runs the tests has."""
    d = triangle_dict(duration=9000.0)
    d["output_step"] = 1e-3
    r = n_robots / math.pi
    d["robots"] = [{"pose": [r * math.cos(a) + 0.1, r * math.sin(a), 0.0], "place": [r * math.cos(a), r * math.sin(a)]}
                   for a in (2 * math.pi * k / n_robots for k in range(n_robots))]
    d["graph"] = {"topology": "ring"}
    return d


def test_a_run_that_cannot_fit_is_refused_with_the_numbers_before_any_work():
    sc = scenario_from_dict(big(), "test")
    t0 = time.perf_counter()
    with pytest.raises(TooLargeError) as info:
        simulate(sc)
    assert time.perf_counter() - t0 < 5  # refused up front, not after simulating
    text = str(info.value)
    est = info.value.estimate
    assert est.samples == output_samples(9000, 1e-3) == 9 * 10**6 + 1 and est.robots == 1000
    assert f"1000 robots x {est.samples} output samples x about {BYTES_PER_ROBOT_SAMPLE} bytes" in text
    assert "is available; refused before it starts" in text and "larger output_step" in text
    assert isinstance(info.value, ScenarioError)  # exit 2 at the command line


def test_the_implicit_solvers_jacobian_counts_and_is_named():
    d = triangle_dict(duration=1.0, integrator={"method": "Radau", "rtol": 1e-6, "atol": 1e-6})
    sc = scenario_from_dict(d, "test")
    est = estimate(sc)
    assert est.solver_bytes == 3 * 8 * 9**2
    with pytest.raises(TooLargeError, match=r"Radau's dense Jacobian and its factors, 3 x 9\^2 float64"):
        check_fits(sc, available=est.total_bytes - 1)
    assert check_fits(sc, available=est.total_bytes) == est


def test_output_samples_counts_the_grid():
    for duration, step in [(20, 0.05), (1, 0.3), (10, 0.1), (0.6, 0.02), (300, 0.01), (7.5, 2.5)]:
        assert output_samples(duration, step) == output_grid(duration, step).size


def test_no_shipped_scenario_is_refused():
    from vsform.config.load import load_scenario

    files = sorted([*ROOT.glob("scenarios/*.yaml"), *ROOT.glob("examples/scenarios/*"),
                    *ROOT.glob("studies/*/*.yaml")])
    assert len(files) > 20
    worst = 0
    for f in files:
        try:
            sc = load_scenario(f)
        except ScenarioError:
            continue  # not a scenario (a sweep or a tuning file)
        est = check_fits(sc)
        worst = max(worst, est.total_bytes)
    assert worst < 1 * 2**30  # each fits in 1 GiB, with the margins; no machine that runs the tests refuses


def test_a_sweep_with_a_run_that_cannot_fit_is_refused_before_any_run(tmp_path, monkeypatch):
    monkeypatch.setattr(planning, "available_memory", lambda: 2**30)  # a machine with 1 GiB left
    path = write_sweep(tmp_path, duration=0.6, delays=[], repeats=1,
                       grid={"duration": [0.6, 9000.0], "output_step": [0.02, 0.001]})
    with pytest.raises(TooLargeError, match=r"run 3 of the sweep \(duration=9000.0, output_step=0.02, repeat 1\): "
                       r"triangle: this run needs about 1.4 GiB .*3 robots x 450001 output samples.* but 1.0 GiB is "
                       "available"):
        run_sweep(path, tmp_path / "out", workers=1)
    assert not (tmp_path / "out" / "runs").exists()  # nothing ran


def test_budget_estimate_is_linear_in_robot_samples():
    a = estimate(scenario_from_dict(triangle_dict(duration=10.0), "t"))
    b = estimate(scenario_from_dict(triangle_dict(duration=20.0), "t"))
    assert b.per_sample_bytes - a.per_sample_bytes == 3 * 200 * BYTES_PER_ROBOT_SAMPLE
    assert a.index_pairs == 3 and np.all(np.array(a.index_seconds) < 1e-3)
