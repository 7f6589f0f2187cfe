"""Running a sweep: the units of work (:class:`BatchTask`) run in a worker (:func:`run_batch`), in this
process, a local process pool or on Dask, and :func:`run_sweep`, which plans, resumes from the store,
runs what is left and writes the table; :func:`report_runs` simulates named runs again with their reports.

Stopping. SIGINT and SIGTERM stop a sweep the same way (:func:`stop_signals`): the runs in flight are
abandoned, the pool's workers are killed, the table of what finished is written and
:class:`SweepInterrupted` (a ``KeyboardInterrupt``) says how many runs are done; the same command
resumes. A SIGKILL leaves no table (nothing can run), but every finished run's file, and the workers die
with the sweep (:func:`die_with_parent`): none is left behind, and neither is multiprocessing's resource
tracker, which ends once the last process holding its pipe is gone.

Laws, plants, references and metrics of your own (issue 17). A run that names one goes to ``simulate``
(engine kind ``auto``; ``ensemble`` refuses it by name, :func:`vsform.engine.ensemble.unsupported_features`).
The pool's workers are spawned: they find installed entry points themselves, but not what
:func:`vsform.register` added to this process, so each unit of work carries those the sweep names by
reference (:class:`Registration`, module and qualified name) and the worker registers them again
(:func:`install`) before it runs. One that cannot be named so (defined in a function, or in ``__main__``
of an interactive session) is refused before any run starts (:func:`worker_registrations`).
"""

from __future__ import annotations

import contextlib
import ctypes
import dataclasses
import importlib
import multiprocessing as mp
import os
import signal
import sys
import threading
import time
import warnings
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vsform import registry
from vsform.cluster import dask_client
from vsform.config.extensions import named_extensions
from vsform.config.load import scenario_from_dict
from vsform.config.scenario import Scenario
from vsform.core.tracking import tracking_error
from vsform.engine import EngineOptions, Ensemble, run_ensemble
from vsform.errors import ScenarioError, SimulationError
from vsform.sim.run import simulate
from vsform.sweep.planning import Route, RunSpec, batches, describe_run, plan, route, scenario_of
from vsform.sweep.spec import EngineSpec, MetricOptions, Sweep, load_sweep
from vsform.sweep.store import fingerprint, prepare, scan_records, write_record
from vsform.sweep.table import METRICS, Recorded, run_metrics, table_columns, table_rows, write_tables
from vsform.views.report import write_report


@dataclass(frozen=True)
class RunTask:
    """What a worker needs to run one :class:`~vsform.sweep.planning.RunSpec` (picklable, self-contained)."""

    spec: RunSpec
    base: dict[str, Any]
    source: str
    metrics: MetricOptions


@dataclass(frozen=True)
class Registration:
    """A factory registered from Python (:func:`vsform.register`), by reference, for a worker process:
    ``module``'s attribute ``qualname`` registered as ``key`` in ``group`` (:func:`install`)."""

    group: str
    key: str
    module: str
    qualname: str


def _resolve(module: str, qualname: str) -> Any:
    obj: Any = importlib.import_module(module)
    for part in qualname.split("."):
        obj = getattr(obj, part)
    return obj


def reference_of(entry: registry.Entry) -> Registration | str:
    """``entry`` by reference, or why a spawned worker could not import it."""
    f = entry.factory
    module, qualname = getattr(f, "__module__", None), getattr(f, "__qualname__", None)
    if not isinstance(module, str) or not isinstance(qualname, str):
        return f"a {type(f).__name__} object has no module-level name"
    if "<locals>" in qualname or "<lambda>" in qualname:
        return f"{module}.{qualname} is defined inside a function"
    if module == "__main__" and getattr(sys.modules.get("__main__"), "__file__", None) is None:
        return f"{qualname} is defined in __main__ of an interactive session"
    try:
        same = _resolve(module, qualname) is f
    except Exception:
        same = False
    if not same:
        return f"{module}.{qualname} does not name it"
    return Registration(entry.group, entry.key, module, qualname)


