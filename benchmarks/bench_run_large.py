"""`vsform run` of a large generated formation, end to end: wall time by stage and peak memory (issue 18 item 4).

    python benchmarks/bench_run_large.py                       # N = 1e3, 1e4, 1e5: one table
    python benchmarks/bench_run_large.py --sizes 1000 10000    # chosen sizes
    python benchmarks/bench_run_large.py --json                # one JSON object instead of the tables

Workload: examples/scenarios/generated-ring.yaml with ``--set formation.robots=N`` (a ring of N robots on a
circle of radius 2 m behind v = 1 m/s, omega = 0.2 sin t rad/s; gains (1.5, 3, 2), couplings (1, 2, 0.5),
offsets (0.1 m, 0.1 m, 0.05 rad)), kinematic law, ``duration`` 10 s and ``output_step`` 1 s (11 samples;
``--duration``, ``--output-step``). From 1000 robots the run goes to the fixed-step engine (RK4, h = 0.01 s:
docs/large-formations.md).

Two measurements per N, each in a fresh process (so that one N's peak memory is not another's):

* ``vsform run`` -- the command itself (``python -m vsform.cli run FILE --set ... --out DIR``, figures on): its
  wall time, and its peak resident memory (``ru_maxrss`` of that process, from ``os.wait4``: everything,
  the ~250 MB of imported libraries included). The stages come from the ``timings_s`` block the command
  writes into summary.json: check (Theorem 3.1), build (the System and the engine's arrays), engine (the
  RK4 steps), record (the closed loop evaluated along the states, with the desired headings' continuation
  table), index (I_E over the graph's edges, and (43) where cheap), write (result.nc and the CSV files),
  summary (summary.json's numbers), figures. "other" is the rest of the wall time: the interpreter, the
  imports, loading and validating the scenario, the directory's staging.
* ``stages`` -- the same steps called in process one after another (load, check, simulate, index, save,
  csv, summary, figures), the resident memory after each and the peak so far (``ru_maxrss``), to show
  which stage sets the peak.

Timings on a shared machine are noisy: the load average (``uptime``) is printed with the table; each figure
is one measurement.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("MPLBACKEND", "Agg")

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "examples" / "scenarios" / "generated-ring.yaml"
SIZES = (1_000, 10_000, 100_000)
STAGES = ("check", "build", "engine", "record", "index", "write", "summary", "figures")


def load_average() -> str:
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True, check=False).stdout.strip()
    except OSError:
        return " ".join(f"{x:.2f}" for x in os.getloadavg())


def overrides(n: int, duration: float, output_step: float) -> list[str]:
    return [f"formation.robots={n}", f"duration={duration:g}", f"output_step={output_step:g}"]


def run_command(n: int, duration: float, output_step: float, timeout: float) -> dict[str, Any]:
    """``vsform run`` in its own process: wall time, ru_maxrss, and the stages of its summary.json."""
    with tempfile.TemporaryDirectory(prefix="bench-run-large-") as tmp:
        out = Path(tmp) / "run"
        cmd = [sys.executable, "-m", "vsform.cli", "run", str(SCENARIO), "--out", str(out)]
        for o in overrides(n, duration, output_step):
            cmd += ["--set", o]
        start = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        try:
            text, _ = proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()
            return {"n": n, "error": f"timed out after {timeout:g} s"}
        wall = time.perf_counter() - start
        # communicate() has reaped it: its rusage is in RUSAGE_CHILDREN only as a maximum over children, so
        # each size runs from a fresh parent (main) and this reads that parent's children
        rss = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss * 1024
        if proc.returncode not in (0, 1):
            return {"n": n, "error": f"exit {proc.returncode}: {text[-500:]}"}
        summary = json.loads((out / "summary.json").read_text())
        sizes = {p.name: p.stat().st_size for p in out.iterdir() if p.is_file()}
        timings = summary.get("timings_s", {})
        row = {"n": n, "wall_s": wall, "peak_rss_bytes": rss, "exit_code": proc.returncode,
               "samples": summary["n_samples"], "timings_s": timings, "files_bytes": sizes,
               "other_s": wall - sum(timings.get(k, 0.0) for k in STAGES),
               "console": [line for line in text.splitlines() if line.strip()]}
        return row


def _rss_now() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def run_stages(n: int, duration: float, output_step: float) -> dict[str, Any]:
    """The command's steps in this process, the resident memory after each (now, and the peak so far)."""
    from vsform.cli import run_summary
    from vsform.cli.outcome import assess
    from vsform.config.load import load_scenario
    from vsform.sim.check import check
    from vsform.sim.run import simulate
    from vsform.views.plot import run_index_of, standard_figures

    rows: list[dict[str, Any]] = []
    clock = time.perf_counter()

    def mark(stage: str) -> None:
        nonlocal clock
        now = time.perf_counter()
        rows.append({"stage": stage, "s": now - clock, "rss_bytes": _rss_now(),
                     "peak_rss_bytes": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024})
        clock = time.perf_counter()

    mark("imports")
    sc = load_scenario(SCENARIO, overrides(n, duration, output_step))
    mark("load")
    report = check(sc)
    mark("check")
    timings: dict[str, float] = {}
    result = simulate(sc, timings=timings)
    mark("simulate")
    index = run_index_of(result, sc)
    mark("index")
    with tempfile.TemporaryDirectory(prefix="bench-run-large-") as tmp:
        result.save(Path(tmp) / "result.nc")
        mark("save")
        result.write_csv(tmp, index)
        mark("csv")
        run_summary(result, report, str(SCENARIO), [], 0.0, [], index=index)
        assess(result, report)
        mark("summary")
        standard_figures(result, Path(tmp) / "figures", index=index)
        mark("figures")
    result_bytes = sum(getattr(result, k).nbytes for k in ("pose", "velocity", "desired", "desired_velocity",
                                                           "error", "place"))
    return {"n": n, "stages": rows, "simulate_s": timings, "result_bytes": result_bytes}


