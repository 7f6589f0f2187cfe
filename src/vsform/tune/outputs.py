"""What a tuning writes: the tuned scenario, the trials table, the figures, a summary and a report page.

Output directory (``journal.jsonl`` is the search's own, :mod:`vsform.tune.search`)::

    tuned.yaml        the base scenario with the tuned gains, and a comment block saying how they were
                      found; `vsform run tuned.yaml` runs it, `vsform check tuned.yaml` passes
    trials.csv        one row per trial (floats with round-trip precision); trials.parquet beside it
                      when pyarrow is installed (extra [sweep])
    summary.json      the baseline, the best trial, the improvement, the cost, the check of tuned.yaml
    convergence.png   every trial's objective and the best so far
    before_after.png  I(t), Eq. (43), and the wheel speeds (or the inputs) with the base and the tuned gains
    report.html       with ``report``: both figures and the tables, on one self-contained page
"""

from __future__ import annotations

import base64
import copy
import csv
import html
import io
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from vsform.config.load import scenario_from_dict
from vsform.config.scenario import Scenario
from vsform.config.tune import EDGE_GAINS
from vsform.core.conditions import CheckReport
from vsform.io import atomic_path, plain_data
from vsform.sim.check import check
from vsform.sim.drive import wheel_speeds
from vsform.tune.objective import Evaluator, Outcome, Signals
from vsform.tune.search import TrialRecord, TuningRun
from vsform.tune.spec import Problem
from vsform.version import __version__

TUNED = "tuned.yaml"
TRIALS_CSV = "trials.csv"
TRIALS_PARQUET = "trials.parquet"
SUMMARY = "summary.json"
CONVERGENCE = "convergence.png"
BEFORE_AFTER = "before_after.png"
REPORT = "report.html"


@dataclass(frozen=True)
class TuningOutputs:
    """The files written, and the check of the tuned scenario (None when no trial was feasible)."""

    directory: Path
    files: tuple[Path, ...]
    tuned: Path | None
    check: CheckReport | None
    summary: dict[str, Any]


# ----------------------------------------------------------------------------------------------- scenario
def tuned_data(problem: Problem, values: np.ndarray) -> dict[str, Any]:
    """The base scenario's data (with ``set`` applied) with a candidate's gains written in: per-robot gains
    under ``robots[i].gains``, couplings under the edge's entry of ``graph.edges`` (added when the edge
    comes from a topology)."""
    data = copy.deepcopy(problem.base_data)
    sc = problem.cases[0].scenario
    robots = data["robots"]
    had_graph = isinstance(data.get("graph"), dict)
    graph = data["graph"] if had_graph else {}
    had_edges = isinstance(graph.get("edges"), list)
    edges = graph["edges"] if had_edges else []

    def edge_entry(a: int, b: int) -> dict[str, Any]:
        for k, e in enumerate(edges):
            i, j = (sc.robot_index(r, f"graph.edges[{k + 1}].between") for r in e["between"])
            if {i, j} == {a, b}:
                return e
        entry: dict[str, Any] = {"between": [a + 1, b + 1]}
        edges.append(entry)
        return entry

    for p, v in zip(problem.parameters, values, strict=True):
        for target in p.targets:
            if p.gain in EDGE_GAINS:
                a, b = (int(x) for x in problem.edges[target])
                edge_entry(a, b)[p.gain] = float(v)
            else:
                r = robots[target]
                if not isinstance(r.get("gains"), dict):
                    r["gains"] = {}
                r["gains"][p.gain] = float(v)
    if edges and not had_edges:
        graph["edges"] = edges
    if graph and not had_graph:
        data["graph"] = graph
    return data


def _fmt(x: float) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{x:.6g}"


def outcome_text(o: Outcome) -> str:
    """One line: the objective and the constraints of an outcome."""
    if o.state != "complete":
        return f"{o.state}: {o.message}"
    parts = [f"objective {_fmt(o.objective)}"]
    if math.isfinite(o.saturated_share):
        parts.append(f"wheels saturated {100 * o.saturated_share:.3g} % of the time (peak {_fmt(o.peak_wheel_ratio)} x "
                     "the limit)")
    if math.isfinite(o.min_distance):
        parts.append(f"min distance {_fmt(o.min_distance)} m")
    parts.append("feasible" if o.feasible else "infeasible")
    return ", ".join(parts)