def install(registrations: Sequence[Registration]) -> None:
    """Register ``registrations`` in this process (a worker), each from its module.

    Raises
    ------
    ScenarioError
        Naming the key and the module, if the worker cannot import it.
    """
    for r in registrations:
        try:
            factory = _resolve(r.module, r.qualname)
        except Exception as exc:
            raise ScenarioError(f"sweep worker: {r.key!r} ({r.group}, registered from Python as "
                                f"{r.module}.{r.qualname}) cannot be imported in a worker process: "
                                f"{type(exc).__name__}: {exc}; define it at the top level of a module that the "
                                "workers can import, or run the sweep in this process (workers=1)") from None
        registry.register(r.group, r.key, factory, replace=True)


def _strings(value: Any) -> Iterator[str]:
    if isinstance(value, str):
        yield value
    elif isinstance(value, dict):
        for v in value.values():
            yield from _strings(v)
    elif isinstance(value, list | tuple):
        for v in value:
            yield from _strings(v)


def worker_registrations(sweep: Sweep, base: dict[str, Any], source: str, todo: Sequence[tuple[RunSpec, Route]],
                         path: str | Path) -> tuple[Registration, ...]:
    """What the pool's workers must register (the module docstring): every key registered from Python in
    this process that the sweep may name (it appears in the base scenario or an override value), by reference.

    Raises
    ------
    ScenarioError
        ``SWEEP: run K (...): FIELD: KEY ...``, before any run starts, if a run names a key whose factory a
        worker cannot import (:func:`reference_of` says why), with what to do instead.
    """
    texts = list(_strings([base, sweep.model_dump(mode="json", include={"set", "cases", "grid", "samples"})]))
    found: list[Registration] = []
    unnamed: dict[tuple[str, str], str] = {}
    for group in registry.GROUPS:
        for key in registry.keys(group):
            if not any(key in text for text in texts):
                continue
            entry = registry.lookup(group, key)
            if entry.origin != "python":
                continue  # an entry point: the workers find it themselves
            ref = reference_of(entry)
            if isinstance(ref, Registration):
                found.append(ref)
            else:
                unnamed[(group, key)] = ref
    if unnamed:  # refuse only if a run does name it (a key may appear in the texts for another reason)
        for spec, r in todo:
            sc = r.scenario if r.scenario is not None else scenario_of(spec, base, source)
            for where, group, key in named_extensions(sc):
                why = unnamed.get((group, key))
                if why is not None:
                    raise ScenarioError(
                        f"{path}: run {spec.index + 1} ({describe_run(spec)}): {where}: {key!r} is registered from "
                        f"Python, and the sweep's worker processes cannot import it ({why}); define it at the top "
                        "level of a module and import it from there, or run the sweep in this process (workers=1)")
    return tuple(found)


@dataclass(frozen=True)
class BatchTask:
    """A unit of work: runs of one structure for the fixed-step engine (``engine`` set, advanced together
    as one :class:`vsform.engine.Ensemble`), or one run for :func:`vsform.sim.run.simulate` (``engine``
    None). Picklable and self-contained, like :class:`RunTask`."""

    specs: tuple[RunSpec, ...]
    base: dict[str, Any]
    source: str
    metrics: MetricOptions
    engine: EngineOptions | None = None
    scenarios: tuple[Scenario, ...] = ()  # validated by the planner; empty: built from the overrides
    registrations: tuple[Registration, ...] = ()  # what a worker registers first (:func:`install`)


@dataclass(frozen=True)
class SweepOutcome:
    """What :func:`run_sweep` did."""

    directory: Path
    total: int
    ran: int
    skipped: int
    diverged: int
    table_csv: Path
    table_parquet: Path | None
    rows: list[dict[str, Any]] = field(default_factory=list)
    notes: tuple[str, ...] = ()  # what was found wrong with the store and done about it (also given to notify)


class SweepInterrupted(KeyboardInterrupt):
    """A sweep stopped by SIGINT or SIGTERM, after writing the table of the runs that finished. Its text
    says which signal, how many runs are done and that the same command resumes; ``done``, ``total``,
    ``table`` and ``signal_name`` give the same as data."""

    def __init__(self, text: str, *, done: int = 0, total: int = 0, table: Path | None = None,
                 signal_name: str = "SIGINT") -> None:
        super().__init__(text)
        self.done, self.total, self.table, self.signal_name = done, total, table, signal_name


class SweepWarning(UserWarning):
    """A note about the sweep's store (a damaged sweep.json rebuilt, damaged run files run again), issued
    when :func:`run_sweep` is given no ``notify``."""


