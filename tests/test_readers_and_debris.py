"""Readers that trust nothing, and writers that leave nothing behind (issue 19, items 5 and 6).

* Every reader -- ``vsform plot | report | animate DIR`` and :func:`vsform.load_result` -- turns a damaged
  result.nc (truncated anywhere, its header included; a flipped bit; a tail of zeros), summary.json or
  scenario.yaml into one line naming the file and exit 2, never a traceback; a file that still reads is
  the one written (the checksum of its content, verified on load).
* A run SIGKILLed midway leaves its ``.NAME.RANDOM.partial`` and owner file; the next run into the same
  parent removes them and says how much it freed, and never touches a live one. Two runs into one --out:
  the second is refused at its start. ``--force`` swaps the old run for the new one without the old one
  ever being absent, and a failure during the swap leaves the old one as it was.

Damage is made in the tests themselves (hypothesis over truncations and flipped bits; a real process
SIGKILLed). The drawing of figures and animations is stubbed in the hypothesis tests (they are about
reading), but the commands, their reading and their messages are the real ones; one real subprocess per
command checks the installed entry point.
"""

from __future__ import annotations

import itertools
import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import small_yaml
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

import vsform.io
import vsform.views.report
from vsform import cli
from vsform.cli import app, files
from vsform.errors import DamagedFileError, OutputBusyError
from vsform.result import CHECKSUM_ATTR, Result, load_result

SMALL = small_yaml("debris-small", 1, perturbed=False, right="ríght")

# A run that lasts (a tight tolerance over a long duration) while its check stays quick: it is killed.
LONG = SMALL.replace("name: debris-small", "name: debris-long").replace("duration: 1", "duration: 10000").replace(
    "output_step: 0.1", "output_step: 10") + "integrator: {method: DOP853, rtol: 1.0e-12, atol: 1.0e-12}\n"

SETTINGS = settings(max_examples=40, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])


def invoke(*args: object):
    return CliRunner().invoke(app, [str(a) for a in args])


