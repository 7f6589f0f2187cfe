"""The command line: ``vsform paper | run | check | plot | animate | new``.

Exit codes: 0 success; 1 a check failed or the simulation diverged; 2 bad input. A user's mistake
prints one message, never a traceback (``--debug`` shows it).
"""

from __future__ import annotations

import contextlib
import errno
import json
import math
import os
import re
import shutil
import signal
import sys
import tempfile
import threading
import time
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from vsform.config.load import load_scenario
from vsform.config.scenario import Scenario
from vsform.config.starter import STARTER_TOML, STARTER_YAML
from vsform.core.metrics import decay, peak, segment_bounds
from vsform.errors import ScenarioError, SimulationError, VsformError
from vsform.io import atomic_path, umask
from vsform.result import Result, formation_index, load_result, tracking_error_norm
from vsform.runtime.config import Faults
from vsform.runtime.launch import LaunchOptions, check_launchable, connect_hint, launch
from vsform.sim.check import check
from vsform.sim.run import simulate
from vsform.studies.paper import run_paper
from vsform.sweep import describe_plan, report_runs, run_sweep
from vsform.version import __version__
from vsform.views.animate import FORMATS, animate
from vsform.views.plot import standard_figures
from vsform.views.report import report_directory, write_report, write_sweep_report

app = typer.Typer(add_completion=False, no_args_is_help=True, help="Distributed formation control of unicycle robots "
                  "(Sadowska et al., Int. J. Control 84(11), 2011).")
console = Console(stderr=True)
out_console = Console(markup=False)  # it prints user text (names, paths, keys): no rich markup in it
STATE = {"debug": False}


@app.callback()
def main(debug: Annotated[bool, typer.Option("--debug", help="show tracebacks")] = False) -> None:
    """vsform: virtual-structure formation control with mutual coupling."""
    STATE["debug"] = debug


def _os_error_text(exc: OSError) -> str:
    """'cannot write PATH: REASON', naming the path the user gave rather than our temporary one
    (``.NAME.xxxx.partial`` beside it, made by :func:`atomic_directory`)."""
    if exc.filename is None:
        return str(exc)
    name = Path(str(exc.filename))
    m = re.fullmatch(r"\.(.+)\.[^.]+\.partial", name.name)
    shown = name.with_name(m.group(1)) if m else name
    what = {errno.EEXIST: "a file is in the way", errno.ENOTDIR: "a part of the path is a file, not a directory",
            errno.EACCES: "permission denied", errno.EROFS: "read-only file system",
            errno.ENOENT: "no such directory"}.get(exc.errno or 0, exc.strerror or str(exc))
    return f"cannot write {shown}: {what}"


def guarded(func: Callable[[], int]) -> None:
    """Run a command body, mapping vsform errors to one-line messages and exit codes."""
    try:
        code = func()
    except ScenarioError as exc:
        if STATE["debug"]:
            raise
        console.print(f"[red]error:[/red] {escape(str(exc))}", highlight=False, soft_wrap=True)
        raise typer.Exit(2) from None
    except SimulationError as exc:
        if STATE["debug"]:
            raise
        console.print(f"[red]simulation failed:[/red] {escape(str(exc))}", highlight=False, soft_wrap=True)
        raise typer.Exit(1) from None
    except VsformError as exc:
        if STATE["debug"]:
            raise
        console.print(f"[red]error:[/red] {escape(str(exc))}", highlight=False, soft_wrap=True)
        raise typer.Exit(2) from None
    except OSError as exc:  # an output path that cannot be written (under a file, read-only, a directory...)
        if STATE["debug"]:
            raise
        console.print(f"[red]error:[/red] {escape(_os_error_text(exc))}", highlight=False, soft_wrap=True)
        raise typer.Exit(2) from None
    except MemoryError:
        if STATE["debug"]:
            raise
        console.print("[red]error:[/red] out of memory: the run is too large for this machine (fewer output "
                      "times -- a larger output_step or a shorter duration -- or fewer robots)", highlight=False)
        raise typer.Exit(1) from None
    except KeyboardInterrupt:
        console.print("interrupted; nothing half-written was left behind")
        raise typer.Exit(130) from None
    raise typer.Exit(code)