def _term_label(term: Any) -> str:
    extra = []
    for key in ("signal", "component", "after", "window", "fraction"):
        v = getattr(term, key, None)
        if v is not None:
            extra.append(f"{key} {list(v) if isinstance(v, tuple) else v}")
    return f"{term.weight:g} x {term.type}" + (f" ({', '.join(extra)})" if extra else "")


def header_comment(run: TuningRun, best: TrialRecord) -> str:
    """The comment block of tuned.yaml: how the gains were found."""
    p = run.problem
    t = p.tuning
    lines = [f"# Gains tuned by vsform {__version__} (`vsform tune {p.source}`), tuning {t.name!r} "
             f"(fingerprint {p.fingerprint}).",
             f"# Base scenario: {p.base_source}" + (f" with set {json.dumps(t.set)}" if t.set else "") + ".",
             "# Free gains: " + "; ".join(f"{q.name} in [{q.low:g}, {q.high:g}]{' (log)' if q.log else ''}"
                                          for q in p.parameters) + ".",
             f"# Objective ({t.objective.aggregate} over {len(p.cases)} case(s)"
             + (f": {', '.join(c.name for c in p.cases)}" if p.cases[0].name else "") + "): "
             + " + ".join(_term_label(x) for x in t.objective.terms) + ".",
             "# Constraints: Theorem " + ("3.2" if p.law == "dynamic" else "3.1") + " (hard: never simulated when "
             "violated)"
             + (f"; wheels of profile {t.constraints.wheels.profile.name!r} saturated at most "
                f"{100 * t.constraints.wheels.max_saturated_share:g} % of the time" if t.constraints.wheels else "")
             + (f"; robots at least {t.constraints.min_distance:g} m apart" if t.constraints.min_distance else "")
             + ".",
             f"# Search: {run.sampler}, seed {t.search.seed}, {len(run.trials)} trials in batches of "
             f"{t.search.batch}, {run.wall_s:.1f} s of evaluation; fixed-step RK4, step {p.options.step:g} s.",
             f"# Best: trial {best.number}: {outcome_text(best.outcome)}.",
             f"# Base gains: {outcome_text(run.baseline)}.",
             "# Every gain not listed as free is the base scenario's."]
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------------------------------------- tables
def trial_columns(problem: Problem) -> list[str]:
    """The trials table's columns."""
    cols = ["trial", "batch", "state", "feasible", "objective", "told"]
    cols += [p.name for p in problem.parameters]
    cols += [f"term{k + 1}:{t.type}" for k, t in enumerate(problem.tuning.objective.terms)]
    if len(problem.cases) > 1:
        cols += [f"case:{c.name}" for c in problem.cases]
    cols += ["saturated_share", "peak_wheel_ratio", "min_distance", "violation", "message"]
    return cols


def trial_rows(run: TuningRun) -> list[list[Any]]:
    p = run.problem
    rows = []
    n_terms, n_cases = len(p.tuning.objective.terms), len(p.cases)
    for r in run.trials:
        o = r.outcome
        row: list[Any] = [r.number, r.batch, o.state, o.feasible, o.objective,
                          math.nan if r.told is None else r.told, *(float(v) for v in r.values)]
        row += list(o.terms) if o.terms else [math.nan] * n_terms
        if n_cases > 1:
            row += list(o.cases) if o.cases else [math.nan] * n_cases
        row += [o.saturated_share, o.peak_wheel_ratio, o.min_distance, o.violation, o.message]
        rows.append(row)
    return rows


def _cell(v: Any) -> Any:
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ("" if math.isnan(v) else repr(v))
    return v