def vsform_process(*args: object, cwd: Path) -> subprocess.Popen:
    env = dict(os.environ, MPLBACKEND="Agg", COLUMNS="200")
    return subprocess.Popen([sys.executable, "-m", "vsform.cli", *map(str, args)], cwd=cwd, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def debris(directory: Path) -> list[str]:
    """Temporary files and folders of vsform left in ``directory``."""
    return sorted(p.name for p in directory.iterdir()
                  if p.name.startswith(".") and re.search(r"\.(partial|old|owner|lock|tmp)$", p.name))


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    """A small run written by `vsform run` (result.nc with its checksum, summary.json, scenario.yaml)."""
    base = tmp_path_factory.mktemp("readers")
    (base / "small.yaml").write_text(SMALL, encoding="utf-8")
    res = invoke("run", base / "small.yaml", "--out", base / "run", "--no-figures")
    assert res.exit_code == 0, res.output
    return base / "run"


def same_content(a: Result, b: Result) -> bool:
    arrays = ("t", "pose", "velocity", "desired", "desired_velocity", "error", "place", "force", "velocity_error")
    for name in arrays:
        x, y = getattr(a, name), getattr(b, name)
        if (x is None) != (y is None) or (x is not None and not np.array_equal(x, y, equal_nan=True)):
            return False
    return (a.names, a.law, a.scenario, a.info) == (b.names, b.law, b.scenario, b.info)


def damaged(data: bytes, kind: str, at: int, bit: int = 0) -> bytes:
    """``data`` truncated at ``at``, with one bit flipped there, or with zeros from there to the end."""
    at %= len(data)
    if kind == "truncate":
        return data[:at]
    b = bytearray(data)
    if kind == "flip":
        b[at] ^= 1 << bit
    else:
        b[at:] = bytes(len(b) - at)
    return bytes(b)


# positions anywhere, and often inside the header (the first ~2.3 kB of this small file)
POSITION = st.one_of(st.integers(0, 2400), st.integers(0, 1 << 20))
DAMAGE = st.tuples(st.sampled_from(["truncate", "flip", "zeros"]), POSITION, st.integers(0, 7))
COUNTER = itertools.count()


# ---------------------------------------------------------------------------------------------------
# Item 5: readers trust their files
# ---------------------------------------------------------------------------------------------------


@settings(SETTINGS, max_examples=150)
@given(damage=DAMAGE)
def test_load_result_tells_damage_or_reads_what_was_written(run_dir, tmp_path_factory, damage):
    """Any truncation, flipped bit or tail of zeros: a DamagedFileError of one line naming the file, or
    (a byte netCDF does not use: padding, an unused count) exactly the run written."""
    data = (run_dir / "result.nc").read_bytes()
    bad = damaged(data, *damage)
    path = tmp_path_factory.getbasetemp() / f"damaged-{next(COUNTER)}.nc"
    path.write_bytes(bad)
    try:
        back = load_result(path)
        event("read: the same run")
    except DamagedFileError as exc:
        event(f"damaged ({damage[0]})")
        text = str(exc)
        assert text.startswith(f"{path}: damaged file: ") and "\n" not in text, text
    else:
        assert same_content(back, load_result(run_dir / "result.nc")), damage
    finally:
        path.unlink()


def _stub_drawing(mp: pytest.MonkeyPatch) -> None:
    """The figures and the animation are not drawn (these tests are about reading)."""
    mp.setattr(cli, "standard_figures", lambda result, directory: [])

    def fake_animate(result, target, **kwargs):
        Path(target).write_bytes(b"stub")
        return Path(target)

    mp.setattr(cli, "animate", fake_animate)


@settings(SETTINGS, max_examples=45)
@given(command=st.sampled_from(["plot", "report", "animate"]), damage=DAMAGE)
def test_plot_report_animate_of_a_damaged_result_one_line_exit_2(run_dir, tmp_path_factory, command, damage):
    directory = tmp_path_factory.getbasetemp() / f"cli-{next(COUNTER)}"
    directory.mkdir()
    shutil.copy(run_dir / "summary.json", directory / "summary.json")
    (directory / "result.nc").write_bytes(damaged((run_dir / "result.nc").read_bytes(), *damage))
    with pytest.MonkeyPatch.context() as mp:
        _stub_drawing(mp)
        res = invoke(command, directory, "--force")
    event(f"{command} exit {res.exit_code}")
    assert "Traceback" not in res.output
    if res.exit_code == 2:
        lines = res.output.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith(f"error: {directory / 'result.nc'}: damaged file: "), res.output
    else:
        assert res.exit_code == 0, res.output
        assert same_content(load_result(directory / "result.nc"), load_result(run_dir / "result.nc"))
    shutil.rmtree(directory)


@settings(SETTINGS, max_examples=30)
@given(damage=DAMAGE)
def test_report_of_a_damaged_summary_one_line_exit_2(run_dir, tmp_path_factory, damage):
    directory = tmp_path_factory.getbasetemp() / f"summary-{next(COUNTER)}"
    directory.mkdir()
    shutil.copy(run_dir / "result.nc", directory / "result.nc")
    (directory / "summary.json").write_bytes(damaged((run_dir / "summary.json").read_bytes(), *damage))
    res = invoke("report", directory, "--force")
    event(f"exit {res.exit_code}")
    assert "Traceback" not in res.output
    if res.exit_code == 2:
        lines = res.output.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith(f"error: {directory / 'summary.json'}: "), res.output
    else:  # a flip that leaves valid JSON of the same shape (a digit, a letter of a name)
        assert res.exit_code == 0, res.output
    shutil.rmtree(directory)


@settings(SETTINGS, max_examples=30)
@given(damage=DAMAGE)
def test_check_of_a_damaged_scenario_yaml_names_the_file(run_dir, tmp_path_factory, damage):
    """The run's scenario.yaml is read back by `vsform check` / `vsform run`: a damaged one is bad input
    (exit 2) whose message names the file (a validation error lists each problem on a line of its own,
    each naming the file; a YAML syntax error adds its line and caret), never a traceback."""
    path = tmp_path_factory.getbasetemp() / f"scenario-{next(COUNTER)}.yaml"
    path.write_bytes(damaged((run_dir / "scenario.yaml").read_bytes(), *damage))
    res = invoke("check", path)
    event(f"exit {res.exit_code}")
    assert "Traceback" not in res.output and res.exit_code in (0, 1, 2), res.output
    if res.exit_code == 2:
        assert res.output.startswith(f"error: {path}"), res.output
    path.unlink()


def test_the_checksum_detects_zeroed_arrays_and_old_files_still_load(run_dir, tmp_path):
    data = (run_dir / "result.nc").read_bytes()
    good = load_result(run_dir / "result.nc")
    # the second half of the file zeroed
    half = tmp_path / "half.nc"
    half.write_bytes(damaged(data, "zeros", len(data) // 2))
    with pytest.raises(DamagedFileError, match=r"half\.nc: damaged file: its content fails its checksum"):
        load_result(half)
    # only the pose's values zeroed, the header intact: nothing but the checksum can tell
    start = data.find(good.pose.astype(">f8").tobytes())
    assert start > 0
    pose = tmp_path / "pose.nc"
    pose.write_bytes(data[:start] + bytes(good.pose.nbytes) + data[start + good.pose.nbytes:])
    with pytest.raises(DamagedFileError, match="fails its checksum"):
        load_result(pose)
    # a file of format 1 (before checksums) still loads, without the verification (docs/outputs.md)
    ds = good.to_xarray()
    assert ds.attrs["vsform_format"] == 1 and CHECKSUM_ATTR not in ds.attrs
    old = tmp_path / "old.nc"
    ds.to_netcdf(old, engine="scipy")
    assert same_content(load_result(old), good)
    old_bytes = old.read_bytes()
    start = old_bytes.find(good.pose.astype(">f8").tobytes())
    old.write_bytes(old_bytes[:start] + bytes(good.pose.nbytes) + old_bytes[start + good.pose.nbytes:])
    assert not load_result(old).pose.any()  # read as it is: format 1 has nothing to verify against
    # format 2 without its checksum (a flipped byte in the attribute's name) is damage, not format 1
    ds.attrs["vsform_format"] = 2
    ds.to_netcdf(tmp_path / "nosum.nc", engine="scipy")
    with pytest.raises(DamagedFileError, match=r"checksum .* is missing"):
        load_result(tmp_path / "nosum.nc")
    # not netCDF at all
    (tmp_path / "text.nc").write_text("hello")
    with pytest.raises(DamagedFileError, match="not a vsform result"):
        load_result(tmp_path / "text.nc")


def test_saving_flushes_the_file_and_its_directory(tmp_path, monkeypatch, run_dir):
    synced: list[str] = []
    real = os.fsync

    def spy(fd: int) -> None:
        synced.append(os.readlink(f"/proc/self/fd/{fd}") if os.path.exists("/proc/self/fd") else str(fd))
        real(fd)

    monkeypatch.setattr(vsform.io.os, "fsync", spy)
    load_result(run_dir / "result.nc").save(tmp_path / "r.nc")
    assert any(re.search(r"/\.r\.nc\.[^/]+\.tmp$", s) for s in synced), synced  # the file, before its rename
    assert str(tmp_path) in synced  # then the directory holding the new name


def test_the_installed_commands_on_a_damaged_file(run_dir, tmp_path):
    """The real entry point, as a user runs it: one line on stderr, exit 2, for each reader."""
    directory = tmp_path / "run"
    shutil.copytree(run_dir, directory)
    data = (run_dir / "result.nc").read_bytes()
    (directory / "result.nc").write_bytes(data[:700])  # inside the header
    procs = {c: vsform_process(c, directory, cwd=tmp_path) for c in ("plot", "report", "animate")}
    for command, proc in procs.items():
        out, err = proc.communicate(timeout=240)
        assert proc.returncode == 2, (command, out, err)
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith(f"error: {directory / 'result.nc'}: damaged file: "), err


# ---------------------------------------------------------------------------------------------------
# Item 6: debris and races
# ---------------------------------------------------------------------------------------------------


def _wait_for(predicate, timeout: float, what: str) -> None:
    end = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > end:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.2)


def test_killed_run_debris_cleaned_live_one_untouched_second_writer_refused(tmp_path):
    """A real `vsform run`: while it runs, a second run into its --out is refused at once and a run into
    the same parent leaves its partial folder alone; SIGKILLed, its debris is removed by the next run into
    that parent, which says how much it freed, and its stale lock is taken over."""
    (tmp_path / "long.yaml").write_text(LONG, encoding="utf-8")
    (tmp_path / "small.yaml").write_text(SMALL, encoding="utf-8")
    parent = tmp_path / "runs"
    parent.mkdir()
    proc = vsform_process("run", tmp_path / "long.yaml", "--out", parent / "x", "--no-figures", cwd=tmp_path)
    try:
        _wait_for(lambda: any(parent.glob(".x.*.partial")) or proc.poll() is not None, 180, "the run to start")
        assert proc.poll() is None, proc.communicate()
        (partial,) = parent.glob(".x.*.partial")
        owner = partial.with_name(partial.name.replace(".partial", ".owner"))
        record = json.loads(owner.read_text())
        assert record["pid"] == proc.pid and record["host"] == socket.gethostname() and record["target"] == "x"
        (partial / "half-written.bin").write_bytes(os.urandom(1 << 20))  # as if the run had written 1 MB

        t0 = time.monotonic()
        second = invoke("run", tmp_path / "small.yaml", "--out", parent / "x")
        assert second.exit_code == 2, second.output
        assert f"--out {parent / 'x'}: another vsform process (pid {proc.pid} on " in second.output
        assert second.output.count("\n") == 1 and "wait for it to end" in second.output
        assert time.monotonic() - t0 < 60 and proc.poll() is None  # told at the start, while the first runs

        beside = invoke("run", tmp_path / "small.yaml", "--out", parent / "y", "--no-figures")
        assert beside.exit_code == 0, beside.output
        assert "removed" not in beside.output and partial.is_dir() and owner.is_file()  # live: untouched
        assert proc.poll() is None, "the long run ended before it was killed; make it longer"
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.communicate()
    assert partial.is_dir() and owner.is_file() and (parent / ".x.lock").is_file()  # what SIGKILL leaves

    again = invoke("run", tmp_path / "small.yaml", "--out", parent / "x", "--no-figures")
    assert again.exit_code == 0, again.output  # the stale lock of the dead run taken over
    m = re.search(r"note: removed 1 temporary folder\(s\) of killed vsform runs in (.+)/ \((.+)\): ([\d.]+) MB "
                  "freed", again.output)
    assert m and m.group(1) == str(parent) and m.group(2) == partial.name and float(m.group(3)) >= 1.0, again.output
    assert debris(parent) == [] and (parent / "x" / "result.nc").is_file()


def _dead_owner(tmp_path: Path, target: str) -> dict:
    """An owner record of a process of this host that has ended."""
    done = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    return {"pid": int(done.stdout), "host": socket.gethostname(), "boot_id": files._boot_id(), "start": "1",
            "target": target, "since": "earlier", "command": "vsform run"}


def test_clean_stale_judges_owners(tmp_path):
    """Dead owner: removed (and a target a killed swap had moved aside put back); live owner, another
    host's, or none (an older vsform): left, the last two listed."""
    (tmp_path / "keep").mkdir()

    def leave(stem: str, owner: dict | None, suffix: str = ".partial") -> Path:
        d = tmp_path / f"{stem}{suffix}"
        d.mkdir()
        (d / "data").write_bytes(b"x" * 5000)
        if owner is not None:
            (tmp_path / f"{stem}.owner").write_text(json.dumps(owner))
        return d

    dead = leave(".a.dead1", _dead_owner(tmp_path, "a"))
    live = leave(".b.live1", files.owner_record(tmp_path / "b"))
    other = leave(".c.host1", {**files.owner_record(tmp_path / "c"), "host": "elsewhere.invalid"})
    orphan = leave(".d.none1", None)
    reused = leave(".e.pid1", {**files.owner_record(tmp_path / "e"), "start": "-1"})  # our pid, not our start
    aside = leave(".moved.swap1", _dead_owner(tmp_path, "moved"), ".old")  # killed between two renames
    found = files.clean_stale(tmp_path)
    assert not dead.exists() and not reused.exists() and not aside.exists()
    assert sorted(found.removed) == sorted([dead.name, reused.name])
    assert found.restored == ["moved"] and (tmp_path / "moved" / "data").is_file()
    assert live.is_dir() and other.is_dir() and orphan.is_dir()
    assert sorted(found.unknown) == sorted([other.name, orphan.name])
    assert found.freed > 0 and "freed" in found.text() and "put back moved" in found.text()
    assert sorted(p.name for p in tmp_path.glob(".*.owner")) == [".b.live1.owner", ".c.host1.owner"]


def _old_run(run_dir: Path, tmp_path: Path) -> tuple[Path, dict[str, bytes]]:
    target = tmp_path / "out"
    shutil.copytree(run_dir, target)
    (target / "notes.txt").write_text("mine")
    return target, {p.name: p.read_bytes() for p in target.iterdir()}


def test_force_keeps_the_old_run_until_the_new_one_is_complete(run_dir, tmp_path, monkeypatch):
    target, before = _old_run(run_dir, tmp_path)
    (tmp_path / "small.yaml").write_text(SMALL.replace("duration: 1", "duration: 2"), encoding="utf-8")
    seen: list[str] = []
    real_simulate, real_swap = cli.simulate, files.swap_in

    def simulate(sc, **kw):  # while the new run is computed, the old one is there, whole
        assert {p.name: p.read_bytes() for p in target.iterdir()} == before
        seen.append("simulated")
        return real_simulate(sc, **kw)

    def swap_in(new, path, aside):  # at the swap, the new one is complete and the old one still whole
        assert {"result.nc", "summary.json", "scenario.yaml", "notes.txt"} <= {p.name for p in new.iterdir()}
        assert {p.name: p.read_bytes() for p in path.iterdir()} == before
        real_swap(new, path, aside)
        assert load_result(path / "result.nc").t[-1] == 2.0
        seen.append("swapped")

    monkeypatch.setattr(cli, "simulate", simulate)
    monkeypatch.setattr(files, "swap_in", swap_in)
    res = invoke("run", tmp_path / "small.yaml", "--out", target, "--force", "--no-figures")
    assert res.exit_code == 0, res.output
    assert seen == ["simulated", "swapped"] and (target / "notes.txt").read_text() == "mine"
    assert debris(tmp_path) == []


@pytest.mark.parametrize("exchange", [True, False], ids=["renameat2-exchange", "two-renames"])
def test_a_failure_mid_swap_leaves_the_old_run(run_dir, tmp_path, monkeypatch, exchange):
    """The swap fails at its step (the exchange itself; or, without RENAME_EXCHANGE, the rename of the new
    run into place after the old one was moved aside): the old run is where it was, whole, and nothing
    is left behind."""
    target, before = _old_run(run_dir, tmp_path)
    (tmp_path / "small.yaml").write_text(SMALL, encoding="utf-8")
    real_replace = os.replace

    def fail_exchange(a, b):
        assert target.is_dir()
        raise OSError(5, "Input/output error", str(b))

    def fail_rename_in(src, dst):
        if Path(src).name.endswith(".partial") and Path(dst) == target:
            assert not target.exists() and any(tmp_path.glob(".out.*.old"))  # the old one is aside
            raise OSError(5, "Input/output error", str(dst))
        return real_replace(src, dst)

    if exchange:
        if files._renameat2() is None:
            pytest.skip("no renameat2 here")
        monkeypatch.setattr(files, "exchange", fail_exchange)
    else:
        monkeypatch.setattr(files, "exchange", lambda a, b: False)
        monkeypatch.setattr(files.os, "replace", fail_rename_in)
    res = invoke("run", tmp_path / "small.yaml", "--out", target, "--force", "--no-figures")
    assert res.exit_code == 2 and "Input/output error" in res.output, res.output
    assert {p.name: p.read_bytes() for p in target.iterdir()} == before
    assert debris(tmp_path) == []


def test_the_swap_is_one_step_where_the_system_can(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    (a / "new").write_text("new")
    (b / "old").write_text("old")
    files.swap_in(a, b, tmp_path / "aside")
    assert (b / "new").read_text() == "new"
    if files._renameat2() is not None and not (tmp_path / "aside").exists():
        assert (a / "old").read_text() == "old"  # exchanged: the old one at the new one's name
    else:
        assert (tmp_path / "aside" / "old").read_text() == "old"


def test_output_lock_refuses_a_second_holder_and_is_removed(tmp_path):
    target = tmp_path / "out"
    with files.output_lock(target):
        lock = tmp_path / ".out.lock"
        assert json.loads(lock.read_text())["pid"] == os.getpid()
        busy = re.escape(f"--out {target}: another vsform process (pid {os.getpid()}")
        with pytest.raises(OutputBusyError, match=busy), files.output_lock(target):
            pass
    assert not lock.exists()
    with files.output_lock(target):  # free again
        pass


def test_without_flock_the_lock_is_an_exclusive_file_taken_over_from_a_dead_owner(tmp_path, monkeypatch):
    monkeypatch.setattr(files, "fcntl", None)
    target, lock = tmp_path / "out", tmp_path / ".out.lock"
    with files.output_lock(target), pytest.raises(OutputBusyError, match=f"pid {os.getpid()}"), \
            files.output_lock(target):
        pass
    assert not lock.exists()
    lock.write_text(json.dumps(_dead_owner(tmp_path, "out")))  # left by a killed holder
    with files.output_lock(target):
        assert json.loads(lock.read_text())["pid"] == os.getpid()
    assert not lock.exists()