def progress_runner(label: str) -> Callable[[str, Any], Any]:
    """A simulate_case callable that shows a progress bar per case (rich; works without a terminal)."""
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn


    def run(name: str, sc: Scenario) -> Result:
        with Progress(TextColumn(f"{label} {name:<24}"), BarColumn(), TextColumn("t = {task.fields[t]:>7.1f} s"),
                      TimeElapsedColumn(), console=console, transient=False) as bar:
            task = bar.add_task(name, total=sc.duration, t=0.0)

            def cb(t: float, total: float) -> None:
                bar.update(task, completed=t, t=t)

            return simulate(sc, progress=cb)

    return run


@app.command()
def paper(
    out: Annotated[Path, typer.Option("--out", help="output directory")] = Path("paper-results"),
    html_report: Annotated[bool, typer.Option("--report", help="also write <case>/report.html for every case "
                                              "(needs the extra \\[viewer])")] = False,
) -> None:
    """Reproduce the paper: Section 4 (Figures 5-10), the Section-5 trajectory (Figures 12-13), and the
    Section-5 experiment with E-Puck robots in the loop (experiment-epuck/)."""

    def body() -> int:

        t0 = time.perf_counter()
        run = run_paper(out, simulate_case=progress_runner("simulating"))
        found = run.findings
        if html_report:
            for case, r in run.results.items():
                write_report(r, out / case)
        table = Table(title=f"Findings of Sadowska et al. (2011), measured ({time.perf_counter() - t0:.1f} s)")
        table.add_column("id")
        table.add_column("finding (source)")
        table.add_column("measured")
        table.add_column("verdict")
        for f in found:
            table.add_row(f.id, f"{f.claim} ({f.source})", f.summary(),
                          "[green]holds[/green]" if f.holds else "[red]does not hold[/red]")
        wide = Console(width=max(out_console.width, 170))
        wide.print(table)
        n_ok = sum(f.holds for f in found)
        out_console.print(f"{n_ok}/{len(found)} findings hold; results, figures and findings.json in {out}/")
        if run.experiment is not None:
            out_console.print("\nSection 5 with E-Puck robots in the loop (experiment-epuck/experiment.md):")
            out_console.print(run.experiment.markdown(), highlight=False, soft_wrap=True)
        return 0

    guarded(body)


@app.command()
def report(
    directory: Annotated[Path, typer.Argument(help="a run directory (holding result.nc, and summary.json if any)")],
) -> None:
    """Write DIR/report.html: a self-contained interactive report of a saved run (no network needed)."""

    def body() -> int:
        path = report_directory(directory)
        out_console.print(f"wrote {path} ({path.stat().st_size / 1e6:.1f} MB)")
        return 0

    guarded(body)


# ---------------------------------------------------------------------------------------------------
# run | check | plot | animate | new
# ---------------------------------------------------------------------------------------------------

SetOption = Annotated[
    list[str] | None,
    typer.Option("--set", "-s", metavar="KEY=VALUE",
                 help="override a field before validation, e.g. --set duration=20 --set robots[2].gains.c_x=3 "
                      "(repeatable; lists numbered from 1; robots by number or name)"),
]


class LazyProgress:
    """A progress callback ``(t, duration)`` that shows a bar only once a run has lasted ``delay`` seconds."""

    def __init__(self, label: str, delay: float = 1.0) -> None:
        self.label = label
        self.delay = delay
        self.start = time.perf_counter()
        self.bar: Any = None
        self.task: Any = None

    def __call__(self, t: float, total: float) -> None:
        if self.bar is None:
            if time.perf_counter() - self.start < self.delay:
                return
            from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

            self.bar = Progress(TextColumn(f"{self.label}"), BarColumn(),
                                TextColumn("t = {task.fields[t]:>8.2f} / {task.total:g} s"),
                                TimeElapsedColumn(), TimeRemainingColumn(), console=console)
            self.bar.start()
            self.task = self.bar.add_task(self.label, total=total, t=0.0)
        self.bar.update(self.task, completed=t, t=t)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.stop()
            self.bar = None


def _check_target(path: Path, force: bool) -> None:
    if path.exists() and not path.is_dir():
        raise ScenarioError(f"--out {path}: exists and is not a directory")
    if path.is_dir() and any(path.iterdir()) and not force:
        raise ScenarioError(f"--out {path}: exists and is not empty; use --force to replace it")