def engine_options(engine: EngineSpec, workers: int = 1) -> EngineOptions:
    """The :class:`vsform.engine.EngineOptions` of a sweep's fixed-step runs (``engine.step`` given).

    ``workers`` processes share the machine's cores: each engine gets its share of threads (all of them in
    one process), not every core each -- the results are the same for any thread count."""
    if engine.step is None:
        raise ValueError("engine_options: the sweep has no engine.step")
    threads = None if workers <= 1 else max(1, (os.cpu_count() or 1) // workers)
    return EngineOptions(step=float(engine.step), law_evaluation=engine.law_evaluation, backend=engine.backend,
                         threads=threads)


def run_one(task: RunTask) -> dict[str, Any]:
    """Run one planned run (in a worker): simulate, measure, return its record (plain data)."""
    spec = task.spec
    t0 = time.perf_counter()
    sc = scenario_from_dict(task.base, task.source, spec.overrides)
    status, error = "ok", None
    try:
        result = simulate(sc)
        metrics = run_metrics(result, task.metrics)
        info = {k: v for k, v in result.info.items() if k in ("network", "loop", "baseline", "commands_lost")}
    except SimulationError as exc:
        status, error = "diverged", str(exc)
        metrics = dict.fromkeys(METRICS, float("nan"))
        info = {}
    return _record(spec, status, error, metrics, info, time.perf_counter() - t0, "adaptive")


def _record(spec: RunSpec, status: str, error: str | None, metrics: dict[str, float], info: dict[str, Any],
            wall: float, engine: str) -> dict[str, Any]:
    return {
        "run": spec.index, "run_id": spec.run_id, "case": spec.case, "values": [list(v) for v in spec.values],
        "repeat": spec.repeat, "seed": spec.seed, "overrides": list(spec.overrides), "status": status,
        "error": error, "metrics": metrics, "info": info, "wall_s": wall, "engine": engine,
    }


def ensemble_recorded(scenarios: Sequence[Scenario], options: EngineOptions) -> list[Recorded]:
    """Run scenarios of one structure as one ensemble of the fixed-step engine and record what the
    metrics need (:class:`~vsform.sweep.table.Recorded`), member by member.

    Raises
    ------
    SimulationError
        If a member diverges or a desired speed vanishes.
    ScenarioError
        If a scenario uses a key the engine does not implement, or the structures differ.
    """
    ens = Ensemble.from_scenarios(scenarios)
    out = run_ensemble(ens, options)
    assert ens.systems is not None  # from_scenarios builds them (the field is optional for other ensembles)
    desired: dict[int, Any] = {}  # by formation object: members built on one share it
    recorded = []
    info = {"engine": {**out.info, "batch": len(scenarios)}}
    for b, (system, sc) in enumerate(zip(ens.systems, scenarios, strict=True)):
        f = system.formation
        d = desired.get(id(f))
        if d is None:
            d = desired[id(f)] = f.desired(out.t)
        states = out.member(b)
        recorded.append(Recorded(out.t, states[..., :3].copy(), np.ascontiguousarray(d.place),
                                 tracking_error(states[..., :3], d.x, d.y, d.theta), sc.to_dict(), info))
    return recorded


def run_batch(task: BatchTask) -> list[dict[str, Any]]:
    """Run one unit of work (in a worker) and return its runs' records, in the order of ``task.specs``.

    Fixed-step runs are advanced together as one ensemble (:func:`ensemble_recorded`) and measured by
    :func:`~vsform.sweep.table.run_metrics`; the rows are those of :func:`vsform.engine.run` and
    ``run_metrics`` one by one (the members of an ensemble do not interact; tested). If a member diverges,
    every member is run again alone, so that the others keep their rows and the diverged one is named.
    ``wall_s`` is the batch's wall time shared equally among its runs. The task's ``registrations`` are
    registered first (:func:`install`).
    """
    install(task.registrations)
    if task.engine is None:
        return [run_one(RunTask(spec, task.base, task.source, task.metrics)) for spec in task.specs]
    t0 = time.perf_counter()
    scenarios = (list(task.scenarios) if task.scenarios
                 else [scenario_from_dict(task.base, task.source, spec.overrides) for spec in task.specs])
    try:
        recorded = ensemble_recorded(scenarios, task.engine)
    except SimulationError:
        recorded = None
    if recorded is not None:
        wall = (time.perf_counter() - t0) / len(scenarios)
        return [_record(spec, "ok", None, run_metrics(rec, task.metrics), rec.info, wall, "fixed")
                for spec, rec in zip(task.specs, recorded, strict=True)]
    records = []
    for spec, sc in zip(task.specs, scenarios, strict=True):
        t1 = time.perf_counter()
        try:
            (one,) = ensemble_recorded([sc], task.engine)
            status, error, metrics, info = "ok", None, run_metrics(one, task.metrics), one.info
        except SimulationError as exc:
            status, error, metrics, info = "diverged", str(exc), dict.fromkeys(METRICS, float("nan")), {}
        records.append(_record(spec, status, error, metrics, info, time.perf_counter() - t1, "fixed"))
    return records


def _serial(tasks: Sequence[BatchTask]) -> Iterator[list[dict[str, Any]]]:
    for task in tasks:
        yield run_batch(task)


PR_SET_PDEATHSIG = 1
"""prctl(2) option: the signal the kernel sends this process when the thread that created it exits."""

PARENT_POLL_S = 1.0
"""How often a worker without prctl checks that its parent is alive [s]."""


def die_with_parent(parent: int) -> str:
    """Make this process (a pool worker) end when ``parent`` does; returns how: ``"prctl"`` or ``"poll"``.

    On Linux, ``prctl(PR_SET_PDEATHSIG, SIGKILL)`` through ctypes: the kernel kills the worker the moment
    its parent dies, however it died (SIGKILL included), whatever the worker is doing (a compiled kernel
    that holds the GIL, a blocking call); then ``os.getppid()`` is checked once, for a parent that died
    before the call. Elsewhere (no such call: macOS, Windows), or if the call fails, a daemon thread polls
    ``os.getppid()`` every :data:`PARENT_POLL_S` and ends the process when the parent is gone -- portable,
    but up to a second late and only while the worker lets Python threads run. The worker writes nothing
    (its records go back to the parent, which writes them), so it can end abruptly.
    """
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            ok = libc.prctl(ctypes.c_int(PR_SET_PDEATHSIG), ctypes.c_ulong(int(signal.SIGKILL)), ctypes.c_ulong(0),
                            ctypes.c_ulong(0), ctypes.c_ulong(0)) == 0
        except (OSError, AttributeError):
            ok = False
        if ok:
            if os.getppid() != parent:  # the parent died before the call
                os._exit(1)
            return "prctl"

    def watch() -> None:
        while True:
            if os.getppid() != parent:
                os._exit(1)
            time.sleep(PARENT_POLL_S)

    threading.Thread(target=watch, name="vsform-parent-watch", daemon=True).start()
    return "poll"


def _worker_init(parent: int) -> None:
    """Each pool worker: die with the sweep (:func:`die_with_parent`), and leave SIGINT to it (a Ctrl-C
    reaches the whole process group; the parent stops the sweep and kills its workers)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    die_with_parent(parent)


def _kill_pool(ex: ProcessPoolExecutor, futures: Sequence[Future]) -> None:
    """Abandon a pool now: cancel what has not started, kill the workers (what they were running is lost;
    its runs run again on a restart), and reap them."""
    for f in futures:
        f.cancel()
    procs = list((getattr(ex, "_processes", None) or {}).values())  # no public handle before Python 3.14
    for p in procs:
        with contextlib.suppress(OSError, ValueError):
            p.kill()
    ex.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        with contextlib.suppress(OSError, ValueError, AssertionError):
            p.join(timeout=5)


@contextlib.contextmanager
def _sigint_ignored_by_new_workers() -> Iterator[None]:
    """SIGINT ignored while the pool spawns its workers, which inherit the disposition through fork and
    exec (Python then leaves it ignored): a Ctrl-C that reaches the process group while a worker is still
    importing never prints its traceback. The parent's own handler is back once the workers are started
    (a few milliseconds; a Ctrl-C within them is lost: press it again)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _pool(tasks: Sequence[BatchTask], workers: int) -> Iterator[list[dict[str, Any]]]:
    ex: ProcessPoolExecutor | None = None
    futures: list[Future] = []
    finished = False
    try:
        with _sigint_ignored_by_new_workers():  # the submits spawn the workers, in this thread
            ex = ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"),
                                     initializer=_worker_init, initargs=(os.getpid(),))
            futures = [ex.submit(run_batch, t) for t in tasks]
        for f in as_completed(futures):
            try:
                recs = f.result()
            except BrokenProcessPool:
                raise SimulationError("a worker process of the sweep died (killed, or out of memory) while running; "
                                      "the runs that finished are kept: run the same command again to resume") from None
            yield recs
        finished = True
    finally:
        if ex is not None and finished:
            ex.shutdown(wait=True)
        elif ex is not None:  # interrupted, an error, or the consumer stopped early: nothing may outlive the sweep
            _kill_pool(ex, futures)


