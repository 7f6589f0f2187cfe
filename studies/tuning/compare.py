"""Which optimiser for `vsform tune`: optuna's CMA-ES, TPE and random sampling, and pycma's CMA-ES, measured
on the study's two problems (tune-triangle.yaml, 15 gains; tune-hexagon.yaml, 6 tied gains, 2 cases).

Every optimiser sees the same problem through the same evaluator (vsform.tune.Evaluator: one ensemble per
batch, the Theorem check, the same penalty for a candidate that saturates the wheels), the same first
candidate (the base gains clipped into the bounds), batches of 16 and the same budget; seeds 0 and 1.
pycma works in the same normalised space as optuna's CMA-ES (log scale, [0, 1] per gain), from the
centre with sigma0 = 1/6.

    python studies/tuning/compare.py [--budget-triangle N] [--budget-hexagon N] [--seeds 0 1]

Writes compare.csv (best feasible objective after each trial, per optimiser and seed) and compare.md.
Needs the extra [tune] and `pip install cma`.
"""

from __future__ import annotations

import argparse
import csv
import math
import shutil
import tempfile
import time
from pathlib import Path

import cma
import numpy as np

from vsform.tune import Evaluator, load_tuning, run_tuning
from vsform.tune.search import TrialRecord, _penalty, best_trial, told_value

HERE = Path(__file__).resolve().parent


def best_curve(trials: list[TrialRecord]) -> list[float]:
    out, cur = [], math.inf
    for r in trials:
        if r.outcome.state == "complete" and r.outcome.feasible:
            cur = min(cur, r.outcome.objective)
        out.append(cur)
    return out


def run_optuna(path: Path, sampler: str, seed: int, budget: int) -> tuple[list[TrialRecord], float]:
    problem = load_tuning(path)
    search = problem.tuning.search.model_copy(update={"sampler": sampler, "seed": seed})
    problem = type(problem)(**{**problem.__dict__, "tuning": problem.tuning.model_copy(update={"search": search})})
    out = Path(tempfile.mkdtemp(prefix="compare-"))
    try:
        t0 = time.perf_counter()
        run = run_tuning(problem, out, trials=budget)
        return list(run.trials), time.perf_counter() - t0
    finally:
        shutil.rmtree(out, ignore_errors=True)


def run_pycma(path: Path, seed: int, budget: int) -> tuple[list[TrialRecord], float]:
    problem = load_tuning(path)
    ev = Evaluator(problem)
    lo, hi = problem.lows(), problem.highs()
    log = np.array([p.log for p in problem.parameters])

    def to_gains(u: np.ndarray) -> np.ndarray:
        u = np.clip(u, 0.0, 1.0)
        return np.where(log, np.exp(np.log(lo) + u * (np.log(hi) - np.log(lo))), lo + u * (hi - lo))

    t0 = time.perf_counter()
    base = ev.baseline()
    trials: list[TrialRecord] = []
    first = ev.evaluate([problem.start()])[0]
    trials.append(TrialRecord(0, 0, problem.start(), first, told_value(first, *_penalty([], base, [first]))))
    es = cma.CMAEvolutionStrategy(np.full(problem.dimension, 0.5), 1 / 6,
                                  {"bounds": [0, 1], "popsize": 16, "seed": seed + 1, "verbose": -9})
    b = 1
    while len(trials) < budget:
        us = es.ask()
        rows = np.array([to_gains(np.asarray(u)) for u in us])
        outs = ev.evaluate(rows)
        w, s = _penalty(trials, base, outs)
        told = [told_value(o, w, s) for o in outs]
        worst = max([v for v in told if v is not None], default=1.0)
        es.tell(us, [v if v is not None else 10 * abs(worst) + 1 for v in told])
        trials += [TrialRecord(len(trials) + k, b, rows[k], o, told[k]) for k, o in enumerate(outs)]
        b += 1
    return trials[:budget], time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--budget-triangle", type=int, default=401)
    ap.add_argument("--budget-hexagon", type=int, default=241)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    args = ap.parse_args()
    rows = []
    summary = []
    for name, file, budget in (("triangle", "tune-triangle.yaml", args.budget_triangle),
                               ("hexagon", "tune-hexagon.yaml", args.budget_hexagon)):
        for opt in ("optuna-cmaes", "optuna-tpe", "optuna-random", "pycma"):
            for seed in args.seeds:
                if opt == "pycma":
                    trials, wall = run_pycma(HERE / file, seed, budget)
                else:
                    trials, wall = run_optuna(HERE / file, opt.split("-")[1], seed, budget)
                curve = best_curve(trials)
                best = best_trial(trials)
                n_feasible = sum(r.outcome.state == "complete" and r.outcome.feasible for r in trials)
                print(f"{name:9s} {opt:14s} seed {seed}: best {curve[-1]:.4g} (trial {best.number if best else '-'}), "
                      f"{n_feasible}/{len(trials)} feasible, {wall:.0f} s", flush=True)
                summary.append((name, opt, seed, curve, n_feasible, wall))
                rows += [(name, opt, seed, k, v) for k, v in enumerate(curve)]
    with open(HERE / "compare.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["problem", "optimiser", "seed", "trial", "best_feasible_objective"])
        w.writerows([(p, o, s, k, repr(v) if math.isfinite(v) else "") for p, o, s, k, v in rows])
    lines = ["| problem | optimiser | best after 1/4 of the budget | after 1/2 | after all | feasible trials "
             "| seconds |", "|---|---|---|---|---|---|---|"]
    for name, opt, seed, curve, n_feasible, wall in summary:
        n = len(curve)
        q = [curve[max(0, n // 4 - 1)], curve[max(0, n // 2 - 1)], curve[-1]]
        lines.append(f"| {name} | {opt} (seed {seed}) | " + " | ".join(f"{v:.4g}" if math.isfinite(v) else "none"
                                                                       for v in q)
                     + f" | {n_feasible}/{n} | {wall:.0f} |")
    (HERE / "compare.md").write_text("\n".join(lines) + "\n", encoding="utf-8")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