@contextlib.contextmanager
def _deferred_interrupt() -> Iterator[None]:
    """Hold Ctrl-C during a few renames, so that DIR is either the old or the new one, never missing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: caught.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if caught:
        raise KeyboardInterrupt


@contextlib.contextmanager
def _terminate_as_interrupt() -> Iterator[None]:
    """Treat SIGTERM like Ctrl-C, so that the clean-up of a partial output runs for both."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _open_permissions(root: Path) -> None:
    """Give a finished temporary tree the permissions of ordinary new files (mkdtemp/mkstemp make them private)."""
    mask = umask()
    os.chmod(root, 0o777 & ~mask)
    for dirpath, dirnames, filenames in os.walk(root):
        for d in dirnames:
            os.chmod(os.path.join(dirpath, d), 0o777 & ~mask)
        for f in filenames:
            os.chmod(os.path.join(dirpath, f), 0o666 & ~mask)


@contextlib.contextmanager
def atomic_directory(path: Path, force: bool = False) -> Iterator[Path]:
    """A temporary directory beside ``path``, renamed onto it when the block succeeds.

    An existing non-empty ``path`` is refused unless ``force`` (then replaced whole, after the new
    one is complete). On any error or interruption the temporary directory is removed: nothing
    half-written is left, and an existing ``path`` is untouched.
    """
    path = Path(path)
    _check_target(path, force)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".partial", dir=path.parent))
    try:
        yield tmp
        _open_permissions(tmp)
        with _deferred_interrupt():
            _check_target(path, force)
            if path.is_dir() and not any(path.iterdir()):
                path.rmdir()
            if path.exists():
                old = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".old", dir=path.parent))
                old.rmdir()
                os.replace(path, old)
                os.replace(tmp, path)
                shutil.rmtree(old, ignore_errors=True)
            else:
                os.replace(tmp, path)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


