"""The command line: ``vsform new | check | run | plot | animate | report | paper | sweep | launch``.

Exit codes (the README's table): 0 success; 1 a run written but not a success (a condition of
Theorem 3.1 / 3.2 violated, the errors beyond the divergence bound, the solver failed: see
:mod:`vsform.cli.outcome`), or ``check`` found a condition violated; 2 bad input (nothing written); 130
interrupted. A user's mistake prints one message, never a traceback (``--debug`` shows it). No command
replaces a file without ``--force``, and none deletes a file it did not write (:mod:`vsform.cli.files`).
"""

from __future__ import annotations

import json
import math
import re
import sys
import time
import warnings
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from vsform.cli.files import (
    Replacement,
    atomic_directory,
    check_target,
    os_error_text,
    refuse_existing,
    staged_files,
    terminate_as_interrupt,
)
from vsform.cli.guard import STATE, console, guarded, out_console, say
from vsform.cli.helptext import Command, Group
from vsform.cli.outcome import Outcome, assess, failed, violated_text
from vsform.cli.tune import tune
from vsform.config.load import expect_kind, load_scenario, read_scenario_data
from vsform.config.scenario import Scenario
from vsform.config.starter import STARTER_TOML, STARTER_YAML
from vsform.core.conditions import CheckReport
from vsform.core.metrics import decay, peak, segment_bounds
from vsform.errors import ExtensionNotice, ScenarioError, SimulationError
from vsform.io import atomic_path
from vsform.registry import import_extension
from vsform.result import Result, RunIndex, load_result, tracking_error_norm
from vsform.runtime.config import Faults
from vsform.runtime.launch import (
    INSECURE_TEXT,
    InsecureBusWarning,
    LaunchOptions,
    check_launchable,
    launch,
    remote_instructions,
)
from vsform.sim.check import check
from vsform.sim.run import engine_route, simulate
from vsform.sim.safety import safety_summary
from vsform.studies.paper import run_paper
from vsform.sweep import describe_plan, report_runs, run_sweep
from vsform.version import __version__
from vsform.views.animate import FORMATS, animate
from vsform.views.metrics import metric_block
from vsform.views.plot import run_index_of, standard_figures, subsample_text
from vsform.views.report import REPORT_NAME, report_directory, write_report, write_sweep_report
from vsform.views.style import figure_formats

app = typer.Typer(cls=Group, add_completion=False, no_args_is_help=True,
                  help="Distributed formation control of unicycle robots (Sadowska et al., Int. J. Control "
                       "84(11), 2011).")

# the names kept for one release (tests and scripts used them from here)
_check_target = check_target
_os_error_text = os_error_text


def _version(value: bool) -> None:
    if value:
        out_console.print(f"vsform {__version__}", highlight=False)
        raise typer.Exit(0)


@app.callback()
def main(
    debug: Annotated[bool, typer.Option("--debug", help="show tracebacks")] = False,
    version: Annotated[bool, typer.Option("--version", help="print vsform's version and exit", is_eager=True,
                                          callback=_version)] = False,
    imports: Annotated[list[str] | None, typer.Option(
        "--import", metavar="MODULE|FILE.py", help="import a module or a .py file first: its vsform.register(...) "
        "calls add your laws, plants, references and metrics (docs/extending.md; repeatable)")] = None,
) -> None:
    """vsform: virtual-structure formation control with mutual coupling.

    Start with `vsform new mine.yaml`, then `vsform check mine.yaml` and `vsform run mine.yaml`.
    """
    STATE["debug"] = debug
    _one_line_notices()
    for name in imports or []:
        guarded_import(name)


def guarded_import(name: str) -> None:
    """``--import``: a module by name, or a .py file (its folder put first on sys.path, so that a sweep's
    spawned workers import it by the same name); a failure is one line naming it (exit 2)."""
    try:
        import_extension(name)
    except ScenarioError as exc:
        if STATE["debug"]:
            raise
        say(str(exc), "error")
        raise typer.Exit(2) from None


def _one_line_notices() -> None:
    """A user's law or plant on the reference path (:class:`vsform.errors.ExtensionNotice`): one line on stderr."""
    shown = warnings.showwarning

    def show(message, category, filename, lineno, file=None, line=None):  # type: ignore[no-untyped-def]
        if issubclass(category, ExtensionNotice):
            say(str(message), "note")
        else:
            shown(message, category, filename, lineno, file, line)

    if getattr(warnings.showwarning, "__name__", "") != "show":
        warnings.showwarning = show


def _note(text: str) -> None:
    """A note on stderr (what the clean-up of stale temporary folders did: :func:`vsform.cli.files.clean_stale`)."""
    say(text, "note")


def _kept(replacement: Replacement, target: Path) -> None:
    """Name the files a re-run with --force found and kept."""
    if replacement.kept:
        shown = ", ".join(replacement.kept[:6]) + (f" and {len(replacement.kept) - 6} more"
                                                   if len(replacement.kept) > 6 else "")
        say(f"kept {len(replacement.kept)} file(s) in {target}/ that this command did not write: {shown} "
             "(made from the earlier outputs)", "note")