def write_trials(run: TuningRun, directory: Path) -> list[Path]:
    """trials.csv (and trials.parquet when pyarrow is installed)."""
    cols = trial_columns(run.problem)
    rows = trial_rows(run)
    path = directory / TRIALS_CSV
    with atomic_path(path) as tmp, open(tmp, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(cols)
        w.writerows([[_cell(v) for v in row] for row in rows])
    out = [path]
    try:  # optional extra [sweep]: the Parquet copy of the table
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return out
    table = pa.table({c: [row[k] for row in rows] for k, c in enumerate(cols)})
    with atomic_path(directory / TRIALS_PARQUET) as tmp:
        pq.write_table(table, tmp)
    out.append(directory / TRIALS_PARQUET)
    return out


# ------------------------------------------------------------------------------------------------ figures
def _save(fig: Any, path: Path) -> Path:
    import matplotlib.pyplot as plt  # heavy: only when a figure is drawn

    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=120, format="png")
    plt.close(fig)
    return path


def convergence_figure(run: TuningRun, path: Path) -> Path:
    """Every trial's objective (feasible: dots; infeasible: crosses, at their objective) and the best so far."""
    import matplotlib

    matplotlib.use("Agg")  # headless: only when a figure is drawn
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4.2), layout="constrained")
    n = np.array([r.number for r in run.trials])
    obj = np.array([r.outcome.objective for r in run.trials])
    ok = np.array([r.outcome.state == "complete" and r.outcome.feasible for r in run.trials])
    bad = np.array([r.outcome.state == "complete" and not r.outcome.feasible for r in run.trials])
    ax.plot(n[ok], obj[ok], "o", ms=3.5, color="C0", label="feasible trial")
    if bad.any():
        ax.plot(n[bad], obj[bad], "x", ms=3.5, color="0.6", label="infeasible trial (constraint violated)")
    best = np.full(n.size, np.nan)
    cur = math.inf
    for k in range(n.size):
        if ok[k]:
            cur = min(cur, obj[k])
        best[k] = cur if math.isfinite(cur) else np.nan
    ax.step(n, best, where="post", color="C3", lw=1.6, label="best feasible so far")
    b = run.baseline
    if b.state == "complete":
        ax.axhline(b.objective, color="k", ls="--", lw=1,
                   label=f"base gains ({'feasible' if b.feasible else 'infeasible'})")
    finite = obj[np.isfinite(obj)]
    if finite.size and finite.min() > 0 and finite.max() / finite.min() > 100:
        ax.set_yscale("log")
    ax.set_xlabel("trial")
    ax.set_ylabel("objective")
    ax.set_title(f"{run.problem.tuning.name}: {run.sampler}, {len(run.trials)} trials")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return _save(fig, path)


