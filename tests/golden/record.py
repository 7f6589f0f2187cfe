"""Record the golden outputs that ``tests/test_golden.py`` holds every later version of vsform to.

The goldens were recorded with the code of commit a765a14 (the last one before the package was
split into core/, config/, sim/, studies/, views/, sweep/, cli/), to prove that the redesign changes
no result. Regenerate them ONLY when a change of results is intended, and say in the commit which
results changed and why::

    .venv/bin/python tests/golden/record.py                  # rewrites tests/golden/*.npz, manifest.json
    .venv/bin/python tests/golden/record.py --out /tmp/g2    # a second recording elsewhere ...
    .venv/bin/python tests/golden/record.py --compare tests/golden /tmp/g2   # ... bit for bit equal?

(the recording of a765a14 itself: ``git worktree add /tmp/base a765a14`` and
``PYTHONPATH=/tmp/base/src .venv/bin/python tests/golden/record.py``; PYTHONPATH wins over the
editable install).

Run after run on one machine the results are the same bit for bit (MuJoCo included; no threads). On
another platform they are not: NumPy's AVX-512 kernels of exp, log, arctan2, power, tanh... differ
by an ulp from its AVX2 and baseline ones, and a few runs amplify it (dynamic-mismatch's adaptive
solver then takes other steps). The manifest records the platform, and, per item, the tolerance
that holds elsewhere where it exceeds 1e-12 (``other_platform``), measured on this machine by
recording with NumPy's AVX-512 and then its AVX2 targets switched off (numba compiled for older
processors too, although that changed nothing; NumPy with AVX-512 but without its ICL and SPR
targets gives the same bits as this machine)::

    NPY_DISABLE_CPU_FEATURES="X86_V4 AVX512_ICL AVX512_SPR" NUMBA_CPU_NAME=haswell \
      NUMBA_CACHE_DIR=/tmp/nb-v3 .venv/bin/python tests/golden/record.py --out /tmp/g-v3
    NPY_DISABLE_CPU_FEATURES="X86_V3 X86_V4 AVX512_ICL AVX512_SPR" NUMBA_CPU_NAME=generic \
      NUMBA_CACHE_DIR=/tmp/nb-v2 .venv/bin/python tests/golden/record.py --out /tmp/g-v2
    .venv/bin/python tests/golden/record.py --derive-tolerances tests/golden /tmp/g-v3 /tmp/g-v2

Only vsform's stable public interface is used: ``vsform.load_scenario``, ``vsform.simulate``,
``vsform.check``, ``vsform.formation_index``, ``vsform.load_result`` and the ``vsform`` command
(``vsform run FILE --out DIR`` and ``vsform paper --out DIR``), reached through its console-script
entry point. Should one of them move, repoint the small functions just below; nothing else names them.

What is recorded, per scenario file (scenarios/*.yaml, examples/scenarios/*, the robustness study's
triangle.yaml and octagon.yaml):
  - ``<tag>-<name>.npz``: every time-first array of the Result of ``vsform.simulate`` (t, pose,
    velocity (the kinematic law's inputs / the dynamic law's velocity states), desired,
    desired_velocity, error, place, and force and velocity_error where the Result has them) and
    the formation index I(t), float64, exact, at the samples ``sample_index`` (all of them up to
    MAX_SAMPLES, else every k-th one and the last);
  - in ``manifest.json``: the --set overrides used (none so far: no scenario takes > 20 s), the
    number of samples, the robots' names, the law, the verdicts of ``vsform.check``, and the numeric
    leaves and the verdicts (booleans) of the summary.json that ``vsform run`` writes (wall_time_s
    left out: it is a measurement of the machine).
And for ``vsform paper --out DIR``: each case's trajectory.csv and index.csv (the six cases, and the
six of experiment-epuck/), as arrays (``paper-<case>.npz``, ``paper-epuck-<case>.npz``), and the
numbers and verdicts of findings.json, experiment-epuck/experiment.json and mismatch.json.

Formats changed since the recording (issue 12), read here so that the same numbers are compared:
summary.json gained the run's outcome (:data:`SUMMARY_ADDED`, left out of the comparison) and its check
report a few numbers (:data:`CHECK_VALUES_ADDED`, likewise) and informational conditions
(:data:`CHECK_CONDITIONS_ADDED`, left out of the verdicts and of summary.json's check report);
findings.json became an object (:func:`findings_as_recorded` reads it back as the recording's list); the
CSV files write their floats as the shortest round-trip decimal (``0.1``, not ``0.10000000000000001``),
which ``numpy.loadtxt`` reads back to the same float64 as before.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("MPLBACKEND", "Agg")

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
GOLDEN = Path(__file__).resolve().parent
BASE_COMMIT = "a765a14"
MAX_SAMPLES = 2000
RTOL = ATOL = 1e-12
SLOW_S = 20.0  # a scenario that takes longer than this is shortened (OVERRIDES)

# --set overrides of scenarios that take more than SLOW_S seconds (none does: the longest, the
# paper's 300 s dynamic cases, take 0.6 s once numba's cache is warm, 15 s on a cold cache).
OVERRIDES: dict[str, list[str]] = {}

# Keys of summary.json that are measurements of the machine, not results.
VOLATILE = {"wall_time_s", "timings_s"}  # wall-clock times (timings_s: per stage, issue 18)

# Keys that summary.json gained after the recording (issue 12: the run's outcome, its divergence bound);
# they are no results of the recorded code, so the comparison leaves them out (test_golden checks them).
SUMMARY_ADDED = ("outcome", "complete", "exit_code", "problems", "divergence", "failure", "metrics")


# Numbers that the check report (summary.json's "check") gained after the recording, in the values of its
# conditions (issue 18: the certified bounds on the smallest eigenvalues and whether the exact one was
# computed; Definition 2.2's product as its logarithm and the number of robots). The recorded values
# beside them are compared as before.
CHECK_VALUES_ADDED = ("lower_bound", "upper_bound", "exact", "log_mu", "log_mu_inside", "log_prod_at_end",
                      "n_robots")

# Informational conditions (they change no verdict) that the check report gained after the recording, by
# name (issue 12: the expected decay rate, vsform.core.conditions.DECAY_NAME). They are left out of the
# recorded verdicts (check_verdicts) and of summary.json's check report, so the list of conditions compared
# is the recording's.
CHECK_CONDITIONS_ADDED = ("expected decay rate (estimate)",)


def summary_as_recorded(summary: dict[str, Any]) -> dict[str, Any]:
    """summary.json in the layout of the recording: without the keys added after it (:data:`SUMMARY_ADDED`,
    the conditions :data:`CHECK_CONDITIONS_ADDED` and :data:`CHECK_VALUES_ADDED` in the check report's conditions)."""
    out = {k: v for k, v in summary.items() if k not in SUMMARY_ADDED}
    check = out.get("check")
    if isinstance(check, dict) and isinstance(check.get("conditions"), list):
        conditions = []
        for c in check["conditions"]:
            if isinstance(c, dict) and c.get("name") in CHECK_CONDITIONS_ADDED:
                continue
            if isinstance(c, dict) and isinstance(c.get("values"), dict):
                c = {**c, "values": {k: v for k, v in c["values"].items() if k not in CHECK_VALUES_ADDED}}
            conditions.append(c)
        out["check"] = {**check, "conditions": conditions}
    return out


def findings_as_recorded(doc: Any) -> list[dict[str, Any]]:
    """findings.json in the layout of the recording: a list of {id, claim, source, measured, holds}.

    Since issue 12 the file is an object (version 2: summary, findings with criterion, threshold,
    measured, verdict, holds; skipped); the recording's list (version 1) is read as it is. The numbers
    and verdicts compared are the same either way: ``measured`` and ``holds`` of every finding."""
    if isinstance(doc, list):
        return doc
    if not isinstance(doc, dict) or doc.get("version") != 2:
        version = doc.get("version") if isinstance(doc, dict) else None
        raise ValueError(f"findings.json: unknown layout (version {version!r})")
    return [{k: f[k] for k in ("id", "claim", "source", "measured", "holds")} for f in doc["findings"]]


# ------------------------------------------------------------------------------------------------
# vsform's public interface: the only place that names it (repoint here if it moves)
# ------------------------------------------------------------------------------------------------
def api() -> Any:
    import vsform

    return vsform


def load_scenario(path: Path, overrides: list[str]) -> Any:
    return api().load_scenario(path, list(overrides))


def simulate(scenario: Any) -> Any:
    return api().simulate(scenario)


def check(scenario: Any) -> Any:
    return api().check(scenario)


def formation_index(result: Any) -> np.ndarray:
    return np.asarray(api().formation_index(result), dtype=float)


def load_result(path: Path) -> Any:
    return api().load_result(path)


def vsform_command(args: list[str]) -> None:
    """Run the ``vsform`` command in this process (its console-script entry point), as a user would."""
    from importlib.metadata import entry_points

    (ep,) = entry_points(group="console_scripts", name="vsform")
    main = ep.load()
    saved = sys.argv
    sys.argv = ["vsform", *args]
    code: Any = 0
    try:
        main()
    except SystemExit as exc:
        code = exc.code
    finally:
        sys.argv = saved
    if code not in (0, None):
        raise RuntimeError(f"vsform {' '.join(args)}: exit status {code}")


# ------------------------------------------------------------------------------------------------
# What is recorded
# ------------------------------------------------------------------------------------------------
ARRAYS = ("t", "pose", "velocity", "desired", "desired_velocity", "error", "place", "force", "velocity_error")


def scenario_files() -> list[str]:
    """The scenario files, as paths relative to the repository root."""
    files = sorted((ROOT / "scenarios").glob("*.yaml"))
    files += sorted(p for p in (ROOT / "examples" / "scenarios").iterdir() if p.suffix in (".yaml", ".yml", ".toml"))
    files += [ROOT / "studies" / "robustness" / "triangle.yaml", ROOT / "studies" / "robustness" / "octagon.yaml"]
    return [p.relative_to(ROOT).as_posix() for p in files]


def golden_name(rel: str) -> str:
    p = Path(rel)
    tag = {"scenarios": "scenarios", "examples/scenarios": "examples", "studies/robustness": "robustness"}[
        p.parent.as_posix()]
    return f"{tag}-{p.stem}.npz"


def sample_index(n_t: int) -> np.ndarray:
    """The samples kept: all up to MAX_SAMPLES, else every k-th one (k the smallest that fits) and the last."""
    k = max(1, math.ceil(n_t / MAX_SAMPLES))
    idx = np.arange(0, n_t, k)
    if idx[-1] != n_t - 1:
        idx = np.append(idx, n_t - 1)
    return idx


def result_arrays(result: Any) -> dict[str, np.ndarray]:
    """Every time-first array of a Result and I(t), at the samples of :func:`sample_index`."""
    n_t = int(np.asarray(result.t).size)
    idx = sample_index(n_t)
    out = {"sample_index": idx}
    for name in ARRAYS:
        a = getattr(result, name, None)
        if a is not None:
            out[name] = np.asarray(a, dtype=np.float64)[idx]
    out["formation_index"] = formation_index(result)[idx]
    return out


def leaves(obj: Any, prefix: str = "") -> tuple[dict[str, Any], dict[str, bool]]:
    """(numbers, verdicts): the numeric leaves (int, float, None for a non-finite number) and the
    boolean leaves of a JSON document, by path (``a.b[2].c``); strings are left out."""
    numbers: dict[str, Any] = {}
    verdicts: dict[str, bool] = {}

    def walk(x: Any, path: str) -> None:
        if isinstance(x, dict):
            for k, v in x.items():
                if k not in VOLATILE:
                    walk(v, f"{path}.{k}" if path else str(k))
        elif isinstance(x, list | tuple):
            for i, v in enumerate(x):
                walk(v, f"{path}[{i}]")
        elif isinstance(x, bool):
            verdicts[path] = x
        elif x is None or isinstance(x, int | float):
            numbers[path] = x

    walk(obj, prefix)
    return numbers, verdicts


def check_verdicts(report: Any) -> dict[str, Any]:
    return {"ok": bool(report.ok), "conditions": [[c.name, bool(c.holds)] for c in report.conditions
                                                  if c.name not in CHECK_CONDITIONS_ADDED]}


def run_scenario(rel: str, overrides: list[str], workdir: Path) -> dict[str, Any]:
    """Everything recorded for one scenario file: arrays of vsform.simulate, check verdicts, the
    summary of ``vsform run`` and the arrays of its result.nc."""
    path = ROOT / rel
    t0 = time.perf_counter()
    sc = load_scenario(path, overrides)
    result = simulate(sc)
    seconds = time.perf_counter() - t0
    arrays = result_arrays(result)
    verdicts = check_verdicts(check(sc))
    out = workdir / "run"
    if out.exists():
        shutil.rmtree(out)
    t1 = time.perf_counter()
    vsform_command(["run", str(path), "--out", str(out), "--no-figures", *(f"--set={o}" for o in overrides)])
    cli_seconds = time.perf_counter() - t1
    summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    numbers, summary_verdicts = leaves(summary_as_recorded(summary))
    saved = result_arrays(load_result(out / "result.nc"))
    return {"arrays": arrays, "saved_arrays": saved, "n_t": int(np.asarray(result.t).size),
            "names": [str(n) for n in result.names], "law": str(result.law), "check": verdicts,
            "summary": {"numbers": numbers, "verdicts": summary_verdicts},
            "outcome": {k: summary.get(k) for k in SUMMARY_ADDED if k in summary},
            "seconds": seconds, "cli_seconds": cli_seconds}


def read_csv(path: Path) -> tuple[list[str], np.ndarray]:
    columns = path.read_text(encoding="utf-8").split("\n", 1)[0].strip().split(",")
    return columns, np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


def paper_case(directory: Path) -> dict[str, Any]:
    """A case of ``vsform paper``: trajectory.csv as (n_t, N, columns) and index.csv as (n_t, 2),
    at the samples of :func:`sample_index`."""
    cols, table = read_csv(directory / "trajectory.csv")
    n = int(table[:, cols.index("robot")].max())
    traj = table.reshape(-1, n, len(cols))
    icols, index = read_csv(directory / "index.csv")
    idx = sample_index(index.shape[0])
    return {"arrays": {"sample_index": idx, "trajectory": traj[idx], "index": index[idx]},
            "n_t": int(index.shape[0]), "n_robots": n, "trajectory_columns": cols, "index_columns": icols}


PAPER_CASES = ("kinematic-connected", "kinematic-disconnected", "dynamic-connected", "dynamic-disconnected",
               "experiment-coupled", "experiment-uncoupled")
EPUCK_CASES = ("ideal-uncoupled", "ideal-coupled", "sampled-uncoupled", "sampled-coupled", "mujoco-uncoupled",
               "mujoco-coupled")


def run_paper(out: Path) -> dict[str, Any]:
    """``vsform paper --out OUT`` and what is recorded of it."""
    t0 = time.perf_counter()
    vsform_command(["paper", "--out", str(out)])
    seconds = time.perf_counter() - t0
    cases = {f"paper-{c}": paper_case(out / c) for c in PAPER_CASES}
    cases |= {f"paper-epuck-{c}": paper_case(out / "experiment-epuck" / c) for c in EPUCK_CASES}
    docs = {}
    raw: dict[str, Any] = {}
    for key, rel in (("findings", "findings.json"), ("experiment", "experiment-epuck/experiment.json"),
                     ("mismatch", "experiment-epuck/mismatch.json")):
        doc = json.loads((out / rel).read_text(encoding="utf-8"))
        if key == "findings":
            raw[key] = doc
            doc = findings_as_recorded(doc)
        numbers, verdicts = leaves(doc)
        docs[key] = {"file": rel, "numbers": numbers, "verdicts": verdicts}
    return {"cases": cases, "documents": docs, "raw": raw, "seconds": seconds}


def numpy_simd() -> list[str]:
    """NumPy's SIMD dispatch targets in use on this machine (its exp, log, arctan2, power... differ by an
    ulp between the AVX-512 kernels and the AVX2/baseline ones)."""
    try:
        from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__
    except ImportError:  # pragma: no cover - another numpy layout
        return ["unknown"]
    return [f for f in __cpu_dispatch__ if __cpu_features__.get(f)]


def platform_fingerprint() -> dict[str, Any]:
    """What the last bits of the results depend on besides vsform: library versions, NumPy's SIMD
    targets, the C library, the processor architecture. The goldens hold to RTOL/ATOL where it is the
    recording's; elsewhere each item's measured ``other_platform`` tolerance applies (see the test)."""
    import importlib.metadata as md

    v: dict[str, Any] = {"python": platform.python_version(), "machine": platform.machine(),
                         "libc": " ".join(platform.libc_ver())}
    for pkg in ("numpy", "scipy", "numba", "llvmlite", "mujoco"):
        try:
            v[pkg] = md.version(pkg)
        except md.PackageNotFoundError:
            v[pkg] = "absent"
    v["numpy_simd"] = numpy_simd()
    return v


# ------------------------------------------------------------------------------------------------
def record(out: Path, only: list[str] | None, paper: bool) -> None:
    out.mkdir(parents=True, exist_ok=True)
    manifest_path = out / "manifest.json"
    manifest: dict[str, Any] = {
        "base_commit": BASE_COMMIT,
        "recorded_with": {"vsform_from": str(Path(api().__file__).parent)},
        "platform": platform_fingerprint(),
        "tolerance": {"rtol": RTOL, "atol": ATOL},
        "max_samples": MAX_SAMPLES,
        "scenarios": {},
        "paper": None,
    }
    if only and manifest_path.exists():  # a partial recording updates the manifest
        manifest = json.loads(manifest_path.read_text(encoding="utf-8"))
    with tempfile.TemporaryDirectory() as tmp:
        for rel in scenario_files():
            if only and rel not in only:
                continue
            overrides = OVERRIDES.get(rel, [])
            r = run_scenario(rel, overrides, Path(tmp))
            for name, a in r["arrays"].items():  # the CLI's result.nc must hold the same run
                b = r["saved_arrays"].get(name)
                if b is None or a.tobytes() != b.tobytes():
                    print(f"  NOTE {rel}: {name} of `vsform run`'s result.nc differs from vsform.simulate's")
            print(f"{r['seconds']:7.2f} s simulate  {r['cli_seconds']:6.2f} s vsform run  {rel}"
                  f"  (n_t {r['n_t']}, kept {r['arrays']['sample_index'].size})", flush=True)
            if r["seconds"] > SLOW_S and not overrides:
                print(f"  WARNING {rel} takes > {SLOW_S:g} s: give it an override in OVERRIDES")
            file = golden_name(rel)
            np.savez_compressed(out / file, **r["arrays"])
            manifest["scenarios"][rel] = {
                "file": file, "overrides": overrides, "n_t": r["n_t"], "names": r["names"], "law": r["law"],
                "arrays": sorted(r["arrays"]), "check": r["check"], "summary": r["summary"],
                "seconds_at_recording": round(r["seconds"], 3),
            }
        if paper:
            p = run_paper(Path(tmp) / "paper")
            print(f"{p['seconds']:7.2f} s vsform paper", flush=True)
            entry: dict[str, Any] = {"seconds_at_recording": round(p["seconds"], 3), "cases": {},
                                     "documents": p["documents"]}
            for key, c in p["cases"].items():
                file = f"{key}.npz"
                np.savez_compressed(out / file, **c["arrays"])
                entry["cases"][key] = {"file": file, **{k: v for k, v in c.items() if k != "arrays"}}
            manifest["paper"] = entry
    manifest["scenarios"] = dict(sorted(manifest["scenarios"].items()))
    manifest_path.write_text(json.dumps(manifest, indent=1) + "\n", encoding="utf-8")
    size = sum(p.stat().st_size for p in out.iterdir() if p.suffix in (".npz", ".json"))
    print(f"wrote {out} ({size / 1e6:.2f} MB)")


def compare(a: Path, b: Path) -> int:
    """Bit-for-bit comparison of two recordings (arrays and manifest numbers); 0 when identical."""
    ma, mb = (json.loads((d / "manifest.json").read_text(encoding="utf-8")) for d in (a, b))
    bad = 0
    files = sorted({p.name for p in a.glob("*.npz")} | {p.name for p in b.glob("*.npz")})
    for f in files:
        if not (a / f).exists() or not (b / f).exists():
            print(f"{f}: only in one recording")
            bad += 1
            continue
        with np.load(a / f) as za, np.load(b / f) as zb:
            for k in sorted(set(za.files) | set(zb.files)):
                if k not in za.files or k not in zb.files:
                    print(f"{f}:{k}: only in one recording")
                    bad += 1
                elif za[k].shape != zb[k].shape or za[k].tobytes() != zb[k].tobytes():
                    x, y = za[k], zb[k]
                    d = np.nanmax(np.abs(x - y)) if x.shape == y.shape else "shape"
                    print(f"{f}:{k}: differs (max abs {d})")
                    bad += 1
    strip = ("seconds_at_recording", "recorded_with", "platform", "other_platform")

    def clean(x: Any) -> Any:
        if isinstance(x, dict):
            return {k: clean(v) for k, v in x.items() if k not in strip}
        if isinstance(x, list):
            return [clean(v) for v in x]
        return x

    if json.dumps(clean(ma), sort_keys=True) != json.dumps(clean(mb), sort_keys=True):
        na, va = leaves(clean(ma))
        nb, vb = leaves(clean(mb))
        for k in sorted(set(na) | set(nb)):
            if repr(na.get(k)) != repr(nb.get(k)):
                print(f"manifest {k}: {na.get(k)!r} != {nb.get(k)!r}")
                bad += 1
        for k in sorted(set(va) | set(vb)):
            if va.get(k) != vb.get(k):
                print(f"manifest {k}: {va.get(k)!r} != {vb.get(k)!r}")
                bad += 1
        if not bad:
            print("manifest: differs in text (names, layout)")
            bad += 1
    print("identical, bit for bit" if not bad else f"{bad} difference(s)")
    return 1 if bad else 0


def _need(got: Any, want: Any) -> float:
    """The smallest tol with |got - want| <= tol + tol |want| everywhere (non-finite values: 0 if equal)."""
    g, w = np.asarray(got, dtype=float), np.asarray(want, dtype=float)
    finite = np.isfinite(g) & np.isfinite(w)
    if not np.array_equal(np.isfinite(g), np.isfinite(w)) or not np.array_equal(g[~finite], w[~finite],
                                                                                  equal_nan=True):
        return math.inf
    return float(np.max(np.abs(g[finite] - w[finite]) / (1 + np.abs(w[finite])))) if finite.any() else 0.0


def _needs_of_numbers(want: dict[str, Any], got: dict[str, Any]) -> tuple[float, list[str]]:
    """(tol, exempt): the tolerance the numbers need, and the integers that differ (solver counters:
    the adaptive steps change with the last bit)."""
    tol, exempt = 0.0, []
    for k, w in want.items():
        g = got.get(k)
        if isinstance(w, int) and isinstance(g, int):
            if g != w:
                exempt.append(k)
        elif (w is None) != (g is None):
            tol = math.inf
        elif w is not None:
            tol = max(tol, _need(g, w))
    return tol, exempt


def _rounded(tol: float) -> float:
    return max(RTOL, 10.0 ** math.ceil(math.log10(tol))) if tol > 0 else RTOL


def derive_tolerances(golden: Path, others: list[Path]) -> int:
    """Write into GOLDEN's manifest, for each item, the tolerance that holds against recordings made
    on other platforms (OTHERS), where it exceeds RTOL/ATOL, as ``other_platform``."""
    path = golden / "manifest.json"
    m = json.loads(path.read_text(encoding="utf-8"))
    recs = [(o, json.loads((o / "manifest.json").read_text(encoding="utf-8"))) for o in others]

    def label(o: Path, mo: dict[str, Any]) -> str:
        p = mo.get("platform") or {}
        return "numpy SIMD " + ("+".join(p.get("numpy_simd", [])) or "baseline only") if p else o.name

    def measure(items: list[tuple[str, dict[str, Any] | None, str | None]], entry: dict[str, Any]) -> None:
        """items: (what, numbers of the golden or None, npz file or None), each measured against OTHERS."""
        measured: dict[str, float] = {}
        exempt: set[str] = set()
        for o, mo in recs:
            tol = 0.0
            for kind, numbers, file in items:
                if file is not None:
                    with np.load(golden / file) as zw, np.load(o / file) as zg:
                        for k in zw.files:
                            tol = max(tol, _need(zg[k], zw[k]) if zg[k].shape == zw[k].shape else math.inf)
                if numbers is not None:
                    t, ex = _needs_of_numbers(numbers, kind_lookup(mo, kind))
                    tol = max(tol, t)
                    exempt |= set(ex)
            measured[label(o, mo)] = tol
        worst = max(measured.values(), default=0.0)
        entry.pop("other_platform", None)
        if worst > RTOL or exempt:
            tol = _rounded(worst)
            entry["other_platform"] = {
                "rtol": tol, "atol": tol, "exempt": sorted(exempt), "measured": measured,
                "why": "the same code on another platform (here NumPy without its AVX-512 kernels, whose exp, "
                       "log, arctan2, power... differ by an ulp) gives results that differ by this much; "
                       + ("the adaptive solver then takes other steps (its counters, exempt, differ); "
                          if exempt else "") + "on the recording's platform the goldens hold bit for bit",
            }

    def kind_lookup(mo: dict[str, Any], kind: str) -> dict[str, Any]:
        where, _, key = kind.partition(":")
        if where == "scenario":
            return mo["scenarios"][key]["summary"]["numbers"]
        return mo["paper"]["documents"][key]["numbers"]

    for rel, e in m["scenarios"].items():
        measure([(f"scenario:{rel}", e["summary"]["numbers"], e["file"])], e)
    if m.get("paper"):
        for c in m["paper"]["cases"].values():
            measure([("paper:", None, c["file"])], c)
        for key, d in m["paper"]["documents"].items():
            measure([(f"paper:{key}", d["numbers"], None)], d)
    path.write_text(json.dumps(m, indent=1) + "\n", encoding="utf-8")
    for rel, e in [*m["scenarios"].items(), *(m.get("paper") or {}).get("cases", {}).items(),
                   *(m.get("paper") or {}).get("documents", {}).items()]:
        if "other_platform" in e:
            op = e["other_platform"]
            print(f"{rel}: other platforms {op['rtol']:g} (measured {op['measured']}), exempt {op['exempt']}")
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=GOLDEN, help="where to write (default: tests/golden)")
    ap.add_argument("--only", nargs="*", help="scenario files (relative paths) to re-record; the rest is kept")
    ap.add_argument("--no-paper", action="store_true", help="leave `vsform paper` out")
    ap.add_argument("--compare", nargs=2, type=Path, metavar=("DIR1", "DIR2"), help="compare two recordings")
    ap.add_argument("--derive-tolerances", nargs="+", type=Path, metavar="DIR",
                    help="GOLDEN OTHER...: write into GOLDEN's manifest the tolerances that hold against "
                         "recordings made on other platforms")
    args = ap.parse_args()
    if args.compare:
        return compare(*args.compare)
    if args.derive_tolerances:
        golden, *others = args.derive_tolerances
        return derive_tolerances(golden, others)
    record(args.out, args.only, paper=not args.no_paper and not args.only)
    return 0


if __name__ == "__main__":
    sys.exit(main())