def _dask(tasks: Sequence[BatchTask], address: str, workers: int | None) -> Iterator[list[dict[str, Any]]]:
    with dask_client(address, workers) as client:  # refuses first, clearly, without the extra [cluster]
        from distributed import as_completed as dask_completed  # optional extra [cluster], present here

        futures = [client.submit(run_batch, t, pure=False) for t in tasks]
        try:
            for f in dask_completed(futures):
                yield f.result()
        finally:
            client.cancel(futures)


@contextlib.contextmanager
def stop_signals() -> Iterator[dict[str, str]]:
    """Handle SIGTERM as SIGINT while a sweep runs (main thread only; the previous handlers are restored).

    The first SIGINT or SIGTERM raises ``KeyboardInterrupt``, and the yielded dict's ``"signal"`` names it;
    further ones are ignored until the block ends, so that the table of the finished runs is written
    whole. (Without this a SIGTERM ended the sweep at once: no table, no message.)
    """
    how: dict[str, str] = {}
    if threading.current_thread() is not threading.main_thread():
        yield how
        return

    def handler(signum: int, frame: Any) -> None:
        if "signal" in how:
            return  # already stopping: let the table be written
        how["signal"] = signal.Signals(signum).name
        raise KeyboardInterrupt

    previous = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield how
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