def before_after_figure(run: TuningRun, base: list[Signals], tuned: list[Signals], path: Path) -> Path:
    """I(t) with the base and the tuned gains (every case), and the wheel speeds of the first case."""
    import matplotlib

    matplotlib.use("Agg")  # headless: only when a figure is drawn
    import matplotlib.pyplot as plt

    p = run.problem
    wheels = p.tuning.constraints.wheels
    fig, axes = plt.subplots(2, 1, figsize=(9, 7), layout="constrained")
    ax = axes[0]
    single = base[0].position.shape[1] < 2  # I(t) is 0 for one robot: show its position error instead
    for k, (sb, st) in enumerate(zip(base, tuned, strict=True)):
        label = f" ({p.cases[k].name})" if p.cases[k].name else ""
        yb, yt = ((np.linalg.norm(s.error[..., :2], axis=-1).max(axis=1) if single else s.index) for s in (sb, st))
        ax.plot(sb.t, yb, ls="--", color=f"C{k}", lw=1, label=f"base gains{label}")
        ax.plot(st.t, yt, color=f"C{k}", lw=1.4, label=f"tuned gains{label}")
    pos = np.concatenate([ln.get_ydata()[ln.get_ydata() > 0] for ln in ax.get_lines()])
    if pos.size and pos.max() / max(pos.min(), 1e-300) > 1e3:
        ax.set_yscale("log")
        ax.set_ylim(max(pos.min(), pos.max() * 1e-8), pos.max() * 2)
    ax.set_ylabel("position error ||(xe, ye)|| [m]" if single else "formation index I(t) (43) [m²]")
    ax.set_title(("position error" if single else "formation index") + ", base and tuned gains")
    ax.legend(fontsize=8, ncol=2)
    ax.grid(alpha=0.3)
    ax = axes[1]
    sb, st = base[0], tuned[0]
    n = sb.position.shape[1]
    if wheels is not None:
        prof = wheels.profile
        for s, ls, who in ((sb, "--", "base"), (st, "-", "tuned")):
            n_r = s.velocity.shape[1]
            right, left = wheel_speeds(s.velocity[..., 0], s.velocity[..., 1], np.full(n_r, prof.wheel_radius),
                                       np.full(n_r, prof.axle_length))
            w = np.maximum(np.abs(right), np.abs(left))
            for i in range(n):
                ax.plot(s.t, w[:, i], ls=ls, color=f"C{i % 10}", lw=1 if ls == "--" else 1.3,
                        label=f"robot {i + 1} ({who})" if n <= 8 else None)
        if prof.max_wheel_speed is not None:
            ax.axhline(prof.max_wheel_speed, color="k", lw=1.2, label=f"limit of {prof.name}")
        top = max(float(np.nanmax(ln.get_ydata())) for ln in ax.get_lines())
        if prof.max_wheel_speed is not None and top > 5 * prof.max_wheel_speed:
            ax.set_yscale("log")
        ax.set_ylabel("faster wheel's speed |w| [rad/s]")
        ax.set_title("wheel speeds" + (f" ({p.cases[0].name})" if p.cases[0].name else "")
                     + ": base (dashed) and tuned (solid)")
    else:
        for s, ls, who in ((sb, "--", "base"), (st, "-", "tuned")):
            for i in range(n):
                ax.plot(s.t, s.velocity[:, i, 0], ls=ls, color=f"C{i % 10}", lw=1,
                        label=f"robot {i + 1} ({who})" if n <= 8 else None)
        ax.set_ylabel("forward speed v [m/s]")
        ax.set_title("inputs (no wheels constraint): base (dashed) and tuned (solid)")
    ax.set_xlabel("t [s]")
    ax.legend(fontsize=7, ncol=3)
    ax.grid(alpha=0.3)
    return _save(fig, path)


# ------------------------------------------------------------------------------------------------ summary
def summary_of(run: TuningRun, tuned_check: CheckReport | None) -> dict[str, Any]:
    """The numbers of a tuning (summary.json)."""
    p = run.problem
    best = run.best
    base = run.baseline
    improvement = None
    if best is not None and base.state == "complete" and base.objective != 0:
        improvement = (base.objective - best.outcome.objective) / abs(base.objective)
    counts: dict[str, int] = {}
    for r in run.trials:
        key = r.outcome.state if r.outcome.state != "complete" else ("feasible" if r.outcome.feasible else "infeasible")
        counts[key] = counts.get(key, 0) + 1
    return plain_data({
        "tuning": p.tuning.name, "source": p.source, "base": p.base_source, "fingerprint": p.fingerprint,
        "sampler": run.sampler, "seed": p.tuning.search.seed, "trials": len(run.trials),
        "evaluated_this_session": run.evaluated, "outcomes": counts, "evaluation_wall_s": run.wall_s,
        "trials_per_s": len(run.trials) / run.wall_s if run.wall_s > 0 else None,
        "cases": [c.name or "base" for c in p.cases], "aggregate": p.tuning.objective.aggregate,
        "terms": [_term_label(t) for t in p.tuning.objective.terms],
        "parameters": [{"name": q.name, "low": q.low, "high": q.high, "log": q.log, "base": float(b),
                        "tuned": None if best is None else float(best.values[k])}
                       for k, (q, b) in enumerate(zip(p.parameters, p.base_values, strict=True))],
        "baseline": base.to_dict(),
        "best": None if best is None else {"trial": best.number, **best.outcome.to_dict()},
        "improvement": improvement,
        "check": None if tuned_check is None else tuned_check.to_dict(),
    })


def _img(path: Path) -> str:
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return f'<img alt="{html.escape(path.name)}" src="data:image/png;base64,{data}" style="max-width:100%">'