def _mb(b: float) -> str:
    return f"{b / 2**20:,.0f}"


def table(rows: list[dict[str, Any]], stages: list[dict[str, Any]]) -> str:
    head = ["N", "samples", "wall [s]", *STAGES, "other", "peak RSS [MB]", "result.nc [MB]", "trajectory.csv [MB]"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        if "error" in r:
            lines.append(f"| {r['n']:,} | " + r["error"] + " |")
            continue
        t = r["timings_s"]
        cells = [f"{r['n']:,}", str(r["samples"]), f"{r['wall_s']:.1f}",
                 *(f"{t[k]:.1f}" if k in t else "-" for k in STAGES), f"{r['other_s']:.1f}",
                 _mb(r["peak_rss_bytes"]), _mb(r["files_bytes"].get("result.nc", 0)),
                 _mb(r["files_bytes"].get("trajectory.csv", 0))]
        lines.append("| " + " | ".join(cells) + " |")
    if stages:
        names = [s["stage"] for s in stages[0]["stages"]]
        lines += ["", "Resident memory after each stage, in process [MB] (now / peak so far):", "",
                  "| N | result arrays | " + " | ".join(names) + " |", "|" + "---|" * (len(names) + 2)]
        for s in stages:
            cells = [f"{s['n']:,}", _mb(s["result_bytes"])]
            cells += [f"{_mb(x['rss_bytes'])} / {_mb(x['peak_rss_bytes'])}" for x in s["stages"]]
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=list(SIZES))
    parser.add_argument("--duration", type=float, default=10.0)
    parser.add_argument("--output-step", type=float, default=1.0)
    parser.add_argument("--timeout", type=float, default=600.0)
    parser.add_argument("--no-stages", action="store_true", help="only the vsform run rows")
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--one", choices=("command", "stages"), help=argparse.SUPPRESS)
    parser.add_argument("--n", type=int, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.one:  # a child: one measurement, as JSON on stdout
        row = (run_command(args.n, args.duration, args.output_step, args.timeout) if args.one == "command"
               else run_stages(args.n, args.duration, args.output_step))
        print(json.dumps(row))
        return
    before = load_average()
    rows, stages = [], []
    for n in args.sizes:
        for kind, into in (("command", rows), ("stages", stages)):
            if kind == "stages" and args.no_stages:
                continue
            child = subprocess.run([sys.executable, __file__, "--one", kind, "--n", str(n), "--duration",
                                    str(args.duration), "--output-step", str(args.output_step), "--timeout",
                                    str(args.timeout)], capture_output=True, text=True, check=False,
                                   timeout=args.timeout + 60)
            if child.returncode != 0:
                into.append({"n": n, "error": child.stderr.strip().splitlines()[-1:] or ["failed"]})
                continue
            into.append(json.loads(child.stdout.strip().splitlines()[-1]))
    after = load_average()
    if args.json:
        print(json.dumps({"load_before": before, "load_after": after, "runs": rows, "stages": stages}, indent=1))
        return
    print(f"vsform run {SCENARIO.relative_to(ROOT)} --set formation.robots=N --set duration={args.duration:g} "
          f"--set output_step={args.output_step:g}")
    print(f"uptime before: {before}\nuptime after:  {after}\n")
    print(table(rows, [s for s in stages if "stages" in s]))
    for r in rows:
        if r.get("console"):
            print(f"\nN = {r['n']:,}: " + "\n  ".join(r["console"]))


if __name__ == "__main__":
    main()