# ---------------------------------------------------------------------------------------------------
# Options shared by several commands
# ---------------------------------------------------------------------------------------------------

SetOption = Annotated[
    list[str] | None,
    typer.Option("--set", "-s", metavar="KEY=VALUE",
                 help="override a field before validation, e.g. --set duration=20 --set robots[2].gains.c_x=3 "
                      "(repeatable; lists numbered from 1; robots by number or name)"),
]
ForceOption = Annotated[bool, typer.Option("--force", help="replace the files this command writes where they "
                                           "exist (other files are kept)")]
ScenarioArgument = Annotated[Path, typer.Argument(metavar="SCENARIO", help="scenario file (.yaml, .yml or .toml)",
                                                  show_default=False)]
RunDirArgument = Annotated[Path, typer.Argument(metavar="DIR", help="a run directory (holding result.nc)",
                                                show_default=False)]

RUN_OWNS = ("result.nc", "trajectory.csv", "index.csv", "summary.json", "scenario.yaml", REPORT_NAME,
            *(f"figures/{name}.{ext}" for name in ("paths", "index", "errors", "inputs")
              for ext in ("png", "pdf", "svg")),
            "runtime.json", "launch.json", "logs/*")
"""Files of a run directory that `run` or `launch` writes, some only with an option: with --force a re-run
replaces them (and removes those it does not write this time); every other file is kept."""

PAPER_OWNS = ("findings.json", "fig*.png", "fig*.pdf", "fig*.svg", "kinematic-*/*", "dynamic-*/*",
              "experiment-coupled/*", "experiment-uncoupled/*", "experiment-epuck/*")
"""The files of `vsform paper`'s directory (the same rule)."""


# ---------------------------------------------------------------------------------------------------
# new | check | run
# ---------------------------------------------------------------------------------------------------


@app.command("new", cls=Command)
def new_command(
    file: Annotated[Path, typer.Argument(metavar="FILE", help="the scenario file to create (.yaml, .yml or .toml)",
                                         show_default=False)],
    force: Annotated[bool, typer.Option("--force", help="replace an existing file")] = False,
) -> None:
    """Write a commented starter scenario (YAML, or TOML for a .toml name) to edit, check and run."""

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


