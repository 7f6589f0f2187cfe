"""Golden outputs: every scenario file and ``vsform paper`` give, to 1e-12, what they gave at commit
a765a14 (the last commit before the package was split into core/, config/, sim/, studies/, views/,
sweep/, cli/).

Each scenario (scenarios/*.yaml, examples/scenarios/*, studies/robustness/{triangle,octagon}.yaml) is
run with ``vsform.simulate`` and with ``vsform run FILE --out DIR``; compared are the time grid and
every time-first array of the Result (poses, inputs/velocities, errors, desired motion, places,
forces), I(t), the verdicts of ``vsform.check``, the arrays of the command's result.nc, and the
numeric leaves and verdicts of its summary.json (wall_time_s excepted). ``vsform paper --out DIR``:
trajectory.csv and index.csv of every case, and the numbers and verdicts of findings.json,
experiment-epuck/experiment.json and mismatch.json. Long runs are compared at every k-th sample
(at most ~2000 samples, and the last), the samples listed in each golden file.

The formats of findings.json, summary.json and the CSV files changed after the recording (issue 12);
tests/golden/record.py reads them back to the recording's numbers (see its docstring), and this test
also checks what was added: every scenario's run is an honest success (outcome "ok", exit 0, errors
far below the divergence bound), and findings.json's summary agrees with its verdicts.

REGENERATE only when a change of results is intended, and say in the commit which results change
and why (a refactoring must never need it)::

    .venv/bin/python tests/golden/record.py             # rewrites tests/golden/*.npz and manifest.json
    .venv/bin/python tests/golden/record.py --out /tmp/g2 && \\
        .venv/bin/python tests/golden/record.py --compare tests/golden /tmp/g2   # reproducible?

How the runs are made (which public functions, the sampling) lives in tests/golden/record.py, shared
by this test and the recorder; should a public name move, repoint the small functions at its top.

Tolerance: rtol = atol = 1e-12 (on the recording's platform the runs are in fact bit for bit the same,
run after run). The last bits also depend on the platform: NumPy's AVX-512 kernels of exp, log, arctan2,
power... differ by an ulp from its AVX2/baseline ones, and a few runs amplify that (an adaptive solver
that then takes other steps). So where the platform (manifest "platform": library versions, NumPy's SIMD
targets, libc) is not the recording's, an item's measured ``other_platform`` tolerance applies where it
has one (a handful of items; see the manifest and record.py --derive-tolerances); 1e-12 everywhere else.
"""

from __future__ import annotations

import importlib.util
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

GOLDEN = Path(__file__).resolve().parent / "golden"


