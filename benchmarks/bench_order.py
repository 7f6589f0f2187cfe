"""Memory order of the robots (issue 15, item 2): robot-steps per second of the compiled engine for ring,
grid and random-geometric graphs in each internal numbering, all measured in one run.

    python benchmarks/bench_order.py             # one table
    python benchmarks/bench_order.py --json      # the same as one JSON object
    python benchmarks/bench_order.py --quick     # fewer steps and rounds
    python benchmarks/bench_order.py --threads 2

Workload: :func:`vsform.engine.large_formation` (kinematic law (16) with coupling, model (10), RK4 with
the law at every stage, float64). Rows none, rcm, hilbert: the kernels' steady rate in that numbering --
the formation renumbered beforehand, places included, and run with ``order="none"`` -- so that the
one-off renumbering (its cost alone is the ``set-up`` column) does not blur a short measurement; row
auto: the whole :func:`vsform.engine.run_ensemble` call with ``order="auto"`` on the user's numbering,
set-up included. Each is the best of alternating rounds (none, rcm, hilbert, auto, then backwards: a
change of the machine's load hits every order alike). ``/ ring``: the rate over the ring's rate at the
same N in the user's numbering, measured in the same run (``CPU time / ring``: the same from the CPU times, as
time per robot-step: the issue's "within 1.5x of a ring" is this at most 1.5). ``CPU ns``: the process's CPU time per
robot-step (best of the rounds), which a loaded machine inflates less than the wall time. ``far``: the
fraction of the CSR entries whose neighbour is more than ``NEAR`` robots away in memory
(:func:`vsform.engine.order.far_fraction`). rcm-plain, hilbert-plain: those orders without the
refinement by degree within blocks (:func:`vsform.engine.order.degree_blocks`), for comparison.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from dataclasses import replace

from vsform.engine import EngineOptions, Ensemble, large_formation, run_ensemble
from vsform.engine import order as memory_order

STEP = 0.01
ORDERS = ("none", "rcm", "hilbert", "rcm-plain", "hilbert-plain", "auto")
GRAPHS = ("ring", "grid", "random_geometric")


def with_steps(ens: Ensemble, n_steps: int) -> Ensemble:
    return replace(ens, duration=n_steps * STEP, output_step=n_steps * STEP, jumps=())


def set_up_seconds(ens: Ensemble, kind: str) -> float:
    """Wall time of choosing the order and renumbering the ensemble's arrays (best of 3)."""
    best = math.inf
    for _ in range(3):
        t0 = time.perf_counter()
        perm = permutation(ens, kind)
        if perm is not None:
            memory_order.layout(ens, perm)
        best = min(best, time.perf_counter() - t0)
    return best


def permutation(ens: Ensemble, kind: str):
    """The engine's order ``kind``, or with '-plain' the RCM / Hilbert order without
    :func:`vsform.engine.order.degree_blocks` (for the comparison)."""
    if kind == "rcm-plain":
        return memory_order.rcm(ens.indptr, ens.indices)
    if kind == "hilbert-plain":
        return memory_order.hilbert(memory_order.places_at_zero(ens))
    return memory_order.choose(ens, kind)


def renumbered(ens: Ensemble, kind: str) -> Ensemble:
    """The same formation numbered in ``kind``'s order from the start (places permuted too): what the
    kernels run once :func:`vsform.engine.run_ensemble` has renumbered ``ens``, without the set-up."""
    perm = permutation(ens, kind)
    if perm is None:
        return ens
    lay = memory_order.layout(ens, perm)
    forms = tuple(replace(f, places=f.places[perm]) for f in ens.formations)
    return replace(lay.ensemble, formations=forms)


def timed(ens: Ensemble, opt: EngineOptions) -> tuple[float, float]:
    c0, t0 = time.process_time(), time.perf_counter()
    run_ensemble(ens, opt)
    return time.perf_counter() - t0, time.process_time() - c0


