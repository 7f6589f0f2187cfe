"""Runs per second of ``vsform sweep``: batched ensembles of the fixed-step engine vs the same runs one by one.

    python benchmarks/bench_sweep.py             # one table
    python benchmarks/bench_sweep.py --json      # one JSON object
    python benchmarks/bench_sweep.py --runs 200  # a smaller study

Workload: a Monte Carlo study of the paper's triangle (scenarios/kinematic-connected.yaml, law (16),
connected graph), 10 s simulated with robot 1 displaced by (15, 26) m at t = 5 s, output every 0.1 s;
random samples of three gains (c^x_1, c~^x_12, c~^x_23). Every figure is the wall time of a whole
:func:`vsform.sweep.run_sweep` into a fresh directory (planning and validation of every run, the runs,
the metrics, the run files and the tables), measured in the same run:

* batched -- ``engine: {kind: ensemble, step: 0.005}``: the runs advanced together in ensembles
  (default batch size), in this process (``workers=1``) and on a local pool of 2 processes;
* one by one, engine -- the same with ``batch: 1`` (each run alone through the engine: what
  :func:`vsform.engine.run` per run costs, with the sweep's bookkeeping);
* one by one, adaptive -- ``kind: adaptive``: :func:`vsform.sim.integrate.simulate` per run (LSODA,
  rtol = atol = 1e-9, the compiled closed loop).

The one-by-one rows run the first ``--runs-alone`` samples (the same runs as the first rows of the
batched sweep: the samples are drawn in order from one stream). The last lines compare the batched
rows with the adaptive ones (integration error of RK4 at h = 5 ms) and with one by one (equal).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np
import yaml

from vsform.sweep import METRICS, load_sweep, plan, route, run_sweep

ROOT = Path(__file__).resolve().parents[1]
STEP = 0.005


def write(directory: Path, name: str, runs: int, engine: dict | None) -> Path:
    spec = {
        "name": "bench-sweep",
        "base": str(ROOT / "scenarios" / "kinematic-connected.yaml"),
        "set": {"duration": 10, "output_step": 0.1,
                "perturbations": [{"time": 5, "robot": 1, "displacement": [15, 26]}]},
        "samples": {"n": runs, "keys": {"robots[1].gains.c_x": {"uniform": [2, 8]},
                                        "graph.edges[1].ct_x": {"uniform": [5, 30]},
                                        "graph.edges[2].ct_x": {"uniform": [5, 30]}}},
        "seed": 6,
        "metrics": {"after": 5, "baseline_window": 1.0},
    }
    if engine is not None:
        spec["engine"] = engine
    path = directory / f"{name}.yaml"
    path.write_text(yaml.safe_dump(spec, sort_keys=False))
    return path


def timed(path: Path, out: Path, workers: int) -> tuple[float, list[dict]]:
    shutil.rmtree(out, ignore_errors=True)
    t0 = time.perf_counter()
    res = run_sweep(path, out, workers=workers)
    return time.perf_counter() - t0, res.rows


def same_metrics(a: list[dict], b: list[dict]) -> bool:
    """Whether two tables' metric columns are equal (NaN equal to NaN)."""
    return len(a) == len(b) and all(
        np.array_equal([r[m] for r in a], [r[m] for r in b], equal_nan=True) for m in METRICS)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=1000, help="runs of the batched sweeps (default 1000)")
    ap.add_argument("--runs-alone", type=int, default=200, help="runs of the one-by-one sweeps (default 200)")
    ap.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    args = ap.parse_args()
    alone = min(args.runs_alone, args.runs)
    with tempfile.TemporaryDirectory(prefix="bench-sweep-") as tmp:
        d = Path(tmp)
        batched = write(d, "batched", args.runs, {"kind": "ensemble", "step": STEP})
        single = write(d, "single", alone, {"kind": "ensemble", "step": STEP, "batch": 1})
        adaptive = write(d, "adaptive", alone, {"kind": "adaptive"})
        timed(write(d, "warm", 4, {"kind": "ensemble", "step": STEP}), d / "warm", 1)  # load compiled code
        sweep, base, source = load_sweep(batched)
        specs = plan(sweep, base, source, validate=False)
        t0 = time.perf_counter()
        route(sweep, base, source, specs)
        t_plan = time.perf_counter() - t0
        t_b1, rows_b = timed(batched, d / "b1", 1)
        t_b2, rows_b2 = timed(batched, d / "b2", 2)
        t_s, rows_s = timed(single, d / "s", 1)
        t_a, rows_a = timed(adaptive, d / "a", 1)
    rates = {
        "batched_runs_per_s": args.runs / t_b1,
        "batched_2_workers_runs_per_s": args.runs / t_b2,
        "engine_one_by_one_runs_per_s": alone / t_s,
        "adaptive_one_by_one_runs_per_s": alone / t_a,
        "planning_runs_per_s": args.runs / t_plan,
    }
    peaks_b = np.array([r["I_peak"] for r in rows_b[:alone]])
    same = same_metrics(rows_b[:alone], rows_s)
    rel = float(np.max(np.abs(peaks_b / np.array([r["I_peak"] for r in rows_a]) - 1.0)))
    result = {**rates, "runs": args.runs, "runs_alone": alone, "step": STEP,
              "batched_equals_one_by_one": same,
              "pool_equals_serial": same_metrics(rows_b2, rows_b),
              "max_relative_difference_I_peak_vs_adaptive": rel,
              "robot_steps_per_run": round(10 / STEP) * 3}
    if args.json:
        print(json.dumps(result))
        return
    print(f"vsform sweep: the paper's triangle, 10 s at h = {STEP * 1e3:g} ms, {args.runs} runs batched, "
          f"{alone} one by one (python {sys.version.split()[0]})")
    print(f"{'':42s} {'runs/s':>9s} {'vs engine one by one':>21s}")
    base_rate = rates["engine_one_by_one_runs_per_s"]
    for label, key in [("batched, 1 process", "batched_runs_per_s"),
                       ("batched, pool of 2 processes", "batched_2_workers_runs_per_s"),
                       ("one by one, engine (batch: 1)", "engine_one_by_one_runs_per_s"),
                       ("one by one, adaptive simulate", "adaptive_one_by_one_runs_per_s"),
                       ("(planning alone: validate + route)", "planning_runs_per_s")]:
        print(f"{label:42s} {rates[key]:9.1f} {rates[key] / base_rate:20.1f}x")
    print(f"batched rows equal one-by-one rows: {same}; pool rows equal serial rows: {result['pool_equals_serial']}")
    print(f"largest relative difference of I_peak, batched (RK4) vs adaptive: {rel:.1e}")


if __name__ == "__main__":
    main()
