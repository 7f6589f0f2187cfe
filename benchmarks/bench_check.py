"""Cost of the condition check (Theorems 3.1 / 3.2) at swarm scale: time, peak memory and verdict (issue 18).

    python benchmarks/bench_check.py                      # N = 3, 1e3, 1e4, 1e5, 1e6: one table
    python benchmarks/bench_check.py --sizes 3 1000       # chosen sizes
    python benchmarks/bench_check.py --json               # one JSON object instead of the table
    git show 929a4ef:src/vsform/core/conditions.py > /tmp/conditions_before.py
    python benchmarks/bench_check.py --conditions /tmp/conditions_before.py   # another version's check

Workload: a ring of N robots behind the unicycle virtual centre v = 1 m/s, omega = 0.2 sin t rad/s
(the same for every N), places on a circle of radius 2 m (so omega_di differs between robots and
v_di >= 0.6 m/s), gains c = (c^x, c^y, c^theta) = (1.5, 3, 2) and couplings (1, 2, 0.5) on every edge,
kinematic law, 20 s on the output grid of 0.05 s (401 samples).

Rows per N, each measured in a fresh subprocess (so that one N's peak memory is not another's), under an
address-space limit (``--memory-limit``, default 6 GiB) and a time limit (``--timeout``):

* ``check_system`` -- :func:`vsform.core.conditions.check_system` alone, on a System assembled from
  arrays (the places as one array, the graph, gains and matrices (18)-(20) as
  :func:`vsform.build.build_system` makes them). Columns: the time to assemble the System ("build"),
  the check's wall and CPU time, its peak of traced memory (tracemalloc: numpy arrays and Python objects
  allocated during the check), the process's peak resident memory (ru_maxrss, ~230 MB of it the
  imported libraries) and the verdict.
* ``generated`` -- the same ring as a scenario with a generated formation (``formation: {robots: N,
  layout: circle, radius: 2, topology: ring, offset: ...}``, what examples/scenarios/generated-ring.yaml
  holds), in process: loading and validating it (``scenario_from_dict``), building the System alone
  (``build_system``), then :func:`vsform.sim.check.check` (which builds it again, then checks), wall and
  CPU time; the peak traced memory of load + check; ru_maxrss.
* ``vsform check`` -- END TO END: the command ``vsform check FILE`` on that scenario written as YAML, in
  its own process (interpreter start, imports, load, build, check, the printed report): wall time, CPU
  time and peak resident memory of that process (its ru_maxrss: everything, the libraries included).
  This is the row of issue 18 item 3 (N = 1e5: <= 10 s and <= 1 GB).
* ``listed`` -- the same ring with its N robots listed one by one (``robots:`` entries, the pre-issue-18
  way to write it; only up to ``--listed-max`` robots, default 10^4): load, build, check as ``generated``.

The in-process rows trace memory while they run (tracemalloc hooks every allocation: their time and CPU
columns include that overhead, large where many Python objects are made, as ``listed``'s); the
``vsform check`` row is not traced.

``--conditions FILE`` measures the ``check_system`` of another copy of conditions.py (in the in-process
rows), so that a before/after comparison runs on the same tree. Timings on a shared machine are noisy
(compare the CPU column when the load is high): each figure is one measurement.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path
from typing import Any

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MPLBACKEND", "Agg")

import numpy as np
import yaml

import vsform.sim.check as check_module
from vsform.build import build_system
from vsform.config.load import scenario_from_dict
from vsform.core import conditions
from vsform.core.closed_loop import System
from vsform.core.formation import Formation, Shape
from vsform.core.graph import Graph
from vsform.core.law import DynamicGains, GainMatrices, TrackingGains
from vsform.core.reference import UnicycleReference
from vsform.sim.check import check
from vsform.timebase import output_grid

SIZES = (3, 1_000, 10_000, 100_000, 1_000_000)
DURATION, STEP = 20.0, 0.05
V, OMEGA = 1.0, "0.2*sin(t)"
GAINS = (1.5, 3.0, 2.0)
COUPLING = (1.0, 2.0, 0.5)
RADIUS = 2.0
OFFSET = (0.1, 0.1, 0.05)
PE = "col(omega_di) persistently exciting (Def. 2.2)"
MODES = ("check_system", "generated", "vsform check", "listed")
VSFORM = Path(sys.executable).with_name("vsform")


def places(n: int) -> np.ndarray:
    """(N, 2) places on a circle of radius RADIUS [m] (N = 3: a triangle), robot 1 on the x axis."""
    a = 2.0 * np.pi * np.arange(n) / n
    return RADIUS * np.stack([np.cos(a), np.sin(a)], axis=1)


def ring_edges(n: int) -> np.ndarray:
    k = np.arange(n)
    e = np.sort(np.stack([k, (k + 1) % n], axis=1), axis=1)
    return e[np.lexsort((e[:, 1], e[:, 0]))]


def _common(n: int) -> dict[str, Any]:
    return {
        "name": f"ring-{n}", "duration": DURATION, "output_step": STEP, "law": "kinematic",
        "reference": {"type": "unicycle", "v": V, "omega": OMEGA, "start": [0, 0, 0]},
        "defaults": {"gains": dict(zip(("c_x", "c_y", "c_theta"), GAINS, strict=True))},
    }


def generated_dict(n: int) -> dict[str, Any]:
    """The ring as a scenario with a generated formation (a few lines whatever N)."""
    coupling = dict(zip(("ct_x", "ct_y", "ct_theta"), COUPLING, strict=True))
    return {**_common(n),
            "formation": {"robots": n, "layout": "circle", "radius": RADIUS, "offset": list(OFFSET),
                          **({"topology": "ring"} if n >= 3 else {})},
            "graph": {"coupling": coupling}}


def listed_dict(n: int) -> dict[str, Any]:
    """The ring as a scenario file would hold it before generated formations: one entry per robot."""
    p = places(n)
    robots = [{"pose": [float(x) + 0.1, float(y) - 0.1, 0.05], "place": [float(x), float(y)]} for x, y in p]
    return {**_common(n), "robots": robots,
            "graph": {"topology": "ring" if n >= 3 else "none",
                      "coupling": dict(zip(("ct_x", "ct_y", "ct_theta"), COUPLING, strict=True))}}


def array_system(n: int) -> System:
    """The ring as a System, from arrays (what build_system makes of generated_dict(n), poses aside)."""
    edges = ring_edges(n) if n >= 3 else np.zeros((0, 2), dtype=np.int64)
    graph = Graph(n, edges, *(np.full(len(edges), g) for g in COUPLING))
    gains = TrackingGains(*(np.full(n, g) for g in GAINS))
    formation = Formation(UnicycleReference(V, OMEGA, (0.0, 0.0, 0.0)), Shape(places(n)))
    return System(formation=formation, graph=graph, gains=gains,
                  dynamic_gains=DynamicGains(np.ones(n), np.ones(n), np.ones(n)),
                  matrices=GainMatrices.build(gains, graph), law="kinematic", mass=np.ones(n),
                  inertia=np.ones(n), initial_state=np.zeros((n, 3)), jumps=(),
                  names=tuple(f"r{i + 1}" for i in range(n)))


def _pe(report: Any) -> dict[str, Any]:
    pe = next((c for c in report.conditions if c.name == PE), None)
    if pe is None:
        return {}
    return {k: pe.values.get(k) for k in ("geometric_mean", "mu", "log_mu") if k in pe.values}


def use_conditions(path: str) -> None:
    """Measure the check_system of another conditions.py (e.g. the one before issue 18), here and in check()."""
    spec = importlib.util.spec_from_file_location("bench_conditions", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)

    def other(system: System, t: np.ndarray, notes: Any = (), **_: Any) -> Any:
        return module.check_system(system, t, notes)

    conditions.check_system = other  # type: ignore[assignment]
    check_module.check_system = other  # type: ignore[assignment]


def _rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def child(n: int, mode: str) -> dict[str, Any]:
    """One in-process measurement, in this (fresh) process."""
    t = output_grid(DURATION, STEP)
    check_system = conditions.check_system
    if mode == "check_system":
        t0 = time.perf_counter()
        system = array_system(n)
        t1 = time.perf_counter()
        tracemalloc.start()
        t2, c2 = time.perf_counter(), time.process_time()
        report = check_system(system, t)
        t3, c3 = time.perf_counter(), time.process_time()
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        out = {"build_s": t1 - t0, "check_s": t3 - t2, "check_cpu_s": c3 - c2, "peak_traced_mb": peak / 2**20}
    else:
        d = generated_dict(n) if mode == "generated" else listed_dict(n)
        c0 = time.process_time()
        t0 = time.perf_counter()
        sc = scenario_from_dict(d, f"ring-{n}")
        t1 = time.perf_counter()
        build_system(sc)  # timed alone: check() builds its own
        t2 = time.perf_counter()
        tracemalloc.start()
        c2 = time.process_time()
        t3 = time.perf_counter()
        report = check(sc)
        t4, c4 = time.perf_counter(), time.process_time()
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        out = {"load_s": t1 - t0, "build_s": t2 - t1, "check_s": t4 - t3, "check_cpu_s": c4 - c2,
               "total_cpu_s": c4 - c0, "peak_traced_mb": peak / 2**20}
    out.update({"ok": bool(report.ok), "violated": [c.name for c in report.violated], **_pe(report),
                "max_rss_mb": _rss_mb()})
    return out


def _limit(memory_limit: float) -> Any:
    def limit() -> None:
        cap = int(memory_limit * 2**30)
        resource.setrlimit(resource.RLIMIT_AS, (cap, cap))
    return limit


def _failure(p: subprocess.CompletedProcess, memory_limit: float, wall: float) -> dict[str, Any]:
    last = (p.stderr.strip().splitlines() or ["?"])[-1]
    if "MemoryError" in p.stderr or "Unable to allocate" in p.stderr:
        last = f"out of memory (> {memory_limit:g} GiB address space)"
    return {"error": last[:120], "wall_s": wall}


def measure_cli(n: int, timeout: float, memory_limit: float) -> dict[str, Any]:
    """``vsform check FILE`` end to end in its own process: wall, CPU and peak RSS of that process."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"ring-{n}.yaml"
        path.write_text(yaml.safe_dump(generated_dict(n), sort_keys=False), encoding="utf-8")
        # a fresh intermediate process whose only child is the command: its RUSAGE_CHILDREN is the command's
        probe = ("import resource, subprocess, sys, time, json; t0 = time.perf_counter(); "
                 "p = subprocess.run(sys.argv[1:], capture_output=True, text=True); w = time.perf_counter() - t0; "
                 "r = resource.getrusage(resource.RUSAGE_CHILDREN); "
                 "print(json.dumps({'rc': p.returncode, 'wall_s': w, 'cpu_s': r.ru_utime + r.ru_stime, "
                 "'max_rss_mb': r.ru_maxrss / 1024, 'out': p.stdout[-4000:], 'err': p.stderr[-2000:]}))")
        cmd = [sys.executable, "-c", probe, str(VSFORM), "check", str(path)]
        t0 = time.perf_counter()
        try:
            p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout,
                               preexec_fn=_limit(memory_limit))
        except subprocess.TimeoutExpired:
            return {"error": f"still running after {timeout:g} s"}
        if p.returncode != 0:
            return _failure(p, memory_limit, time.perf_counter() - t0)
        r = json.loads(p.stdout.strip().splitlines()[-1])
    if r["rc"] not in (0, 1):
        return {"error": (r["err"].strip().splitlines() or ["?"])[-1][:120], "wall_s": r["wall_s"]}
    violated = [line.split("violated: ", 1)[1].split(":", 1)[0] for line in r["err"].splitlines()
                if line.startswith("violated: ")]
    gm = [line for line in r["out"].splitlines() if "geometric mean" in line]
    out = {"check_s": r["wall_s"], "check_cpu_s": r["cpu_s"], "max_rss_mb": r["max_rss_mb"], "ok": r["rc"] == 0,
           "violated": violated}
    if gm:
        out["geometric_mean"] = float(gm[0].split("geometric mean ", 1)[1].split(" ", 1)[0])
    return out