def report_page(run: TuningRun, summary: dict[str, Any], figures: list[Path]) -> str:
    """A self-contained page: the tables and both figures (no network needed)."""
    esc = html.escape
    best = run.best
    rows = "".join(
        f"<tr><td>{esc(q['name'])}</td><td>[{q['low']:g}, {q['high']:g}]</td><td>{q['base']:.6g}</td>"
        f"<td>{'' if q['tuned'] is None else format(q['tuned'], '.6g')}</td></tr>" for q in summary["parameters"])
    imp = summary["improvement"]
    lines = [f"<li>base gains: {esc(outcome_text(run.baseline))}</li>",
             f"<li>tuned (trial {best.number}): {esc(outcome_text(best.outcome))}</li>" if best else
             "<li>no feasible trial</li>",
             f"<li>improvement of the objective: {100 * imp:.3g} %</li>" if imp is not None else "",
             f"<li>cost: {len(run.trials)} trials, {run.wall_s:.1f} s of evaluation ({esc(run.sampler)})</li>",
             f"<li>objective ({esc(summary['aggregate'])} over {len(summary['cases'])} case(s)): "
             f"{esc(' + '.join(summary['terms']))}</li>"]
    check_line = ""
    if summary["check"] is not None:
        ok = summary["check"]["ok"]
        check_line = f"<p>vsform check of {TUNED}: {'all conditions hold' if ok else 'VIOLATED'}</p>"
    body = (f"<h1>{esc(run.problem.tuning.name)}: tuned gains</h1><ul>{''.join(lines)}</ul>{check_line}"
            f"<h2>Gains</h2><table><tr><th>gain</th><th>bounds</th><th>base</th><th>tuned</th></tr>{rows}</table>"
            + "".join(f"<h2>{esc(f.stem.replace('_', ' '))}</h2>{_img(f)}" for f in figures))
    style = ("body{font-family:sans-serif;max-width:1000px;margin:2em auto;color:#222}"
             "table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:2px 8px;text-align:right}")
    return (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{esc(run.problem.tuning.name)}</title>"
            f"<style>{style}</style></head><body>{body}</body></html>\n")


def write_outputs(run: TuningRun, directory: str | Path, *, report: bool = False,
                  evaluator: Evaluator | None = None) -> TuningOutputs:
    """Write tuned.yaml, trials.csv (.parquet), summary.json, the figures (and report.html) into ``directory``.

    Without a feasible trial there is no tuned.yaml; the rest is written. ``evaluator``: one already made
    for the problem (the figures simulate the base and the tuned gains once more).
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    files = write_trials(run, directory)
    tuned_path: Path | None = None
    report_check: CheckReport | None = None
    best = run.best
    if best is not None:
        data = tuned_data(run.problem, best.values)
        body = yaml.safe_dump(data, sort_keys=False, allow_unicode=True, default_flow_style=None)
        text = header_comment(run, best) + body
        tuned_sc = tuned_scenario(text, directory / TUNED)
        report_check = check(tuned_sc)
        with atomic_path(directory / TUNED) as tmp:
            tmp.write_text(text, encoding="utf-8")
        tuned_path = directory / TUNED
        files.append(tuned_path)
    summary = summary_of(run, report_check)
    with atomic_path(directory / SUMMARY) as tmp:
        tmp.write_text(json.dumps(_json_ready(summary), indent=2, allow_nan=False) + "\n", encoding="utf-8")
    files.append(directory / SUMMARY)
    figures = [convergence_figure(run, directory / CONVERGENCE)]
    if best is not None:
        ev = evaluator or Evaluator(run.problem)
        base_signals = ev.base_signals(None) if run.baseline.state == "complete" else ev.base_signals(
            run.problem.start())
        figures.append(before_after_figure(run, base_signals, ev.base_signals(best.values), directory / BEFORE_AFTER))
    files += figures
    if report:
        with atomic_path(directory / REPORT) as tmp:
            tmp.write_text(report_page(run, summary, figures), encoding="utf-8")
        files.append(directory / REPORT)
    return TuningOutputs(directory, tuple(files), tuned_path, report_check, summary)


def tuned_scenario(text: str, path: Path) -> Scenario:
    """Validate the tuned scenario's text as `vsform run` would read it."""
    return scenario_from_dict(yaml.safe_load(io.StringIO(text)), str(path))


def _json_ready(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _json_ready(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_json_ready(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, str) and x in ("nan", "inf", "-inf"):
        return None
    return x