def _tell(notes: Sequence[str], notify: Callable[[str], None] | None) -> None:
    for text in notes:
        if notify is not None:
            notify(text)
        else:
            warnings.warn(text, SweepWarning, stacklevel=3)


def run_sweep(
    path: str | Path,
    out: str | Path,
    *,
    workers: int | None = None,
    dask: str | None = None,
    force: bool = False,
    progress: Callable[[int, int], None] | None = None,
    notify: Callable[[str], None] | None = None,
) -> SweepOutcome:
    """Run (or resume) a sweep; write its run files and tables under ``out``.

    Parameters
    ----------
    path : the sweep file
    out : the output directory (created; a restart into it resumes)
    workers : processes of the local pool (default: the CPU count); 1 runs in this process. Also the
        least number of batches each structure's fixed-step runs are cut into (with Dask too)
    dask : a dask.distributed scheduler address, or ``"local"`` for a LocalCluster on 127.0.0.1
    force : discard the runs of a different sweep found in ``out``
    progress : called as ``progress(done, total)`` after each run (after each batch of the fixed-step engine)
    notify : called with each note about the store before any run starts -- a damaged ``sweep.json``
        rebuilt from the intact run files, damaged run files run again (:mod:`vsform.sweep.store`); without
        it the notes are :class:`SweepWarning` warnings. They are also ``SweepOutcome.notes``.

    Runs go to the simulator the sweep's ``engine`` key names (:class:`~vsform.sweep.spec.EngineSpec`);
    fixed-step runs of one structure go in batches (:func:`~vsform.sweep.planning.batches`, at least one per
    worker), whose records are written as each batch ends.

    Raises
    ------
    ScenarioError
        If the sweep file, its base scenario or an override is invalid, or ``out`` holds another sweep.
    SweepInterrupted
        On SIGINT or SIGTERM (:func:`stop_signals`), once the table of the finished runs is written.
    SimulationError
        If a worker process of the pool dies (the table of the finished runs is written first).
    """
    sweep, base, source = load_sweep(path)
    fixed = sweep.engine.fixed
    specs = plan(sweep, base, source, validate=not fixed, path=path)
    routes = route(sweep, base, source, specs, path=path) if fixed else [Route()] * len(specs)
    directory = Path(out)
    repair = prepare(directory, sweep, base, force)
    fp = fingerprint(sweep, base)
    scan = scan_records(directory, specs, fp)
    notes: list[str] = []
    if repair is not None:
        notes.append(repair.message(scan, len(specs)))
    elif scan.problems():
        notes.append(f"{directory / 'runs'}: " + "; ".join(scan.problems()))
    _tell(notes, notify)
    done = scan.done
    todo = [(s, r) for s, r in zip(specs, routes, strict=True) if s.run_id not in done]
    n_workers = workers or os.cpu_count() or 1
    units = batches([s for s, _ in todo], [r for _, r in todo], sweep.engine, n_workers)
    options = engine_options(sweep.engine, n_workers if n_workers > 1 and dask is None else 1) if fixed else None
    tasks = [BatchTask(unit, base, source, sweep.metrics, None) if rs[0].structure is None
             else BatchTask(unit, base, source, sweep.metrics, options,
                            tuple(r.scenario for r in rs if r.scenario is not None)
                            if all(r.scenario is not None for r in rs) else ())
             for unit, rs in units]
    if tasks and (dask is not None or (n_workers > 1 and len(tasks) > 1)):  # runs in other processes
        regs = worker_registrations(sweep, base, source, todo, path)
        tasks = [dataclasses.replace(t, registrations=regs) for t in tasks] if regs else tasks
    columns = table_columns(specs, engine=fixed, base=base)
    records = dict(done)
    if progress is not None:
        progress(len(done), len(specs))
    parquet: Path | None = None
    stopped = False
    with stop_signals() as how:
        stream: Iterator[list[dict[str, Any]]] = iter(())
        try:
            if not tasks:
                pass
            elif dask is not None:
                stream = _dask(tasks, dask, workers)
            elif n_workers <= 1 or len(tasks) == 1:
                stream = _serial(tasks)
            else:
                stream = _pool(tasks, min(n_workers, len(tasks)))
            for recs in stream:
                for rec in recs:
                    write_record(directory, rec, fp)  # the moment its batch ends: an interruption loses nothing done
                    records[rec["run_id"]] = rec
                if progress is not None:
                    progress(len(records), len(specs))
        except KeyboardInterrupt:
            stopped = True
        finally:
            close = getattr(stream, "close", None)
            if close is not None:
                close()  # a pool's workers are killed now, not when the generator is collected
            rows = table_rows(list(records.values()), columns)
            parquet = write_tables(directory, rows, columns)
    if stopped:
        name = how.get("signal", "SIGINT")
        table = directory / "table.csv"
        raise SweepInterrupted(f"interrupted by {name}: {len(records)} of {len(specs)} runs done, in {table}; the same "
                               "command resumes the rest", done=len(records), total=len(specs), table=table,
                               signal_name=name) from None
    return SweepOutcome(directory, len(specs), len(records) - len(done), len(done),
                        sum(r["status"] != "ok" for r in records.values()), directory / "table.csv", parquet, rows,
                        tuple(notes))


def report_runs(path: str | Path, out: str | Path, run_ids: Sequence[str]) -> list[Path]:
    """Simulate named runs of a sweep again and write ``out/reports/<run_id>/{result.nc, report.html}``.

    The runs are rebuilt from the sweep file exactly as planned (same overrides and derived seed) and
    simulated with :func:`vsform.sim.run.simulate`; for a sweep whose runs went to the fixed-step engine
    the re-run differs from the table's row by the integration error only.

    Raises
    ------
    ScenarioError
        If a run id is not in the sweep's plan (the message lists a few that are).
    """
    sweep, base, source = load_sweep(path)
    specs = {s.run_id: s for s in plan(sweep, base, source, path=path)}
    missing = [r for r in run_ids if r not in specs]
    if missing:
        known = ", ".join(list(specs)[:5])
        raise ScenarioError(f"--report-run: no run {missing[0]!r} in {path}; run ids look like {known}, ...")
    written = []
    for rid in run_ids:
        result = simulate(scenario_of(specs[rid], base, source))
        directory = Path(out) / "reports" / rid
        result.save(directory / "result.nc")
        written.append(write_report(result, directory))
    return written