def _recorder() -> Any:
    spec = importlib.util.spec_from_file_location("vsform_golden_record", GOLDEN / "record.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


record = _recorder()
MANIFEST: dict[str, Any] = json.loads((GOLDEN / "manifest.json").read_text(encoding="utf-8"))
TOL = MANIFEST["tolerance"]
SAME_PLATFORM = record.platform_fingerprint() == MANIFEST.get("platform")


def _tol(entry: dict[str, Any]) -> tuple[float, float, set[str]]:
    """(rtol, atol, exempt numbers) for one golden item: 1e-12 on the recording's platform, else the
    item's measured other-platform tolerance where it has one."""
    t = entry.get("tolerance", TOL)
    if not SAME_PLATFORM and "other_platform" in entry:
        t = entry["other_platform"]
        return float(t["rtol"]), float(t["atol"]), set(t.get("exempt", ()))
    return float(t["rtol"]), float(t["atol"]), set()


def assert_arrays(got: dict[str, np.ndarray], golden_file: str, label: str, rtol: float, atol: float) -> None:
    with np.load(GOLDEN / golden_file) as want:
        assert sorted(got) == sorted(want.files), f"{label}: arrays {sorted(got)} != golden {sorted(want.files)}"
        np.testing.assert_array_equal(got["sample_index"], want["sample_index"], err_msg=f"{label}: samples")
        for name in want.files:
            g, w = got[name], want[name]
            assert g.shape == w.shape, f"{label}: {name} has shape {g.shape}, golden {w.shape}"
            np.testing.assert_allclose(g, w, rtol=rtol, atol=atol, err_msg=f"{label}: {name}")


def number_mismatches(got: dict[str, Any], want: dict[str, Any], rtol: float, atol: float,
                      exempt: frozenset[str] | set[str] = frozenset()) -> list[str]:
    """Paths whose number differs (None, nan, inf: only equal to themselves), or that are only on one side."""
    bad = [f"{k}: only in the golden" for k in want if k not in got]
    bad += [f"{k}: not in the golden" for k in got if k not in want]
    for k in (want.keys() & got.keys()) - exempt:
        g, w = got[k], want[k]
        if g is None or w is None:
            ok = g is None and w is None
        elif isinstance(w, int) and isinstance(g, int):
            ok = g == w
        else:
            g, w = float(g), float(w)
            ok = (math.isnan(g) and math.isnan(w)) or g == w or (
                math.isfinite(g) and math.isfinite(w) and abs(g - w) <= atol + rtol * abs(w))
        if not ok:
            bad.append(f"{k}: {g!r}, golden {w!r}")
    return sorted(bad)


def assert_document(got: dict[str, Any], want: dict[str, Any], label: str, rtol: float, atol: float,
                    exempt: frozenset[str] | set[str] = frozenset()) -> None:
    """Numbers (to rtol/atol) and verdicts (exactly) of a JSON document."""
    bad = number_mismatches(got["numbers"], want["numbers"], rtol, atol, exempt)
    assert not bad, f"{label}: {len(bad)} number(s) differ:\n  " + "\n  ".join(bad[:25])
    diff = {k: (got["verdicts"].get(k), want["verdicts"].get(k))
            for k in got["verdicts"].keys() | want["verdicts"].keys()
            if got["verdicts"].get(k) != want["verdicts"].get(k)}
    assert not diff, f"{label}: verdicts differ (now, golden): {dict(sorted(diff.items()))}"


@pytest.mark.parametrize("rel", sorted(MANIFEST["scenarios"]))
def test_scenario_matches_golden(rel: str, tmp_path: Path) -> None:
    entry = MANIFEST["scenarios"][rel]
    rtol, atol, exempt = _tol(entry)
    got = record.run_scenario(rel, entry["overrides"], tmp_path)
    assert got["n_t"] == entry["n_t"], f"{rel}: {got['n_t']} output samples, golden {entry['n_t']}"
    assert got["names"] == entry["names"]
    assert got["law"] == entry["law"]
    assert_arrays(got["arrays"], entry["file"], f"{rel} (vsform.simulate)", rtol, atol)
    assert_arrays(got["saved_arrays"], entry["file"], f"{rel} (vsform run: result.nc)", rtol, atol)
    assert got["check"] == entry["check"], f"{rel}: vsform.check verdicts differ"
    assert_document(got["summary"], entry["summary"], f"{rel} (vsform run: summary.json)", rtol, atol, exempt)
    # added after the recording (issue 12): every shipped scenario is an honest success
    outcome = got["outcome"]
    assert (outcome["outcome"], outcome["complete"], outcome["exit_code"]) == ("ok", True, 0), (rel, outcome)
    d = outcome["divergence"]
    assert d["max_position_error_m"] < 0.25 * d["scale_m"] < d["bound_m"], (rel, d)


@pytest.mark.skipif(MANIFEST.get("paper") is None, reason="no golden of `vsform paper` recorded")
def test_paper_matches_golden(tmp_path: Path) -> None:
    entry = MANIFEST["paper"]
    got = record.run_paper(tmp_path / "paper")
    assert sorted(got["cases"]) == sorted(entry["cases"])
    for key, case in entry["cases"].items():
        g = got["cases"][key]
        for field in ("n_t", "n_robots", "trajectory_columns", "index_columns"):
            assert g[field] == case[field], f"{key}: {field} {g[field]!r}, golden {case[field]!r}"
        rtol, atol, _ = _tol(case)
        assert_arrays(g["arrays"], case["file"], f"vsform paper: {key}", rtol, atol)
    assert sorted(got["documents"]) == sorted(entry["documents"])
    for key, doc in entry["documents"].items():
        rtol, atol, exempt = _tol(doc)
        assert_document(got["documents"][key], doc, f"vsform paper: {doc['file']}", rtol, atol, exempt)
    # findings.json's layout since issue 12: its summary agrees with the verdicts compared above
    found = got["raw"]["findings"]
    assert found["version"] == 2
    holds = [f["holds"] for f in found["findings"]]
    assert found["summary"]["held"] == sum(holds) and found["summary"]["measured"] == len(holds)
    assert all(f["verdict"] == ("holds" if f["holds"] else "does not hold") and f["criterion"]
               for f in found["findings"])
