"""Speed and scale of vsform, all measured in one run: robot-steps per second and peak memory.

    python benchmarks/bench_speed.py            # one table
    python benchmarks/bench_speed.py --json     # one JSON object (keys of issue 6; issue 15 adds
                                                # threads_robot_steps_per_s {threads: {N: rate}},
                                                # ensemble_threads_robot_steps_per_s {threads: rate},
                                                # ensemble_layout_robot_steps_per_s and
                                                # ensemble_layout_cpu_ns_per_robot_step
                                                # {members|robots: {stage|hold: value}},
                                                # compiled_csr_robot_steps_per_s {"N graph": rate},
                                                # compiled_dynamic_robot_steps_per_s {N: rate})
    python benchmarks/bench_speed.py --quick    # shorter measurements, no 1e-12 reference solutions
    python benchmarks/bench_speed.py --json-out FILE   # the table, and the same run's JSON object in FILE

Workload: the kinematic formation law (16) with coupling (the matrices (18)-(20) on the graph), the
model (10), classical RK4 with the law evaluated at every stage (and, one column, held over the step),
float64. Columns:

* textbook -- a per-robot Python loop of exactly that arithmetic (desired motion (12)-(13) from the
  virtual centre, errors (14), neighbour sums, law, model; ``math`` functions), the baseline of ratios;
  only its step loop is timed (its one-off set-up is not, as the engines' compilation is not);
* numpy -- the engine's numpy path (:mod:`vsform.engine.numpy_path`);
* compiled -- the engine's numba path (:mod:`vsform.engine.kernels`), one thread, compilation excluded;
  ensembles of small formations run with the inner loop across members by default
  (:mod:`vsform.engine.member_blocks`); two more rows measure both layouts against each other in
  alternating rounds (``EngineOptions(inner_loop="members" | "robots")``); rings and grids run their
  stencil rows without gathers (:mod:`vsform.engine.stencil`), and rows marked "CSR loop" run the same
  formation with ``EngineOptions(coupling_rows="csr")`` for comparison;
* threads -- the compiled engine on 1..all of numba's threads (``EngineOptions(threads=...)``) at
  N = 10^4, 10^5, 10^6 (ring) and for the ensemble, alternating rounds, wall time and CPU time;
* peak memory -- the rise of the process's peak resident memory (VmHWM, reset once the compiled code
  is loaded) over its resident size before the formation is built, for building it and one compiled
  run of 20 steps with decimated output, measured in a fresh subprocess per N (Linux).

N = 3 is the paper's triangle (path graph); N = 100, 10^4, 10^5 are ring graphs of
:func:`vsform.engine.large_formation`; grid and random-geometric graphs are extra rows. Ensembles: B
scenarios of 3 robots (the paper's triangle with seeded gains and initial poses), one array.

Paper cases: the four Section-4 cases through :func:`vsform.sim.integrate.simulate` (adaptive, default LSODA
rtol = atol = 1e-9), wall time of the four in a row -- once in a fresh subprocess (cold: loading the
compiled code included) and again in the same process (warm) -- and their largest position deviation
from a DOP853 rtol = atol = 1e-12 solution and from the rtol = atol = 1e-10 one of the core issue.

Timings on a shared machine are noisy: each figure is the best of a few repetitions.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import replace

# numpy's BLAS on one thread (the numpy engine is measured on one core); numba's pool keeps every core,
# the compiled engine's threads are chosen per run (EngineOptions(threads=...)).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import numpy as np

from vsform import paper
from vsform.engine import HAVE_NUMBA, EngineOptions, Ensemble, large_formation, run_ensemble
from vsform.engine._jit import max_threads
from vsform.engine.fixed import initial_phase, place_signals, vc_signals
from vsform.sim.integrate import SolverOptions
from vsform.sim.run import simulate

SIZES = (3, 100, 10_000, 100_000)
STEP = 0.01


def formation(n: int, topology: str = "ring", law: str = "kinematic") -> Ensemble:
    """The benchmark formation of N robots (N = 3: the paper's triangle)."""
    if n == 3:
        sc = paper.section4(law, "connected")
        return Ensemble.from_scenarios([sc.model_copy(update={"perturbations": []})])
    return large_formation(n, topology, law=law, duration=1.0, output_step=1.0)


def with_duration(ens: Ensemble, n_steps: int) -> Ensemble:
    return replace(ens, duration=n_steps * STEP, output_step=n_steps * STEP, jumps=())


def best_rate(fn, robot_steps: int, repeat: int = 3) -> float:
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return robot_steps / best


# ---------------------------------------------------------------------------------------------------
# The textbook loop: one robot at a time, plain Python floats.


def textbook_rk4(ens: Ensemble, n_steps: int) -> Callable[[], list[list[float]]]:
    """RK4 of law (16) + model (10) robot by robot, as a textbook would write it.

    Returns the step loop, ready to run: the one-off set-up (virtual-centre signals, neighbour rows,
    lists of floats) is done here, so that timing the returned function times the steps alone (at
    N = 10^5 the set-up takes longer than a step)."""
    n = ens.n_robots
    sig = vc_signals(ens, (np.arange(2 * n_steps + 1) * (0.5 * STEP)))[0].tolist()
    place = place_signals(ens, np.zeros(1))[0][0, 0]
    px, py = place[0].tolist(), place[1].tolist()
    indptr, indices, C = ens.indptr.tolist(), ens.indices.tolist(), ens.coupling[0].tolist()
    rows = [[(indices[k], C[0][k], C[1][k], C[2][k]) for k in range(indptr[i], indptr[i + 1])] for i in range(n)]
    state = ens.initial_state[0].tolist()
    phi_ref = initial_phase(ens)[0].tolist()
    two_pi = 2.0 * math.pi

    def derivative(sg: list[float], z: list[list[float]], phi_out: list[float]) -> list[list[float]]:
        x_vc, y_vc, dx_vc, dy_vc, ddx_vc, ddy_vc = sg[0], sg[1], sg[2], sg[3], sg[4], sg[5]
        th_vc, w, dw, c, s, ux, uy = sg[8], sg[9], sg[10], sg[12], sg[13], sg[14], sg[15]
        err = []
        des = []
        for i in range(n):
            q1x, q1y = -w * py[i], w * px[i]
            q2x, q2y = -dw * py[i] - w * q1y, dw * px[i] + w * q1x
            x_d = x_vc + c * px[i] - s * py[i]
            y_d = y_vc + s * px[i] + c * py[i]
            dx = dx_vc + c * q1x - s * q1y
            dy = dy_vc + s * q1x + c * q1y
            ddx = ddx_vc + c * q2x - s * q2y
            ddy = ddy_vc + s * q2x + c * q2y
            speed2 = dx * dx + dy * dy
            v_d = math.sqrt(speed2)
            w_d = (ddy * dx - ddx * dy) / speed2
            phi = math.atan2(uy + q1y, ux + q1x)
            phi += two_pi * math.floor((phi_ref[i] - phi) / two_pi + 0.5)
            phi_out[i] = phi
            xi, yi, thi = z[i]
            ci, si = math.cos(thi), math.sin(thi)
            ex, ey = x_d - xi, y_d - yi
            err.append((ci * ex + si * ey, -si * ex + ci * ey, th_vc + phi - thi))
            des.append((v_d, w_d, ci, si))
        out = []
        for i in range(n):
            sx = sy = st = 0.0
            for j, cx, cy, ct in rows[i]:
                sx += cx * err[j][0]
                sy += cy * err[j][1]
                st += ct * err[j][2]
            v_d, w_d, ci, si = des[i]
            v = v_d + sx - w_d * sy
            out.append([v * ci, v * si, w_d + st])
        return out

    state0, phi0 = state, phi_ref

    def steps() -> list[list[float]]:
        nonlocal phi_ref
        state, phi_ref = state0, list(phi0)  # every call runs the same n_steps from the initial state
        phi_new = [0.0] * n
        for step in range(n_steps):
            k1 = derivative(sig[2 * step], state, phi_new)
            z2 = [[state[i][q] + 0.5 * STEP * k1[i][q] for q in range(3)] for i in range(n)]
            k2 = derivative(sig[2 * step + 1], z2, phi_new)
            z3 = [[state[i][q] + 0.5 * STEP * k2[i][q] for q in range(3)] for i in range(n)]
            k3 = derivative(sig[2 * step + 1], z3, phi_new)
            z4 = [[state[i][q] + STEP * k3[i][q] for q in range(3)] for i in range(n)]
            k4 = derivative(sig[2 * step + 2], z4, phi_new)
            phi_ref = list(phi_new)
            state = [[state[i][q] + STEP / 6.0 * (k1[i][q] + 2.0 * k2[i][q] + 2.0 * k3[i][q] + k4[i][q])
                      for q in range(3)] for i in range(n)]
        return state

    return steps


# ---------------------------------------------------------------------------------------------------


def engine_rate(ens: Ensemble, n_steps: int, backend: str, mode: str = "stage", repeat: int = 3,
                threads: int = 1, inner_loop: str = "auto", coupling_rows: str = "auto") -> float:
    e = with_duration(ens, n_steps)
    opt = EngineOptions(step=STEP, backend=backend, law_evaluation=mode, threads=threads,  # type: ignore[arg-type]
                        inner_loop=inner_loop, coupling_rows=coupling_rows)  # type: ignore[arg-type]
    run_ensemble(with_duration(ens, 1), opt)  # compile / warm up
    return best_rate(lambda: run_ensemble(e, opt), n_steps * e.n_robots * e.n_members, repeat)


def thread_scaling(quick: bool) -> tuple[dict, dict, dict]:
    """Robot-steps/s of the compiled engine (law per stage) on 1..all threads, in alternating rounds
    (1, 2, .., T, then T, .., 1: a change of the machine's load between rounds hits every count alike);
    the best of the rounds for each. Also the process CPU time per robot-step (all threads), which a
    loaded machine inflates less than the wall time. Returns ({threads: {N: rate}}, ensembles
    {threads: rate}, {threads: {N: cpu ns per robot-step}})."""
    import resource

    def cpu() -> float:
        r = resource.getrusage(resource.RUSAGE_SELF)
        return r.ru_utime + r.ru_stime

    most = max_threads()
    # About 6e6 robot-steps per run, quick or not (0.2-0.8 s on one thread): a shorter run measures the
    # start of the threads and the set-up more than their work (3e6 gave 1.76x at 10^5 where 6e6 gave 1.93x).
    q = 1.0
    cases = {str(n): (large_formation(n, "ring", duration=1.0, output_step=1.0), max(2, int(s * q)))
             for n, s in ((10_000, 600), (100_000, 60), (1_000_000, 6))}
    cases["ensemble"] = (ensemble_of_triangles(10_000), int(200 * q))
    wall: dict = {t: {} for t in range(1, most + 1)}
    cpu_ns: dict = {t: {} for t in range(1, most + 1)}
    rounds = 4
    for key, (ens, n_steps) in cases.items():
        e = with_duration(ens, n_steps)
        for t in range(1, most + 1):
            run_ensemble(with_duration(ens, 1), EngineOptions(step=STEP, threads=t))  # compile / warm up
        best = {t: (math.inf, math.inf) for t in range(1, most + 1)}
        for r in range(rounds):
            for t in (range(1, most + 1) if r % 2 == 0 else range(most, 0, -1)):
                c0, w0 = cpu(), time.perf_counter()
                run_ensemble(e, EngineOptions(step=STEP, threads=t))
                w, c = time.perf_counter() - w0, cpu() - c0
                best[t] = (min(best[t][0], w), min(best[t][1], c))
        rs = n_steps * e.n_robots * e.n_members
        for t in best:
            wall[t][key] = rs / best[t][0]
            cpu_ns[t][key] = best[t][1] / rs * 1e9
    per_n = {str(t): {k: v for k, v in d.items() if k != "ensemble"} for t, d in wall.items()}
    ens = {str(t): d["ensemble"] for t, d in wall.items()}
    return per_n, ens, {str(t): d for t, d in cpu_ns.items()}


def ensemble_layouts(ens: Ensemble, n_steps: int, rounds: int = 3) -> dict:
    """The ensemble in both inner-loop layouts of the compiled engine, one thread, law per stage and held:
    ``inner_loop="members"`` (blocks of members, :mod:`vsform.engine.member_blocks`) against ``"robots"``
    (one member at a time, :mod:`vsform.engine.kernels`), in alternating rounds (A B, B A, A B ...), the best
    of each; wall-time rates and process CPU ns per robot-step. {layout: {mode: rate}}, {layout: {mode: ns}}."""
    e = with_duration(ens, n_steps)
    rs = n_steps * e.n_robots * e.n_members
    best: dict = {}
    layouts = ("members", "robots")
    for mode in ("stage", "hold"):
        for lay in layouts:
            run_ensemble(with_duration(ens, 1), EngineOptions(step=STEP, threads=1, law_evaluation=mode,  # type: ignore[arg-type]
                                                              inner_loop=lay))  # type: ignore[arg-type]
        for r in range(rounds):
            for lay in (layouts if r % 2 == 0 else layouts[::-1]):
                opt = EngineOptions(step=STEP, threads=1, law_evaluation=mode, inner_loop=lay)  # type: ignore[arg-type]
                c0, w0 = time.process_time(), time.perf_counter()
                run_ensemble(e, opt)
                w, c = time.perf_counter() - w0, time.process_time() - c0
                old = best.get((lay, mode), (math.inf, math.inf))
                best[(lay, mode)] = (min(old[0], w), min(old[1], c))
    rates = {lay: {m: rs / best[(lay, m)][0] for m in ("stage", "hold")} for lay in layouts}
    cpu_ns = {lay: {m: best[(lay, m)][1] / rs * 1e9 for m in ("stage", "hold")} for lay in layouts}
    return {"rates": rates, "cpu_ns": cpu_ns}


def ensemble_of_triangles(b: int, seed: int = 7) -> Ensemble:
    """B copies of the paper's triangle with seeded gains (x0.5..2) and initial poses (+-2 m, +-0.5 rad)."""
    one = formation(3)
    rng = np.random.default_rng(seed)
    gains = rng.uniform(0.5, 2.0, size=(b, 3, 1))
    z0 = np.repeat(one.initial_state, b, axis=0)
    z0[..., :2] += rng.uniform(-2, 2, size=(b, 3, 2))
    z0[..., 2] += rng.uniform(-0.5, 0.5, size=(b, 3))
    return replace(one, form_of=np.zeros(b, dtype=np.int64), coupling=one.coupling * gains,
                   dynamic_gains=np.repeat(one.dynamic_gains, b, axis=0), mass=np.repeat(one.mass, b, axis=0),
                   inertia=np.repeat(one.inertia, b, axis=0), initial_state=z0, systems=None)


def bytes_per_robot_step(entries_per_row: float = 3.0, k_state: int = 3) -> float:
    """Memory traffic of the compiled engine, law per stage, per robot-step [bytes]: what its two passes per
    RK4 stage read and write per robot (float64 unless noted), counted once per pass (a neighbour's errors
    are read from cache after its own robot's), a model for the big-formation path:

    * law pass: indptr (8), indices (4 per entry), C^x, C^y, C^theta (24 per entry), the errors (8 K_e = 24),
      v_d and omega_d (16), sin/cos theta (16), the state at the step's start (8 K), the stage's state and
      the RK4 sum (8 K each, read at 3 stages of 4), both written (16 K);
    * errors pass: the stage's state (8 K), the place (16), phi at the step's start (8), the cached desired
      motion x_d, y_d, phi (24, written or read), the errors (24), sin/cos (16) and phi (8) written, v_d and
      omega_d (16) written at the 2 of 4 stages that compute the desired motion.
    """
    d, k = entries_per_row, k_state
    law = 8 + 4 * d + 24 * d + 24 + 16 + 16 + 8 * k + 0.75 * 16 * k + 16 * k
    errors = 8 * k + 16 + 8 + 24 + 24 + 16 + 8 + 0.5 * 16
    return 4 * (law + errors)


def copy_bandwidth(n_bytes: int = 2**28) -> float:
    """This machine's memory bandwidth, one thread [bytes/s]: the best of three copies of an array far beyond
    the caches (read + write counted)."""
    a = np.ones(n_bytes // 8)
    b = np.empty_like(a)
    best = math.inf
    for _ in range(3):
        t0 = time.perf_counter()
        np.copyto(b, a)
        best = min(best, time.perf_counter() - t0)
    return 2 * a.nbytes / best


#: Assumed memory bandwidths of the model of more cores (stated, not measured here): a 16-core workstation
#: (4-8 DDR5 channels) and a 64-core server (8-12 channels) [bytes/s].
MODEL_BANDWIDTH = {16: 100e9, 64: 300e9}


def core_model(one_core: float, ensemble_one_core: float, bytes_step: float) -> dict:
    """The model of 16 and 64 cores (a model, not a measurement): the compiled engine scales with cores
    while each core's part fits its caches (compute-bound: cores x the one-core rate) and is bound by
    memory bandwidth / bytes per robot-step beyond them; the ensemble of small formations (blocks of
    members, each in a core's cache) is compute-bound: cores x its one-core rate."""
    out = {}
    for cores, bw in MODEL_BANDWIDTH.items():
        out[str(cores)] = {"compute_bound": cores * one_core, "bandwidth_bytes_per_s": bw,
                           "memory_bound": bw / bytes_step, "ensemble_compute_bound": cores * ensemble_one_core}
    return out


def memory_worker(n: int) -> None:
    """Subprocess: peak RSS rise for building an N-robot formation and one compiled run (the compiled code
    is loaded first, by a run of the paper's triangle, so that its size does not count)."""
    opt = EngineOptions(step=STEP, backend="numba" if HAVE_NUMBA else "numpy")
    run_ensemble(with_duration(formation(3), 2), opt)
    base = _status_bytes("VmRSS")
    _reset_peak()
    ens = with_duration(formation(n), 20)
    run_ensemble(ens, opt)
    print(json.dumps({"peak": _status_bytes("VmHWM") - base, "ensemble_bytes": ens.nbytes()}))


def _status_bytes(field: str) -> int:
    """A memory figure of /proc/self/status [bytes] (VmRSS: now; VmHWM: peak since the last reset)."""
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(field + ":"):
                return int(line.split()[1]) * 1024
    raise RuntimeError(f"no {field} in /proc/self/status")


def _reset_peak() -> None:
    """Reset the peak resident size (VmHWM) to the current one (Linux: write 5 to clear_refs)."""
    with open("/proc/self/clear_refs", "w") as f:
        f.write("5")


def peak_memory(n: int) -> int:
    out = subprocess.run([sys.executable, __file__, "--memory-worker", str(n)], capture_output=True, text=True,
                         check=True)
    return int(json.loads(out.stdout.strip().splitlines()[-1])["peak"])


CASES = [("kinematic", "connected"), ("kinematic", "disconnected"), ("dynamic", "connected"),
         ("dynamic", "disconnected")]


def paper_worker() -> None:
    """Subprocess: wall time of the four Section-4 cases, cold (first in the process) then warm."""
    out = {}
    for label in ("cold", "warm"):
        scenarios = [paper.section4(law, g) for law, g in CASES]  # type: ignore[arg-type]
        t0 = time.perf_counter()
        for sc in scenarios:
            simulate(sc)
        out[label] = time.perf_counter() - t0
    print(json.dumps(out))


def paper_cases(quick: bool) -> dict:
    out = subprocess.run([sys.executable, __file__, "--paper-worker"], capture_output=True, text=True, check=True)
    times = json.loads(out.stdout.strip().splitlines()[-1])
    dev12 = dev10 = 0.0
    for law, g in CASES:
        sc = paper.section4(law, g)  # type: ignore[arg-type]
        res = simulate(sc)
        ref10 = simulate(sc, options=SolverOptions("DOP853", 1e-10, 1e-10))
        dev10 = max(dev10, float(np.abs(res.pose[..., :2] - ref10.pose[..., :2]).max()))
        if not quick:
            ref12 = simulate(sc, options=SolverOptions("DOP853", 1e-12, 1e-12))
            dev12 = max(dev12, float(np.abs(res.pose[..., :2] - ref12.pose[..., :2]).max()))
    return {**times, "deviation_1e10": dev10, "deviation_1e12": dev12 if not quick else None}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    ap.add_argument("--quick", action="store_true", help="shorter measurements")
    ap.add_argument("--json-out", help="also write the JSON object to this file (with the table: one run, both)")
    ap.add_argument("--memory-worker", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--paper-worker", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.memory_worker:
        return memory_worker(args.memory_worker)
    if args.paper_worker:
        return paper_worker()
    q = 0.25 if args.quick else 1.0
    load_start = os.getloadavg()[0]
    steps = {  # (textbook, numpy, compiled) steps per measurement
        3: (int(4000 * q), int(600 * q), int(200_000 * q)),
        100: (int(120 * q), int(400 * q), int(20_000 * q)),
        # the compiled engine at least 3e6 robot-steps per run, quick or not: its set-up (the memory
        # order, the stencil rows) and a short run's start would otherwise weigh in its rate
        10_000: (2, max(2, int(20 * q)), max(300, int(400 * q))),
        100_000: (1, max(2, int(6 * q)), max(30, int(40 * q))),
    }
    compiled_backend = "numba" if HAVE_NUMBA else None
    rows = []
    result: dict = {"textbook_robot_steps_per_s": {}, "numpy_robot_steps_per_s": {},
                    "compiled_robot_steps_per_s": {}, "ensemble_robot_steps_per_s": None,
                    "peak_memory_bytes": {}, "paper_cases_seconds": None}
    for n in SIZES:
        ens = formation(n)
        s_text, s_np, s_c = steps[n]
        text = best_rate(textbook_rk4(ens, s_text), s_text * n, repeat=1 if n >= 10_000 else 2)  # steps only
        nump = engine_rate(ens, s_np, "numpy", repeat=2)
        comp = engine_rate(ens, s_c, compiled_backend) if compiled_backend else float("nan")
        hold = engine_rate(ens, s_c, compiled_backend, "hold") if compiled_backend else float("nan")
        mem = peak_memory(n)
        key = str(n)
        result["textbook_robot_steps_per_s"][key] = text
        result["numpy_robot_steps_per_s"][key] = nump
        result["compiled_robot_steps_per_s"][key] = comp
        result["peak_memory_bytes"][key] = mem
        rows.append((f"{n}", "path (paper)" if n == 3 else "ring", text, nump, comp, hold, mem))
    if compiled_backend:
        result["compiled_csr_robot_steps_per_s"] = {}
        for n in (10_000, 100_000):
            for topo in ("ring", "grid", "random_geometric"):
                ens = formation(n, topo)
                s_c = steps[n][2]
                if topo != "random_geometric":  # the same formation through the CSR loop alone
                    csr = engine_rate(ens, s_c, compiled_backend, coupling_rows="csr")
                    rows.append((f"{n}", f"{topo}, CSR loop (coupling_rows='csr')", None, None, csr,
                                 engine_rate(ens, s_c, compiled_backend, "hold", coupling_rows="csr"), None))
                    result["compiled_csr_robot_steps_per_s"][f"{n} {topo}"] = csr
                if topo != "ring":
                    rows.append((f"{n}", topo, None, None, engine_rate(ens, s_c, compiled_backend),
                                 engine_rate(ens, s_c, compiled_backend, "hold"), None))
    if compiled_backend:  # the dynamic law (36) with the model (29), N = 10^4 ring
        ens = formation(10_000, law="dynamic")
        s_c = steps[10_000][2] // 2
        dyn = engine_rate(ens, s_c, compiled_backend)
        dyn_hold = engine_rate(ens, s_c, compiled_backend, "hold")
        rows.append(("10000", "ring, dynamic law (36)", None, None, dyn, dyn_hold, None))
        rows.append(("10000", "ring, dynamic law (36), CSR loop", None, None,
                     engine_rate(ens, s_c, compiled_backend, coupling_rows="csr"),
                     engine_rate(ens, s_c, compiled_backend, "hold", coupling_rows="csr"), None))
        result["compiled_dynamic_robot_steps_per_s"] = {"10000": dyn}
    b = 10_000
    ens_b = ensemble_of_triangles(b)
    n_b = max(20, int(300 * q))
    ens_np = engine_rate(ens_b, max(5, n_b // 10), "numpy", repeat=2)
    ens_c = engine_rate(ens_b, n_b, compiled_backend) if compiled_backend else float("nan")
    ens_h = engine_rate(ens_b, n_b, compiled_backend, "hold") if compiled_backend else float("nan")
    result["ensemble_robot_steps_per_s"] = ens_c if compiled_backend else ens_np
    rows.append((f"{b} x 3", "ensemble (default: blocks of members)", None, ens_np, ens_c, ens_h, None))
    if compiled_backend:
        lay = ensemble_layouts(ens_b, n_b)
        result["ensemble_layout_robot_steps_per_s"] = lay["rates"]
        result["ensemble_layout_cpu_ns_per_robot_step"] = lay["cpu_ns"]
        for name, label in (("members", "ensemble, inner loop across members"),
                            ("robots", "ensemble, one member at a time (inner_loop='robots')")):
            rows.append((f"{b} x 3", label, None, None, lay["rates"][name]["stage"], lay["rates"][name]["hold"], None))
    if compiled_backend:
        thr, thr_ens, thr_cpu = thread_scaling(args.quick)
        result["threads_robot_steps_per_s"] = thr
        result["ensemble_threads_robot_steps_per_s"] = thr_ens
        result["threads_cpu_ns_per_robot_step"] = thr_cpu
    result["rows"] = [{"n": n, "graph": g, "textbook": t, "numpy": npy, "compiled": c, "compiled_hold": hd,
                       "peak_memory_bytes": m} for n, g, t, npy, c, hd, m in rows]
    bw = copy_bandwidth()
    bytes_step = bytes_per_robot_step()
    result["memory_copy_bandwidth_bytes_per_s"] = bw
    result["model_bytes_per_robot_step"] = bytes_step
    if compiled_backend:
        result["core_model_robot_steps_per_s"] = core_model(result["compiled_robot_steps_per_s"]["10000"],
                                                            result["ensemble_robot_steps_per_s"], bytes_step)
    pc = paper_cases(args.quick)
    result["load_average_start"] = load_start
    result["load_average"] = os.getloadavg()[0]
    result["paper_cases_seconds"] = pc["cold"]
    if args.json_out:
        with open(args.json_out, "w") as f:
            json.dump(result, f, indent=1)
    if args.json:
        print(json.dumps(result))
        return
    base = {r[0]: r[2] for r in rows if r[2]}

    def fmt(x: float | None) -> str:
        return "-" if x is None or x != x else f"{x:.3g}"

    head = ("N", "graph", "textbook", "numpy", "compiled", "compiled hold", "numpy/text", "compiled/text",
            "peak memory")
    print("robot-steps per second, law (16) with coupling, RK4 (law per stage unless 'hold'), float64, one thread")
    print(" | ".join(head))
    print(" | ".join("---" for _ in head))
    for n, g, t, npy, c, h, m in rows:
        ref = base.get(n)
        r_np = npy / ref if ref and npy else None
        r_c = c / ref if ref and c else None
        print(" | ".join([n, g, fmt(t), fmt(npy), fmt(c), fmt(h), fmt(r_np), fmt(r_c),
                          "-" if m is None else f"{m / 2**20:.1f} MiB"]))
    if compiled_backend:
        cns = result["ensemble_layout_cpu_ns_per_robot_step"]
        print("\nensemble of 10^4 triangles, one thread, CPU ns per robot-step (alternating rounds): "
              + "; ".join(f"{k}: {v['stage']:.1f} per stage, {v['hold']:.1f} held" for k, v in cns.items()))
        print("\ncompiled engine on threads (law per stage, ring; ensemble: 10^4 x 3), robot-steps/s, "
              "efficiency = rate / (threads x rate on 1), CPU ns per robot-step (all threads)")
        keys = [*thr["1"], "ensemble"]
        print(" | ".join(["threads", *keys, *(f"eff {k}" for k in keys), *(f"cpu ns {k}" for k in keys)]))
        for t in thr:
            rates = [*(thr[t][k] for k in keys[:-1]), thr_ens[t]]
            base1 = [*(thr["1"][k] for k in keys[:-1]), thr_ens["1"]]
            eff = [r / (int(t) * b) for r, b in zip(rates, base1, strict=True)]
            print(" | ".join([t, *(fmt(r) for r in rates), *(f"{e:.2f}" for e in eff),
                              *(f"{thr_cpu[t][k]:.1f}" for k in keys)]))
    dev12 = "-" if pc["deviation_1e12"] is None else f"{pc['deviation_1e12']:.2g} m"
    print(f"\npaper's four Section-4 cases, simulate() (LSODA rtol=atol=1e-9, compiled closed loop): "
          f"{pc['cold']:.2f} s cold (fresh process), {pc['warm']:.2f} s warm; largest position deviation "
          f"from DOP853 rtol=atol=1e-12: {dev12}, from DOP853 rtol=atol=1e-10: {pc['deviation_1e10']:.2g} m")
    print(f"memory bandwidth (one thread, copy): {bw / 1e9:.1f} GB/s; model traffic {bytes_step:.0f} bytes per "
          f"robot-step (ring, law per stage): <= {bw / bytes_step:.3g} robot-steps/s per thread from memory")
    if compiled_backend:
        for cores, m in result["core_model_robot_steps_per_s"].items():
            print(f"model of {cores} cores: compute-bound {m['compute_bound']:.3g}, memory-bound at "
                  f"{m['bandwidth_bytes_per_s'] / 1e9:.0f} GB/s {m['memory_bound']:.3g}, ensembles "
                  f"{m['ensemble_compute_bound']:.3g} robot-steps/s (a model)")
    print(f"load average while measuring: {load_start:.2f} at the start, {os.getloadavg()[0]:.2f} at the end "
          f"(on {os.cpu_count()} cores)")


if __name__ == "__main__":
    main()