def measure(n: int, mode: str, timeout: float, memory_limit: float, other: str | None = None) -> dict[str, Any]:
    """Run :func:`child` (or the command) in a subprocess under the limits; its JSON, or why there is none."""
    if mode == "vsform check":
        return measure_cli(n, timeout, memory_limit)
    cmd = [sys.executable, __file__, "--child", str(n), mode] + (["--conditions", other] if other else [])
    t0 = time.perf_counter()
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, preexec_fn=_limit(memory_limit))
    except subprocess.TimeoutExpired:
        return {"error": f"still running after {timeout:g} s"}
    wall = time.perf_counter() - t0
    if p.returncode != 0:
        return _failure(p, memory_limit, wall)
    return json.loads(p.stdout.strip().splitlines()[-1])


def table(rows: list[dict[str, Any]]) -> str:
    head = (f"{'N':>9}  {'what':<13} {'load s':>7} {'build s':>8} {'check s':>8} {'cpu s':>7} {'peak MB':>9} "
            f"{'RSS MB':>8}  verdict")
    lines = [head, "-" * len(head)]
    for r in rows:
        m = r["result"]
        if "error" in m:
            lines.append(f"{r['n']:>9}  {r['mode']:<13} {m['error']}")
            continue

        def num(key: str, fmt: str, m: dict[str, Any] = m) -> str:
            return format(m[key], fmt) if key in m else "-"

        gm = m.get("geometric_mean")
        verdict = ("all hold" if m["ok"] else "VIOLATED: " + "; ".join(m["violated"])) + (
            f" (PE geometric mean {gm:.4g} rad/s)" if gm is not None else "")
        lines.append(f"{r['n']:>9}  {r['mode']:<13} {num('load_s', '7.2f'):>7} {num('build_s', '8.3f'):>8} "
                     f"{num('check_s', '8.3f'):>8} {num('check_cpu_s', '7.2f'):>7} "
                     f"{num('peak_traced_mb', '9.1f'):>9} {num('max_rss_mb', '8.0f'):>8}  {verdict}")
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=list(SIZES))
    ap.add_argument("--modes", nargs="+", choices=MODES, default=list(MODES), help="rows to measure")
    ap.add_argument("--listed-max", type=int, default=10_000, help="largest N run with its robots listed")
    ap.add_argument("--timeout", type=float, default=600.0, help="seconds per measurement")
    ap.add_argument("--memory-limit", type=float, default=6.0, help="GiB of address space per measurement")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--conditions", metavar="FILE", help="measure this conditions.py's check_system instead")
    ap.add_argument("--child", nargs=2, metavar=("N", "MODE"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        if args.conditions:
            use_conditions(args.conditions)
        print(json.dumps(child(int(args.child[0]), args.child[1])))
        return 0
    rows = []
    for n in args.sizes:
        for mode in args.modes:
            if mode == "listed" and n > args.listed_max:
                continue
            rows.append({"n": n, "mode": mode,
                         "result": measure(n, mode, args.timeout, args.memory_limit, args.conditions)})
            if not args.json:
                print(table(rows[-1:]).splitlines()[-1], flush=True)
    if args.json:
        print(json.dumps({"duration_s": DURATION, "output_step_s": STEP, "conditions": args.conditions, "rows": rows}))
    else:
        print()
        print(table(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