def measure(sizes: tuple[int, ...], steps: dict[int, int], rounds: int, threads: int) -> dict:
    """Rows {N/graph/order: ...}; orders none, rcm, hilbert are the kernels' steady rate on the formation
    renumbered beforehand (:func:`renumbered`, run with order none), 'auto' the whole run_ensemble call
    with ``order="auto"`` on the user's numbering (its set-up included)."""
    out: dict = {}
    for n in sizes:
        for graph in GRAPHS:
            ens = with_steps(large_formation(n, graph, duration=1.0, output_step=1.0), steps[n])
            cases = {o: (renumbered(ens, o), "none") for o in ORDERS[:-1]}
            cases["auto"] = (ens, "auto")
            opts = {o: EngineOptions(step=STEP, order=k, threads=threads)  # type: ignore[arg-type]
                    for o, (_, k) in cases.items()}
            for o, (e, _) in cases.items():
                run_ensemble(with_steps(e, 1), opts[o])  # compile / warm up
            best = {o: (math.inf, math.inf) for o in cases}
            for r in range(rounds):
                for o in (ORDERS if r % 2 == 0 else ORDERS[::-1]):
                    w, c = timed(cases[o][0], opts[o])
                    best[o] = (min(best[o][0], w), min(best[o][1], c))
            rs = steps[n] * n
            for o in ORDERS:
                perm = permutation(ens, o)
                out[f"{n}/{graph}/{o}"] = {
                    "N": n, "graph": graph, "order": o, "robot_steps_per_s": rs / best[o][0],
                    "cpu_ns_per_robot_step": best[o][1] / rs * 1e9,
                    "set_up_s": set_up_seconds(ens, o),
                    "far": memory_order.far_fraction(ens.indptr, ens.indices, perm),
                    "auto_is": None if o != "auto" else _auto_name(ens),
                }
    for v in out.values():
        ring = out[f"{v['N']}/ring/none"]
        v["ratio_to_ring"] = v["robot_steps_per_s"] / ring["robot_steps_per_s"]
        v["cpu_time_over_ring"] = v["cpu_ns_per_robot_step"] / ring["cpu_ns_per_robot_step"]
    return out


def _auto_name(ens: Ensemble) -> str:
    perm = memory_order.choose(ens, "auto")
    return "none" if perm is None else "rcm"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--sizes", type=int, nargs="*", default=[10_000, 100_000])
    args = ap.parse_args()
    q = 0.5 if args.quick else 1.0
    steps = {n: max(4, int((2e6 if n <= 10_000 else 4e6) * q / n)) for n in args.sizes}
    load0 = os.getloadavg()[0]
    res = measure(tuple(args.sizes), steps, 2 if args.quick else 4, args.threads)
    load1 = os.getloadavg()[0]
    if args.json:
        print(json.dumps({"rows": res, "load_average": [load0, load1], "threads": args.threads,
                          "cores": os.cpu_count()}))
        return
    print(f"compiled engine, law (16) per RK4 stage, {args.threads} thread(s); robot-steps/s (whole run_ensemble)")
    head = ("N", "graph", "order", "robot-steps/s", "/ ring", "CPU ns per robot-step", "CPU time / ring", "set-up",
            "far")
    print(" | ".join(head))
    print(" | ".join("---" for _ in head))
    for v in res.values():
        order = v["order"] + (f" (= {v['auto_is']})" if v["auto_is"] else "")
        print(" | ".join([f"{v['N']:g}", v["graph"], order, f"{v['robot_steps_per_s']:.3g}",
                          f"{v['ratio_to_ring']:.2f}", f"{v['cpu_ns_per_robot_step']:.1f}",
                          f"{v['cpu_time_over_ring']:.2f}",
                          f"{v['set_up_s'] * 1e3:.1f} ms", f"{v['far']:.3f}"]))
    print(f"load average: {load0:.2f} at the start, {load1:.2f} at the end (on {os.cpu_count()} cores); "
          f"steps: {steps}")


if __name__ == "__main__":
    main()