def _finite(x: Any) -> Any:
    """JSON-ready: NaN and infinities become null, numpy scalars plain numbers."""
    if isinstance(x, dict):
        return {str(k): _finite(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_finite(v) for v in x]
    if hasattr(x, "item") and not isinstance(x, str):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def _write_summary_and_views(tmp: Path, result: Any, report: Any, summary: dict[str, Any], figures: bool,
                             html_report: bool) -> None:
    """The parts of a run directory that `run` and `launch` share: summary.json, figures/, report.html."""
    (tmp / "summary.json").write_text(json.dumps(_finite(summary), indent=2, allow_nan=False) + "\n", encoding="utf-8")
    if figures:

        standard_figures(result, tmp / "figures")
    if html_report:
        write_report(result, tmp, report)


def _decay(t: Any, s: Any, t0: float, t1: float) -> dict[str, Any]:
    """:func:`vsform.core.metrics.decay` of a signal on [t0, t1] under the keys of ``summary.json``."""
    d = decay(t, s, t0, t1)
    if d is None:
        return {"from_s": t0, "to_s": t1}
    return {"from_s": d.start, "to_s": d.end, "peak": d.peak, "peak_time_s": d.peak_time, "end": d.final,
            "decay_rate_per_s": d.rate, "time_to_1pct_of_peak_s": d.time_to_fraction}


def run_summary(result: Any, report: Any, source: str, overrides: list[str], wall_s: float) -> dict[str, Any]:
    """The metrics of a run (index (43), per-robot errors (14), decay estimates) and its check report."""
    t = result.t
    index = formation_index(result)
    pos = tracking_error_norm(result)
    cuts = sorted({float(p["time"]) for p in result.scenario.get("perturbations", []) if 0 < p["time"] < t[-1]})
    windows = segment_bounds(t, cuts)  # the last one: from the last perturbation to the end
    segments = [_decay(t, index, a, b) for a, b in windows]
    t_peak, i_peak = peak(t, index, float(t[0]))
    robots = []
    for i, name in enumerate(result.names):
        last = _decay(t, pos[:, i], *windows[-1])
        robots.append({
            "robot": i + 1, "name": name,
            "final_position_error_m": float(pos[-1, i]),
            "final_heading_error_rad": float(result.error[-1, i, 2]),
            "max_position_error_m": float(pos[:, i].max()),
            "position_error_decay_rate_per_s": last.get("decay_rate_per_s"),
        })
    return _finite({
        "scenario": result.scenario.get("name"), "source": source, "overrides": overrides,
        "law": result.law, "n_robots": result.n_robots, "duration_s": float(t[-1]), "n_samples": int(t.size),
        "formation_index": {"initial": float(index[0]), "peak": i_peak,
                            "peak_time_s": t_peak, "final": float(index[-1]),
                            "segments": segments},
        "robots": robots,
        "check": report.to_dict(),
        "solver": result.info.get("solver", {}),
        # the sampled loop's and the network's counters (frames dropped, commands lost or saturated,
        # messages sent and lost, coupling in use...), when the run had them
        **({"loop": {k: v for k, v in result.info.items() if k not in ("solver", "network")}}
           if result.info.get("loop") is not None else {}),
        **({"network": result.info["network"]} if result.info.get("network") is not None else {}),
        "wall_time_s": wall_s,
    })


def _resolved_header(source: str, overrides: list[str]) -> str:

    lines = [f"# Resolved by vsform {__version__} from {source}" + (" with" if overrides else "") + ":"]
    lines += [f"#   --set {o}" for o in overrides]
    lines.append("# Every default is explicit; `vsform run` on this file reproduces the run exactly.")
    return "\n".join(lines) + "\n"


@app.command("run")
def run_command(
    scenario: Annotated[Path, typer.Argument(help="scenario file (.yaml, .yml or .toml)", show_default=False)],
    out: Annotated[Path | None, typer.Option(
        "--out", "-o", help="output directory (default runs/NAME, NAME the scenario's name)")] = None,
    set_: SetOption = None,
    force: Annotated[bool, typer.Option("--force", help="replace an existing non-empty output directory")] = False,
    figures: Annotated[bool, typer.Option("--figures/--no-figures", help="draw figures/*.png")] = True,
    html_report: Annotated[bool, typer.Option("--report", help="also write report.html (needs the extra \\[viewer])")]
    = False,
) -> None:
    """Simulate a scenario; write result.nc, trajectory.csv, index.csv, summary.json, scenario.yaml, figures/.

    Exit 0 on success, 1 if the simulation diverges (the time and robot are named), 2 on bad input.
    """

    def body() -> int:

        overrides = list(set_ or [])
        sc = load_scenario(scenario, overrides)
        slug = re.sub(r"[^A-Za-z0-9._-]+", "-", sc.name).strip(".-") or "run"  # a name is not a path
        target = out if out is not None else Path("runs") / slug
        _check_target(target, force)
        report = check(sc)
        with _terminate_as_interrupt(), atomic_directory(target, force) as tmp:
            bar = LazyProgress(f"simulating {sc.name}")
            t0 = time.perf_counter()
            try:
                with warnings.catch_warnings():
                    # a diverging state is reported as a SimulationError (time, robot), not as numpy noise
                    warnings.simplefilter("ignore", RuntimeWarning)
                    result = simulate(sc, progress=bar)
            finally:
                bar.close()
            wall = time.perf_counter() - t0
            result.save(tmp / "result.nc")
            result.write_csv(tmp)
            (tmp / "scenario.yaml").write_text(_resolved_header(str(scenario), overrides) + sc.to_yaml(),
                                                encoding="utf-8")
            summary = run_summary(result, report, str(scenario), overrides, wall)
            _write_summary_and_views(tmp, result, report, summary, figures, html_report)
        fi = summary["formation_index"]
        out_console.print(f"{sc.name}: {result.n_robots} robots, {sc.law} law, t = 0..{sc.duration:g} s "
                          f"in {wall:.2f} s; "
                          f"I peak {fi['peak']:.4g} m², final {fi['final']:.4g} m²", highlight=False, soft_wrap=True)
        if not report.ok:
            names = escape("; ".join(f"{c.name} ({c.detail})" for c in report.violated))
            console.print(f"[yellow]warning:[/yellow] Theorem {report.theorem} conditions violated: {names}",
                          highlight=False, soft_wrap=True)
        out_console.print(f"wrote {target}/", highlight=False, soft_wrap=True)
        return 0

    guarded(body)


@app.command("check")
def check_command(
    scenario: Annotated[Path, typer.Argument(help="scenario file (.yaml, .yml or .toml)", show_default=False)],
    set_: SetOption = None,
    as_json: Annotated[bool, typer.Option("--json", help="print the report as JSON")] = False,
) -> None:
    """Check the conditions of Theorem 3.1 (kinematic law) or 3.2 (dynamic law) for a scenario.

    Exit 0 when every condition holds, 1 when one is violated (named, with its numbers), 2 on bad input.
    """

    def body() -> int:

        sc = load_scenario(scenario, list(set_ or []))
        report = check(sc)
        if as_json:
            out_console.print_json(json.dumps(_finite(report.to_dict())))
        else:
            out_console.print(report.text(), highlight=False, markup=False, soft_wrap=True)
        if not report.ok:
            for c in report.violated:
                console.print(f"violated: {c.name}: {c.detail}", highlight=False, markup=False, soft_wrap=True)
            return 1
        return 0

    guarded(body)


def _result_file(directory: Path) -> Path:
    if directory.is_file():
        return directory
    path = directory / "result.nc"
    if not path.exists():
        raise ScenarioError(f"{directory}: no result.nc here (write one with `vsform run SCENARIO --out {directory}`)")
    return path


@app.command("plot")
def plot_command(
    directory: Annotated[Path, typer.Argument(help="a run directory (holding result.nc)", show_default=False)],
    out: Annotated[Path | None, typer.Option("--out", "-o", help="figure directory (default DIR/figures)")] = None,
) -> None:
    """Re-draw the figures of a saved run (paths, index I(t), errors, inputs) from its result.nc."""

    def body() -> int:

        result = load_result(_result_file(directory))
        target = out if out is not None else (directory if directory.is_dir() else directory.parent) / "figures"
        paths = standard_figures(result, target)
        out_console.print(f"wrote {', '.join(str(p) for p in paths)}", highlight=False, soft_wrap=True)
        return 0

    guarded(body)


@app.command("animate")
def animate_command(
    directory: Annotated[Path, typer.Argument(help="a run directory (holding result.nc)", show_default=False)],
    fmt: Annotated[str | None, typer.Option("--format", "-f", help="mp4 (H.264, bundled ffmpeg) or gif (Pillow); "
                                            "default: the suffix of --out, else mp4", show_default=False)] = None,
    out: Annotated[Path | None, typer.Option("--out", "-o",
                                             help="file to write, .mp4 or .gif (default DIR/animation.FORMAT)")] = None,
    fps: Annotated[int, typer.Option("--fps", help="frames per second")] = 20,
    frames: Annotated[int, typer.Option("--frames", help="at most this many frames, spread over the run")] = 200,
    dpi: Annotated[int, typer.Option("--dpi", help="resolution (960 x 480 pixels at 100)")] = 100,
) -> None:
    """Animate a saved run: the robots, their desired places, the virtual structure and I(t)."""

    def body() -> int:

        if fmt is not None and fmt not in FORMATS:
            raise ScenarioError(f"--format: expected one of {', '.join(FORMATS)}; got {fmt!r}")
        suffix = out.suffix.lower().lstrip(".") if out is not None else ""
        if out is not None and suffix not in FORMATS:
            raise ScenarioError(f"--out: expected a file ending in {' or '.join('.' + f for f in FORMATS)}; got {out}")
        kind = fmt if fmt is not None else (suffix or "mp4")
        if out is not None and suffix != kind:
            raise ScenarioError(f"--out: {out} ends in .{suffix} but --format is {kind}; make them agree")
        result = load_result(_result_file(directory))
        base = directory if directory.is_dir() else directory.parent
        target = out if out is not None else base / f"animation.{kind}"
        with _terminate_as_interrupt():
            path = animate(result, target, fmt=kind, fps=fps, max_frames=frames, dpi=dpi)  # type: ignore[arg-type]
        out_console.print(f"wrote {path} ({path.stat().st_size / 1e6:.2f} MB)", highlight=False, soft_wrap=True)
        return 0

    guarded(body)


@app.command("new")
def new_command(
    file: Annotated[Path, typer.Argument(help="the scenario file to create (.yaml or .toml)", show_default=False)],
    force: Annotated[bool, typer.Option("--force", help="overwrite an existing file")] = False,
) -> None:
    """Write a commented starter scenario (YAML, or TOML for a .toml name) to edit and run."""

    def body() -> int:

        if file.suffix.lower() not in (".yaml", ".yml", ".toml"):
            raise ScenarioError(f"{file}: expected a name ending in .yaml, .yml or .toml (the format is taken from "
                                f"it); got the suffix {file.suffix or '(none)'!r}")
        if file.exists() and not force:
            raise ScenarioError(f"{file}: exists; use --force to overwrite it")
        text = STARTER_TOML if file.suffix.lower() == ".toml" else STARTER_YAML
        with atomic_path(file) as tmp:
            tmp.write_text(text, encoding="utf-8")
        out_console.print(f"wrote {file}; check it with `vsform check {file}` and run it with "
                          f"`vsform run {file} --out runs/first`", highlight=False, soft_wrap=True)
        return 0

    guarded(body)


@app.command("sweep")
def sweep_command(
    spec: Annotated[Path, typer.Argument(help="the sweep file (.yaml or .toml)", show_default=False)],
    out: Annotated[Path | None, typer.Option("--out", help="output directory (default: results/ beside the "
                                             "sweep file); a restart into it resumes")] = None,
    workers: Annotated[int | None, typer.Option("--workers", min=1, help="local processes (default: CPU count); "
                                                "1 runs in this process")] = None,
    dask: Annotated[str | None, typer.Option("--dask", help="run on a dask.distributed scheduler at ADDRESS, or "
                                             "'local' for an embedded cluster on 127.0.0.1")] = None,
    force: Annotated[bool, typer.Option("--force", help="discard the runs of a different sweep in --out")] = False,
    dry_run: Annotated[bool, typer.Option("--dry-run", help="list the runs and stop")] = False,
    html_report: Annotated[bool, typer.Option("--report", help="also write sweep-report.html: the metric table "
                                              "and its plots (needs the extra \\[viewer])")] = False,
    report_run: Annotated[list[str] | None, typer.Option("--report-run", metavar="RUN_ID", help="simulate that run "
                                                         "again into reports/RUN_ID/ with its report.html "
                                                         "(repeatable)")] = None,
) -> None:
    """Run a parameter study: a base scenario, a grid and/or random samples of overrides, repeats."""

    def body() -> int:
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        if dry_run:
            out_console.print(describe_plan(spec), highlight=False, soft_wrap=True)
            return 0
        target = out if out is not None else spec.parent / "results"
        with Progress(TextColumn(f"sweep {spec.name}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                      TimeRemainingColumn(), console=console) as bar:
            task = bar.add_task("runs", total=None)

            def cb(done: int, total: int) -> None:
                bar.update(task, completed=done, total=total)

            res = run_sweep(spec, target, workers=workers, dask=dask, force=force, progress=cb)
        tables = f"{res.table_csv}" + (f" and {res.table_parquet}" if res.table_parquet else " (install vsform[sweep] "
                                       "for Parquet)")
        out_console.print(f"{res.total} runs: {res.ran} run now, {res.skipped} done before, {res.diverged} diverged; "
                          f"table {tables}", highlight=False, soft_wrap=True)
        if html_report:
            page = write_sweep_report(res.table_csv, target / "sweep-report.html", title=f"sweep {spec.name}")
            out_console.print(f"wrote {page}", highlight=False, soft_wrap=True)
        if report_run:
            for page in report_runs(spec, target, report_run):
                out_console.print(f"wrote {page}", highlight=False, soft_wrap=True)
        return 0

    guarded(body)


def _robot_times(values: list[str] | None, option: str) -> dict[int, float]:
    """``ROBOT@TIME`` items (e.g. ``3@2.5``) as {robot: time}."""
    out: dict[int, float] = {}
    for v in values or []:
        robot, sep, when = v.partition("@")
        try:
            if not sep:
                raise ValueError
            out[int(robot)] = float(when)
        except ValueError:
            raise ScenarioError(f"{option}: expected ROBOT@TIME, e.g. 3@2.5; got {v!r}") from None
        if not math.isfinite(out[int(robot)]) or out[int(robot)] < 0:
            raise ScenarioError(f"{option}: expected a time >= 0; got {v!r}")
    return out


@app.command("launch")
def launch_command(
    scenario: Annotated[Path, typer.Argument(help="scenario file (.yaml, .yml or .toml), with a sample_period",
                                             show_default=False)],
    out: Annotated[Path | None, typer.Option("--out", "-o",
                                             help="output directory [default: runs/<name>-launch]")] = None,
    set_: SetOption = None,
    clock: Annotated[str, typer.Option("--clock", help="lockstep (every agent steps once per sample; "
                                       "deterministic) | realtime (wall-clock rate)")] = "lockstep",
    listen: Annotated[str | None, typer.Option("--listen", help="the hub's Zenoh endpoint [default: "
                                               "tcp/127.0.0.1:<free port>]")] = None,
    connect: Annotated[list[str] | None, typer.Option("--connect", help="further Zenoh endpoint every process "
                                                      "connects to (repeatable)")] = None,
    remote: Annotated[list[int] | None, typer.Option(
        "--remote", help="robot whose agent runs elsewhere (repeatable; start it with python -m vsform.runtime.agent)",
    )] = None,
    run_id: Annotated[str | None, typer.Option("--run-id", help="run id in the key expressions [default: "
                                               "<name>-<random>]")] = None,
    command_timeout: Annotated[float | None, typer.Option("--command-timeout", help="the world stops a robot "
                                                          "without a command for this long [s] (default: 5 "
                                                          "sample periods)")] = None,
    kill: Annotated[list[str] | None, typer.Option("--kill", metavar="ROBOT@TIME", help="fault: that robot's "
                                                   "agent kills itself (SIGKILL) at that time (repeatable)")] = None,
    join: Annotated[list[str] | None, typer.Option("--join", metavar="ROBOT@TIME", help="fault: that robot's "
                                                   "agent starts only at that time (repeatable)")] = None,
    force: Annotated[bool, typer.Option("--force", help="replace an existing non-empty output directory")] = False,
    figures: Annotated[bool, typer.Option("--figures/--no-figures", help="draw figures/*.png")] = True,
    html_report: Annotated[bool, typer.Option("--report", help="also write report.html (needs the extra \\[viewer])")]
    = False,
) -> None:
    """Deploy a scenario: one agent process per robot, a world (plant and camera) and a recorder, over Zenoh.

    Writes what `vsform run` writes (result.nc, trajectory.csv, index.csv, summary.json, scenario.yaml,
    figures/) plus runtime.json (events and counters), launch.json and logs/. Ctrl-C stops the run and
    writes what was recorded (exit 130). Needs the runtime extra (eclipse-zenoh).
    """

    def body() -> int:

        if clock not in ("lockstep", "realtime"):
            raise ScenarioError(f"--clock: expected lockstep or realtime; got {clock!r}")
        overrides = list(set_ or [])
        sc = load_scenario(scenario, overrides)
        options = LaunchOptions(clock=clock, listen=listen, connect=tuple(connect or ()),  # type: ignore[arg-type]
                                remote=tuple(remote or ()), run_id=run_id, command_timeout=command_timeout,
                                faults=Faults(kill=_robot_times(kill, "--kill"), join=_robot_times(join, "--join")))
        check_launchable(sc, options)
        target = out if out is not None else Path("runs") / f"{sc.name}-launch"
        _check_target(target, force)
        report = check(sc)
        with _terminate_as_interrupt(), atomic_directory(target, force) as tmp:
            bar = LazyProgress(f"launching {sc.name} ({clock})")

            def started(pids: dict[str, int]) -> None:
                if remote:
                    here = connect_hint(listen) if listen else listen
                    console.print(f"waiting for the remote agents {sorted(remote)}: copy {tmp / 'launch.json'} "
                                  "there and start each with `python -m vsform.runtime.agent launch.json --robot I "
                                  f"--connect {here} --listen tcp/<its address>:0`", highlight=False, soft_wrap=True)

            try:
                outcome = launch(sc, tmp, options, progress=bar, on_start=started)
            finally:
                bar.close()
            if not (tmp / "result.nc").exists():
                raise SimulationError("the run ended before its first output sample; nothing was recorded "
                                      f"(see {target}/logs/)")
            result = load_result(tmp / "result.nc")
            summary = run_summary(result, report, str(scenario), overrides, outcome.wall_s)
            summary["runtime"] = {"clock": clock, "run": outcome.run, "complete": outcome.complete,
                                  "interrupted": outcome.interrupted, "hub": outcome.hub,
                                  "returncodes": outcome.returncodes}
            _write_summary_and_views(tmp, result, report, summary, figures, html_report)
        fi = summary["formation_index"]
        state = "complete" if outcome.complete else f"stopped at t = {result.t[-1]:g} s"
        out_console.print(f"{sc.name}: {result.n_robots} agents over Zenoh ({clock}), {state}, in "
                          f"{outcome.wall_s:.1f} s; I peak {fi['peak']:.4g} m², final {fi['final']:.4g} m²",
                          highlight=False, soft_wrap=True)
        out_console.print(f"wrote {target}/", highlight=False, soft_wrap=True)
        return 130 if outcome.interrupted else 0

    guarded(body)


def run_cli() -> None:  # pragma: no cover - console entry point helper
    app(prog_name="vsform")


if __name__ == "__main__":  # pragma: no cover
    sys.exit(app())
