"""``vsform tune``: design the gains of a formation (:mod:`vsform.tune`).

Registered in :mod:`vsform.cli` as ``app.command("tune")(tune)``. Errors become messages and exit codes by
the rules of every command (:func:`vsform.cli.guard.guarded`): a :class:`~vsform.errors.VsformError` prints
one line and exits 2 (bad input), a failed simulation or a tuning without a feasible candidate exits 1,
``vsform --debug`` shows the traceback.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.markup import escape

from vsform.cli.guard import console, guarded, out_console
from vsform.errors import ScenarioError
from vsform.tune import TuneProgress, load_tuning, run_tuning, write_outputs


def _fmt(x: float) -> str:
    return "n/a" if not math.isfinite(x) else f"{x:.5g}"


def tune(
    file: Annotated[Path, typer.Argument(help="tuning file (.yaml, .yml or .toml)", show_default=False)],
    out: Annotated[Path | None, typer.Option(
        "--out", "-o", help="output directory (default: tune-NAME beside the tuning file); a restart into it "
        "resumes")] = None,
    trials: Annotated[int | None, typer.Option("--trials", min=1, help="number of trials (default: search.trials); "
                                               "more than a finished run had continues it")] = None,
    dask: Annotated[str | None, typer.Option("--dask", help="evaluate the batches on a dask.distributed scheduler "
                                             "at ADDRESS, or 'local' for an embedded cluster on 127.0.0.1")] = None,
    workers: Annotated[int | None, typer.Option("--workers", min=1, help="processes of --dask local (default: "
                                                "CPU count)")] = None,
    force: Annotated[bool, typer.Option("--force", help="discard the journal of a different tuning in --out")] = False,
    html_report: Annotated[bool, typer.Option("--report", help="also write report.html: the figures and the tables "
                                              "on one self-contained page")] = False,
) -> None:
    """Tune the gains: the best objective the theorems allow and the robots can drive.

    Writes tuned.yaml (runnable by `vsform run`), trials.csv, summary.json and the figures into --out.

    The journal there makes a killed run resumable: run the same command again.

    Exit 0 on success, 1 when no candidate met the constraints, 2 on bad input.
    """
    guarded(lambda: _body(file, out, trials, dask, workers, force, html_report),
            interrupted="interrupted; the journal keeps every finished batch: the same command resumes")


def _body(file: Path, out: Path | None, trials: int | None, dask: str | None, workers: int | None, force: bool,
          html_report: bool) -> int:
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    problem = load_tuning(file)
    slug = re.sub(r"[^A-Za-z0-9._-]+", "-", problem.tuning.name).strip(".-") or "tuning"  # a name is not a path
    target = out if out is not None else file.parent / f"tune-{slug}"
    if target.exists() and not target.is_dir():
        raise ScenarioError(f"--out {target}: exists and is not a directory")
    total = trials if trials is not None else problem.tuning.search.trials
    with Progress(TextColumn(f"tuning {escape(problem.tuning.name)}"), BarColumn(), MofNCompleteColumn(),
                  TextColumn("best {task.fields[best]}"), TextColumn("{task.fields[rate]} trials/s"),
                  TimeElapsedColumn(), console=console) as bar:
        task = bar.add_task("trials", total=total, best="n/a", rate="-")

        def cb(p: TuneProgress) -> None:
            bar.update(task, completed=p.done, total=p.total, best=_fmt(p.best),
                       rate="replayed" if p.replayed else f"{p.rate:.1f}")

        run = run_tuning(problem, target, trials=trials, dask=dask, workers=workers, force=force, progress=cb)
    outputs = write_outputs(run, target, report=html_report)
    s: dict[str, Any] = outputs.summary
    rate = f" ({s['trials_per_s']:.1f} trials/s)" if s.get("trials_per_s") else ""
    out_console.print(f"{problem.tuning.name}: {len(run.trials)} trials ({run.evaluated} evaluated now) in "
                      f"{run.wall_s:.1f} s of evaluation{rate}, {run.sampler}", highlight=False, soft_wrap=True)
    base = run.baseline
    out_console.print(f"base gains: {_fmt(base.objective) if base.state == 'complete' else base.state}"
                      + ("" if base.state != "complete" else (" (feasible)" if base.feasible else " (infeasible)")),
                      highlight=False, soft_wrap=True)
    if run.best is None:
        console.print("[yellow]no candidate met the constraints[/yellow]: no tuned.yaml was written; see "
                      f"{escape(str(target / 'trials.csv'))} (column violation)", highlight=False, soft_wrap=True)
        out_console.print(f"wrote {target}/", highlight=False, soft_wrap=True)
        return 1
    imp = s.get("improvement")
    out_console.print(f"best: trial {run.best.number}, objective {_fmt(run.best.outcome.objective)}"
                      + (f" ({100 * imp:.3g} % better than the base gains)" if imp is not None else "")
                      + ": " + ", ".join(f"{p.name} = {v:.5g}" for p, v in zip(problem.parameters, run.best.values,
                                                                                  strict=True)),
                      highlight=False, soft_wrap=True)
    report = outputs.check
    assert report is not None
    if not report.ok:
        names = "; ".join(f"{c.name} ({c.detail})" for c in report.violated)
        console.print(f"[red]vsform check {escape(str(outputs.tuned))}: violated:[/red] {escape(names)}",
                      highlight=False, soft_wrap=True)
        return 1
    out_console.print(f"vsform check {outputs.tuned}: Theorem {report.theorem} conditions hold", highlight=False,
                      soft_wrap=True)
    out_console.print(f"wrote {target}/", highlight=False, soft_wrap=True)
    return 0