@app.command("check", cls=Command)
def check_command(
    scenario: ScenarioArgument,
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


def _write_json(path: Path, data: dict[str, Any]) -> None:
    path.write_text(json.dumps(_finite(data), indent=2, allow_nan=False) + "\n", encoding="utf-8")


def _write_summary_and_views(tmp: Path, result: Any, report: Any, summary: dict[str, Any], figures: bool,
                             html_report: bool, formats: tuple[str, ...] = ("png",)) -> None:
    """The parts of a run directory that `run` and `launch` share: summary.json, figures/, report.html."""
    _write_json(tmp / "summary.json", summary)
    if figures:
        standard_figures(result, tmp / "figures", formats=formats)
    if html_report:
        write_report(result, tmp, report)


def _decay(t: Any, s: Any, t0: float, t1: float) -> dict[str, Any]:
    """:func:`vsform.core.metrics.decay` of a signal on [t0, t1] under the keys of ``summary.json``."""
    d = decay(t, s, t0, t1)
    if d is None:
        return {"from_s": t0, "to_s": t1}
    return {"from_s": d.start, "to_s": d.end, "peak": d.peak, "peak_time_s": d.peak_time, "end": d.final,
            "decay_rate_per_s": d.rate, "time_to_1pct_of_peak_s": d.time_to_fraction}


SUMMARY_ROBOTS = 100
"""summary.json's ``robots`` lists every robot of a run of at most this many; of a larger one, the this many
with the largest ``max_position_error_m`` (largest first), and ``robot_statistics`` sums up every robot."""

_QUANTILES = {"min": 0.0, "p5": 0.05, "median": 0.5, "p95": 0.95, "max": 1.0}


def _distribution(values: Any) -> dict[str, Any]:
    """min, 5 %, median, 95 %, max and mean of per-robot numbers (NaN left out; ``nan`` counts them)."""
    v = np.asarray(values, dtype=float)
    finite = v[np.isfinite(v)]
    out: dict[str, Any] = {k: (float(np.quantile(finite, q)) if finite.size else None) for k, q in _QUANTILES.items()}
    out["mean"] = float(finite.mean()) if finite.size else None
    out["not_finite"] = int(v.size - finite.size)
    return out


def _index_block(t: Any, series: Any, windows: list[tuple[float, float]]) -> dict[str, Any]:
    """An index's numbers in summary.json: initial, peak (and its time), final, decay over each segment."""
    t_peak, i_peak = peak(t, series, float(t[0]))
    return {"initial": float(series[0]), "peak": i_peak, "peak_time_s": t_peak, "final": float(series[-1]),
            "segments": [_decay(t, series, a, b) for a, b in windows]}


def run_summary(result: Any, report: Any, source: str, overrides: list[str], wall_s: float,
                failures: list[Any] | None = None, *, index: RunIndex | None = None) -> dict[str, Any]:
    """The metrics of a run (index (43), per-robot errors (14), decay estimates, the scenario's own registered
    metrics) and its check report. A registered metric that fails is kept as ``{"value": null, "error": ...}``
    with its :class:`~vsform.views.metrics.MetricError` appended to ``failures`` (the run's other outputs are
    written; the command then says so and exits 2); without ``failures`` it raises.

    ``index``: the run's indices computed once (:func:`vsform.views.plot.run_index_of`; None computes them).
    From :data:`vsform.core.metrics.EDGE_INDEX_FROM` robots on, ``formation_index_edges`` holds the index over
    the graph's edges, and ``formation_index`` (43) is null where it was not computed
    (:data:`vsform.result.FULL_INDEX_MAX_PAIR_SAMPLES`). Beyond :data:`SUMMARY_ROBOTS` robots, ``robots`` lists
    the worst of them and ``robot_statistics`` the distribution over all (docs/outputs.md)."""
    t = result.t
    index = run_index_of(result) if index is None else index
    pos = tracking_error_norm(result)
    cuts = sorted({float(p["time"]) for p in result.scenario.get("perturbations", []) if 0 < p["time"] < t[-1]})
    windows = segment_bounds(t, cuts)  # the last one: from the last perturbation to the end
    n = result.n_robots
    final_pos, final_heading, max_pos = pos[-1], result.error[-1, :, 2], pos.max(axis=0)
    listed = np.arange(n)
    statistics: dict[str, Any] | None = None
    if n > SUMMARY_ROBOTS:  # the worst robots by their largest position error (a non-finite one first)
        key = np.where(np.isnan(max_pos), np.inf, max_pos)
        listed = np.argsort(-key, kind="stable")[:SUMMARY_ROBOTS]
        statistics = {
            "robots": n, "listed": SUMMARY_ROBOTS,
            "listed_are": f"the {SUMMARY_ROBOTS} robots with the largest max_position_error_m, largest first "
                          "(position_error_decay_rate_per_s is computed for those only)",
            "final_position_error_m": _distribution(final_pos),
            "final_heading_error_rad": _distribution(final_heading),
            "max_position_error_m": _distribution(max_pos),
        }
    robots = []
    for i in map(int, listed):
        last = _decay(t, pos[:, i], *windows[-1])
        robots.append({
            "robot": i + 1, "name": result.names[i],
            "final_position_error_m": float(final_pos[i]),
            "final_heading_error_rad": float(final_heading[i]),
            "max_position_error_m": float(max_pos[i]),
            "position_error_decay_rate_per_s": last.get("decay_rate_per_s"),
        })
    return _finite({
        "scenario": result.scenario.get("name"), "source": source, "overrides": overrides,
        "law": result.law, "n_robots": result.n_robots, "duration_s": float(t[-1]), "n_samples": int(t.size),
        "formation_index": None if index.full is None else _index_block(t, index.full, windows),
        # from EDGE_INDEX_FROM robots: the index over the graph's edges (vsform.core.metrics.edge_formation_index_of)
        **({"formation_index_edges": {**_index_block(t, index.edges, windows), "edges": index.n_edges}}
           if index.edges is not None else {}),
        "robots": robots,
        **({"robot_statistics": statistics} if statistics is not None else {}),
        # the scenario's own registered metrics ({key: {value, unit, description}}; {} when it lists none):
        # vsform.views.metrics.user_metrics, which the report and the sweep tables use too
        "metrics": metric_block(result, failures=failures),
        "check": report.to_dict(),
        "solver": result.info.get("solver", {}),
        # the sampled loop's and the network's counters (frames dropped, commands lost or saturated,
        # messages sent and lost, coupling in use...), when the run had them
        **({"loop": {k: v for k, v in result.info.items() if k not in ("solver", "network", "safety")}}
           if result.info.get("loop") is not None else {}),
        **({"network": result.info["network"]} if result.info.get("network") is not None else {}),
        # minimum distances, violations and what the safety filter did (only with safety/obstacles/arena)
        **({"safety": s} if (s := safety_summary(result)) is not None else {}),
        "wall_time_s": wall_s,
    })


def _resolved_header(source: str, overrides: list[str]) -> str:

    lines = [f"# Resolved by vsform {__version__} from {source}" + (" with" if overrides else "") + ":"]
    lines += [f"#   --set {o}" for o in overrides]
    lines.append("# Every default is explicit; `vsform run` on this file reproduces the run exactly.")
    return "\n".join(lines) + "\n"


def failure_summary(sc: Scenario, report: CheckReport, source: str, overrides: list[str],
                    wall_s: float) -> dict[str, Any]:
    """summary.json of a run whose simulation failed: the scenario, the check report, no metrics."""
    return {"scenario": sc.name, "source": source, "overrides": overrides, "law": sc.law,
            "n_robots": len(sc.robots), "duration_s": float(sc.duration), "check": report.to_dict(),
            "wall_time_s": wall_s}


def _bound_text(outcome: Outcome) -> str:
    d = outcome.divergence
    if d is None:
        return ""
    return f"; largest position error {d.max_position_error_m:.3g} m (divergence bound {d.bound_m:.3g} m)"


def _report_outcome(outcome: Outcome, report: CheckReport) -> None:
    """The messages of a run that is not a success, after its one-line summary."""
    if outcome.outcome == "solver_failed":
        console.print(f"[red]simulation failed:[/red] {escape(str(outcome.failure['message']))}"  # type: ignore[index]
                      if outcome.failure else "[red]simulation failed[/red]", highlight=False, soft_wrap=True)
        if not report.ok:
            say(f"Theorem {report.theorem} conditions are violated (see above): "
                 + "; ".join(c.name for c in report.violated), "note")
    elif outcome.outcome == "diverged":
        say("the run diverged: " + outcome.problems[0].removeprefix("diverged: "), "error")
    elif outcome.outcome == "incomplete":
        say(next(p for p in outcome.problems if p.startswith("incomplete")), "error")


def _warn_before(report: CheckReport) -> None:
    if not report.ok:
        say(f"Theorem {report.theorem} conditions violated: {violated_text(report)}; running anyway "
             "(the theorem does not guarantee this run: it exits 1)", "warning")


FigureFormatOption = Annotated[list[str] | None, typer.Option(
    "--figure-format", metavar="FMT", help="also write the figures as pdf and/or svg (repeatable, or pdf,svg); "
    "PNG is always written", show_default=False)]


@app.command("run", cls=Command)
def run_command(
    scenario: ScenarioArgument,
    out: Annotated[Path | None, typer.Option(
        "--out", "-o", metavar="DIR", help="output directory (default runs/NAME, NAME the scenario's name)",
        show_default=False)] = None,
    set_: SetOption = None,
    force: Annotated[bool, typer.Option("--force", help="write into an existing non-empty directory: replace "
                                        "the files a run writes, keep every other file")] = False,
    figures: Annotated[bool, typer.Option("--figures/--no-figures", help="draw figures/*.png")] = True,
    html_report: Annotated[bool, typer.Option("--report", help="also write report.html (needs the extra \\[viewer])")]
    = False,
    figure_format: FigureFormatOption = None,
) -> None:
    """Simulate a scenario; write result.nc, trajectory.csv, index.csv, summary.json, scenario.yaml and figures/.

    Exit 0 when the run reached its duration with every condition of Theorem 3.1 / 3.2 holding and every
    position error within the divergence bound (10 times the largest error a robot standing still would
    have, or the formation's size if larger; printed). Exit 1, with the outputs written and summary.json's
    "outcome" saying why, when a condition is violated ("conditions_violated"), the errors exceed the bound
    ("diverged") or the solver fails ("solver_failed": summary.json and scenario.yaml only). Exit 2 on bad
    input, with nothing written.
    """

    def body() -> int:
        formats = figure_formats(figure_format)
        overrides = list(set_ or [])
        sc = load_scenario(scenario, overrides)
        slug = re.sub(r"[^A-Za-z0-9._-]+", "-", sc.name).strip(".-") or "run"  # a name is not a path
        target = out if out is not None else Path("runs") / slug
        check_target(target, force)
        clock = time.perf_counter()
        report = check(sc)
        timings: dict[str, float] = {"check": time.perf_counter() - clock}  # summary.json's timings_s
        _warn_before(report)
        route = engine_route(sc)  # a large generated formation: the fixed-step engine (sim/run.py's rule)
        if route is not None:
            say(route.describe(), "note")
            if html_report:
                say(f"--report at {sc.n_robots} robots: the report computes (43) over every pair and draws every "
                    "robot (it may not finish; docs/large-formations.md)", "warning")
        replacement = Replacement()
        failure: SimulationError | None = None
        result: Result | None = None
        index: RunIndex | None = None
        metric_failures: list[Any] = []
        with terminate_as_interrupt(), atomic_directory(target, force, RUN_OWNS, replacement, _note) as tmp:
            bar = LazyProgress(f"simulating {sc.name}")
            t0 = time.perf_counter()
            try:
                with warnings.catch_warnings():
                    # a diverging state is reported as a SimulationError (time, robot), not as numpy noise
                    warnings.simplefilter("ignore", RuntimeWarning)
                    # the engine reports its stages (build, engine, record) into timings
                    result = simulate(sc, progress=bar, **({"timings": timings} if route is not None else {}))
            except SimulationError as exc:
                failure = exc
            finally:
                bar.close()
            wall = time.perf_counter() - t0
            timings["simulate"] = wall
            (tmp / "scenario.yaml").write_text(_resolved_header(str(scenario), overrides) + sc.to_yaml(),
                                                encoding="utf-8")
            if failure is not None or result is None:
                assert failure is not None
                outcome = failed(failure, report)
                _write_json(tmp / "summary.json", {**outcome.summary_fields(),
                                                   **failure_summary(sc, report, str(scenario), overrides, wall)})
            else:
                def lap(stage: str, since: float) -> float:
                    timings[stage] = time.perf_counter() - since
                    return time.perf_counter()

                clock = time.perf_counter()
                index = run_index_of(result, sc)  # once: summary, index.csv, the index figure, the line below
                clock = lap("index", clock)
                result.save(tmp / "result.nc")  # streamed (vsform.result)
                result.write_csv(tmp, index)
                clock = lap("write", clock)
                outcome = assess(result, report)
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", RuntimeWarning)  # figures of a diverged run
                    summary = {**outcome.summary_fields(), **run_summary(result, report, str(scenario), overrides,
                                                                          wall, metric_failures, index=index)}
                    clock = lap("summary", clock)
                    if figures:
                        standard_figures(result, tmp / "figures", formats=formats, index=index)
                        clock = lap("figures", clock)
                    summary["timings_s"] = timings
                    _write_json(tmp / "summary.json", summary)
                    if html_report:
                        write_report(result, tmp, report)
        if result is not None and index is not None:
            symbol, series = index.shown
            over = f" (over the graph's {index.n_edges} edges)" if index.edges is not None else ""
            full = (f"; I (43) peak {float(index.full.max()):.4g} m², final {float(index.full[-1]):.4g} m²"
                    if index.edges is not None and index.full is not None else "")
            out_console.print(f"{sc.name}: {result.n_robots} robots, {sc.law} law, t = 0..{sc.duration:g} s "
                              f"in {wall:.2f} s; {symbol}{over} peak {float(series.max()):.4g} m², final "
                              f"{float(series[-1]):.4g} m²{full}{_bound_text(outcome)}", highlight=False,
                              soft_wrap=True)
            if figures and (note := subsample_text(result)) is not None:
                say(note, "note")
        _report_outcome(outcome, report)
        _kept(replacement, target)
        tail = "" if outcome.exit_code == 0 else f' (outcome "{outcome.outcome}" in summary.json; exit 1)'
        for exc in metric_failures:  # the user's metric code: named, its value null in summary.json
            say(str(exc), "error")
        if metric_failures:
            tail += f" ({len(metric_failures)} run metric(s) failed: null in summary.json; exit 2)"
        out_console.print(f"wrote {target}/{tail}", highlight=False, soft_wrap=True)
        if failure is not None and STATE["debug"]:
            raise failure
        return 2 if metric_failures else outcome.exit_code

    guarded(body)


# ---------------------------------------------------------------------------------------------------
# plot | animate | report
# ---------------------------------------------------------------------------------------------------


def _result_file(directory: Path) -> Path:
    if directory.is_file():
        return directory
    path = directory / "result.nc"
    if not path.exists():
        if (directory / "summary.json").exists():
            raise ScenarioError(f"{directory}: no result.nc here (its summary.json says why: the run did not "
                                "produce one)")
        raise ScenarioError(f"{directory}: no result.nc here (write one with `vsform run SCENARIO --out {directory}`)")
    return path


@app.command("plot", cls=Command)
def plot_command(
    directory: RunDirArgument,
    out: Annotated[Path | None, typer.Option("--out", "-o", metavar="DIR", help="figure directory (default "
                                             "DIR/figures)", show_default=False)] = None,
    force: ForceOption = False,
    figure_format: FigureFormatOption = None,
) -> None:
    """Re-draw the figures of a saved run (paths, index I(t), errors, inputs) from its result.nc."""

    def body() -> int:
        formats = figure_formats(figure_format)
        result = load_result(_result_file(directory))
        target = out if out is not None else (directory if directory.is_dir() else directory.parent) / "figures"
        with staged_files(target, force, _note) as tmp:
            names = [p.name for p in standard_figures(result, tmp, formats=formats)]
        out_console.print(f"wrote {', '.join(str(target / n) for n in names)}", highlight=False, soft_wrap=True)
        return 0

    guarded(body)


@app.command("animate", cls=Command)
def animate_command(
    directory: RunDirArgument,
    fmt: Annotated[str | None, typer.Option("--format", "-f", metavar="FORMAT", help="mp4 (H.264, bundled ffmpeg) "
                                            "or gif (Pillow); default: the suffix of --out, else mp4",
                                            show_default=False)] = None,
    out: Annotated[Path | None, typer.Option("--out", "-o", metavar="FILE", help="file to write, .mp4 or .gif "
                                             "(default DIR/animation.FORMAT)", show_default=False)] = None,
    fps: Annotated[int, typer.Option("--fps", metavar="N", help="frames per second")] = 20,
    frames: Annotated[int, typer.Option("--frames", metavar="N", help="at most this many frames, spread over "
                                        "the run")] = 200,
    dpi: Annotated[int, typer.Option("--dpi", metavar="N", help="resolution (960 x 480 pixels at 100)")] = 100,
    force: ForceOption = False,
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
        refuse_existing([target], force)
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

        with terminate_as_interrupt(), Progress(TextColumn(f"animating {target.name}"), BarColumn(),
                                                MofNCompleteColumn(), TimeElapsedColumn(), console=console) as bar:
            task = bar.add_task("frames", total=None)
            path = animate(result, target, fmt=kind, fps=fps, max_frames=frames, dpi=dpi,  # type: ignore[arg-type]
                           progress=lambda done, total: bar.update(task, completed=done, total=total))
        out_console.print(f"wrote {path} ({path.stat().st_size / 1e6:.2f} MB)", highlight=False, soft_wrap=True)
        return 0

    guarded(body)


@app.command("report", cls=Command)
def report(
    directory: Annotated[Path, typer.Argument(metavar="DIR", help="a run directory (holding result.nc, and "
                                              "summary.json if any)", show_default=False)],
    force: ForceOption = False,
) -> None:
    """Write DIR/report.html: a self-contained interactive report of a saved run (no network needed)."""

    def body() -> int:
        refuse_existing([directory / REPORT_NAME], force)
        path = report_directory(directory)
        out_console.print(f"wrote {path} ({path.stat().st_size / 1e6:.1f} MB)")
        return 0

    guarded(body)


# ---------------------------------------------------------------------------------------------------
# paper | sweep | launch
# ---------------------------------------------------------------------------------------------------


def progress_runner(label: str) -> Callable[[str, Any], Any]:
    """A simulate_case callable that shows a progress bar per case (rich; works without a terminal)."""
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    def run(name: str, sc: Scenario) -> Result:
        with Progress(TextColumn(f"{label} {escape(name):<24}"), BarColumn(),
                      TextColumn("t = {task.fields[t]:>7.1f} s"), TimeElapsedColumn(), console=console,
                      transient=False) as bar:
            task = bar.add_task(name, total=sc.duration, t=0.0)

            def cb(t: float, total: float) -> None:
                bar.update(task, completed=t, t=t)

            return simulate(sc, progress=cb)

    return run


@app.command("paper", cls=Command)
def paper(
    out: Annotated[Path, typer.Option("--out", "-o", metavar="DIR", help="output directory")] = Path("paper-results"),
    html_report: Annotated[bool, typer.Option("--report", help="also write CASE/report.html for every case "
                                              "(needs the extra \\[viewer])")] = False,
    force: Annotated[bool, typer.Option("--force", help="write into an existing non-empty directory: replace "
                                        "the files the study writes, keep every other file")] = False,
) -> None:
    """Reproduce the paper: Section 4 (Figures 5-10), the Section-5 trajectory (Figures 12-13), and the
    Section-5 experiment with E-Puck robots in the loop (experiment-epuck/).

    Writes each case's CSV and netCDF, the figures, findings.json (every finding with its criterion,
    threshold, measured numbers and verdict) and experiment-epuck/. Without mujoco (the light core) the
    experiment's MuJoCo cases are skipped, and said so here and in findings.json.

    Exit 0 when every case ran and every finding was measured, whatever its verdict (a finding that does
    not hold is a result, reported as such); 1 when a case failed to run; 2 on bad input.
    """

    def body() -> int:
        t0 = time.perf_counter()
        check_target(out, force)
        replacement = Replacement()
        with terminate_as_interrupt(), atomic_directory(out, force, PAPER_OWNS, replacement, _note) as tmp:
            run = run_paper(tmp, simulate_case=progress_runner("simulating"))
            if html_report:
                for case, r in run.results.items():
                    write_report(r, tmp / case)
        found = run.findings
        table = Table(title=f"Findings of Sadowska et al. (2011), measured ({time.perf_counter() - t0:.1f} s)")
        table.add_column("id")
        table.add_column("finding (source)")
        table.add_column("measured")
        table.add_column("verdict")
        for f in found:
            table.add_row(escape(f.id), escape(f"{f.claim} ({f.source})"), escape(f.summary()),
                          "[green]holds[/green]" if f.holds else "[red]does not hold[/red]")
        wide = Console(width=max(out_console.width, 170))
        wide.print(table)
        n_ok = sum(f.holds for f in found)
        out_console.print(f"{n_ok}/{len(found)} findings hold; results, figures and findings.json in {out}/",
                          highlight=False, soft_wrap=True)
        if run.experiment is not None:
            out_console.print("\nSection 5 with E-Puck robots in the loop (experiment-epuck/experiment.md):")
            out_console.print(run.experiment.markdown(), highlight=False, soft_wrap=True)
        for s in run.skipped:
            say(s.text() + " (listed under \"skipped\" in findings.json)", "warning")
        _kept(replacement, out)
        return 0

    guarded(body)


SWEEP_EXAMPLE = """\
A sweep file names a scenario as its base and says what varies, e.g.

    name: delay-study
    base: mine.yaml            # a scenario file, relative to this one
    set: {duration: 30}        # overrides of every run
    grid:                      # every combination of these values
      network.delay: [0, 0.05, 0.1]
      robots[2].gains.c_x: [1, 2]
    repeats: 3                 # each point under 3 derived seeds
"""


@app.command("sweep", cls=Command, help="Run a parameter study: a base scenario, a grid and/or random samples "
             "of overrides, repeats.\n\n" + SWEEP_EXAMPLE + "\nExit 0 when the study ran (runs that diverge are "
             "rows of its table, counted), 2 on bad input.")
def sweep_command(
    spec: Annotated[Path, typer.Argument(metavar="SWEEP", help="the sweep file (.yaml, .yml or .toml)",
                                         show_default=False)],
    out: Annotated[Path | None, typer.Option("--out", "-o", metavar="DIR", help="output directory (default: "
                                             "results/ beside the sweep file); a restart into it resumes",
                                             show_default=False)] = None,
    workers: Annotated[int | None, typer.Option("--workers", min=1, metavar="N", help="local processes (default: "
                                                "CPU count); 1 runs in this process", show_default=False)] = None,
    dask: Annotated[str | None, typer.Option("--dask", metavar="ADDRESS", help="run on a dask.distributed "
                                             "scheduler at ADDRESS, or 'local' for an embedded cluster on 127.0.0.1",
                                             show_default=False)] = None,
    force: Annotated[bool, typer.Option("--force", help="discard the runs of a different sweep in --out")] = False,
    dry_run: Annotated[bool, typer.Option("--dry-run", help="list the runs and stop")] = False,
    html_report: Annotated[bool, typer.Option("--report", help="also write sweep-report.html: the metric table "
                                              "and its plots (needs the extra \\[viewer])")] = False,
    report_run: Annotated[list[str] | None, typer.Option("--report-run", metavar="RUN_ID", help="simulate that run "
                                                         "again into reports/RUN_ID/ with its report.html "
                                                         "(repeatable)")] = None,
) -> None:

    def body() -> int:
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        expect_kind(read_scenario_data(spec), str(spec), "sweep")
        if dry_run:
            out_console.print(describe_plan(spec), highlight=False, soft_wrap=True)
            return 0
        target = out if out is not None else spec.parent / "results"
        with Progress(TextColumn(f"sweep {escape(spec.name)}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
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


@app.command("launch", cls=Command)
def launch_command(
    scenario: Annotated[Path, typer.Argument(metavar="SCENARIO", help="scenario file (.yaml, .yml or .toml), with "
                                             "a sample_period", show_default=False)],
    out: Annotated[Path | None, typer.Option("--out", "-o", metavar="DIR",
                                             help="output directory (default runs/NAME-launch)",
                                             show_default=False)] = None,
    set_: SetOption = None,
    clock: Annotated[str, typer.Option("--clock", metavar="CLOCK", help="lockstep (every agent steps once per sample; "
                                       "deterministic) | realtime (wall-clock rate)")] = "lockstep",
    listen: Annotated[str | None, typer.Option("--listen", metavar="ENDPOINT", help="the hub's Zenoh endpoint "
                                               "(default tls/127.0.0.1:PORT, a free port; tcp/... only with "
                                               "--insecure)", show_default=False)]
    = None,
    connect: Annotated[list[str] | None, typer.Option("--connect", metavar="ENDPOINT", help="further Zenoh endpoint "
                                                      "every process connects to (repeatable)")] = None,
    remote: Annotated[list[int] | None, typer.Option(
        "--remote", metavar="ROBOT",
        help="robot whose agent runs elsewhere (repeatable; start it with python -m vsform.runtime.agent)",
    )] = None,
    run_id: Annotated[str | None, typer.Option("--run-id", metavar="ID", help="run id in the key expressions "
                                               "(default NAME-RANDOM)", show_default=False)] = None,
    command_timeout: Annotated[float | None, typer.Option("--command-timeout", metavar="SECONDS", help="the world "
                                                          "stops a robot without a command for this long (default: "
                                                          "5 sample periods)", show_default=False)] = None,
    kill: Annotated[list[str] | None, typer.Option("--kill", metavar="ROBOT@TIME", help="fault: that robot's "
                                                   "agent kills itself (SIGKILL) at that time (repeatable)")] = None,
    join: Annotated[list[str] | None, typer.Option("--join", metavar="ROBOT@TIME", help="fault: that robot's "
                                                   "agent starts only at that time (repeatable)")] = None,
    force: Annotated[bool, typer.Option("--force", help="write into an existing non-empty directory: replace "
                                        "the files a run writes, keep every other file")] = False,
    figures: Annotated[bool, typer.Option("--figures/--no-figures", help="draw figures/*.png")] = True,
    html_report: Annotated[bool, typer.Option("--report", help="also write report.html (needs the extra \\[viewer])")]
    = False,
    insecure: Annotated[bool, typer.Option("--insecure", help="plain TCP, no access control, unsigned messages: "
                                           "anyone who can reach the endpoints can drive the robots (the default "
                                           "is authenticated: docs/security.md)")] = False,
) -> None:
    """Deploy a scenario: one agent process per robot, a world (plant and camera) and a recorder, over Zenoh.

    Writes what `vsform run` writes (result.nc, trajectory.csv, index.csv, summary.json, scenario.yaml,
    figures/) plus runtime.json (events and counters), launch.json and logs/. Ctrl-C stops the run and
    writes what was recorded (exit 130). Needs the runtime extra (eclipse-zenoh).

    Exit codes as for `vsform run` (summary.json's "outcome"), and 1 when the deployment stopped before the
    duration ("incomplete").
    """

    def body() -> int:
        metric_failures: list[Any] = []
        if clock not in ("lockstep", "realtime"):
            raise ScenarioError(f"--clock: expected lockstep or realtime; got {clock!r}")
        overrides = list(set_ or [])
        sc = load_scenario(scenario, overrides)
        options = LaunchOptions(clock=clock, listen=listen, connect=tuple(connect or ()),  # type: ignore[arg-type]
                                remote=tuple(remote or ()), run_id=run_id, command_timeout=command_timeout,
                                faults=Faults(kill=_robot_times(kill, "--kill"), join=_robot_times(join, "--join")),
                                insecure=insecure)
        check_launchable(sc, options)
        target = out if out is not None else Path("runs") / f"{sc.name}-launch"
        check_target(target, force)
        report = check(sc)
        _warn_before(report)
        replacement = Replacement()
        with terminate_as_interrupt(), atomic_directory(target, force, RUN_OWNS, replacement, _note) as tmp:
            bar = LazyProgress(f"launching {sc.name} ({clock})")

            def started(pids: dict[str, int]) -> None:
                if remote:
                    console.print(escape(remote_instructions(tmp, options)), highlight=False, soft_wrap=True)

            if insecure:
                say(INSECURE_TEXT, "warning")
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", InsecureBusWarning)  # said above, once
                    outcome = launch(sc, tmp, options, progress=bar, on_start=started,
                                     failed_out=target.with_name(target.name + ".failed"))
            finally:
                bar.close()
            if not (tmp / "result.nc").exists():
                raise SimulationError("the run ended before its first output sample; nothing was recorded "
                                      f"(see {target}/logs/)")
            result = load_result(tmp / "result.nc")
            verdict = assess(result, report, complete=outcome.complete)
            if outcome.interrupted:
                verdict = replace(verdict, exit_code=130)
            summary = {**verdict.summary_fields(), **run_summary(result, report, str(scenario), overrides,
                                                                 outcome.wall_s, metric_failures)}
            summary["runtime"] = {"clock": clock, "run": outcome.run, "complete": outcome.complete,
                                  "interrupted": outcome.interrupted, "hub": outcome.hub,
                                  "returncodes": outcome.returncodes, "secure": outcome.secure}
            _write_summary_and_views(tmp, result, report, summary, figures, html_report)
        fi = summary["formation_index"]
        state = "complete" if outcome.complete else f"stopped at t = {result.t[-1]:g} s"
        out_console.print(f"{sc.name}: {result.n_robots} agents over Zenoh ({clock}), {state}, in "
                          f"{outcome.wall_s:.1f} s; I peak {fi['peak']:.4g} m², final {fi['final']:.4g} m²"
                          f"{_bound_text(verdict)}",
                          highlight=False, soft_wrap=True)
        if not outcome.interrupted:
            _report_outcome(verdict, report)
        _kept(replacement, target)
        tail = "" if verdict.exit_code in (0, 130) else f' (outcome "{verdict.outcome}" in summary.json; exit 1)'
        for exc in metric_failures:  # the user's metric code: named, its value null in summary.json
            say(str(exc), "error")
        if metric_failures and verdict.exit_code != 130:
            tail += f" ({len(metric_failures)} run metric(s) failed: null in summary.json; exit 2)"
        out_console.print(f"wrote {target}/{tail}", highlight=False, soft_wrap=True)
        return 2 if metric_failures and verdict.exit_code != 130 else verdict.exit_code

    guarded(body)


def run_cli() -> None:  # pragma: no cover - console entry point helper
    app(prog_name="vsform")


app.command("tune", cls=Command)(tune)  # the command lives in cli/tune.py


if __name__ == "__main__":  # pragma: no cover
    sys.exit(app())
