"""The paper's study end to end: files written by run_paper and the findings of equations.md."""

import json

import numpy as np
import pytest

from vsform import paper
from vsform.result import formation_index

KNOWN_DISCREPANCIES = {"F15a", "F15b", "F15c"}
"""Findings our ideal-robot analogue of Section 5 does not reproduce (reported, not tuned away; README,
'Findings'): apart from the perturbation peak the coupled index is *not* smaller pointwise (the uncoupled
one is above it on 28 % of the samples before the perturbation and on none after the peak window), and
after the perturbation the coupled index has a second bump near t = 43 s, so it takes longer to fall
below 5 % of its peak and its fitted decay rate is lower."""

ALL_FINDINGS = ({f"F{k}" for k in range(1, 9)} | {f"F{k}{x}" for k in (9, 10) for x in "abcd"}
                | {f"F{k}" for k in range(11, 15)} | {"F15a", "F15b", "F15c"})


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    run = paper.run_paper(out)
    return out, run.results, run.findings, run.experiment


@pytest.mark.slow
def test_files_written(paper_run):
    out, results, _, experiment = paper_run
    for case in paper.CASES:
        lines = (out / case / "trajectory.csv").read_text().splitlines()
        assert lines[0] == "t,robot,x,y,theta,v,omega,xe,ye,thetae"
        data = np.loadtxt(out / case / "trajectory.csv", delimiter=",", skiprows=1)
        n = results[case].n_robots
        t = data[::n, 0]
        np.testing.assert_allclose(t, 0.1 * np.arange(t.size), atol=1e-9)
        assert set(data[:, 1].astype(int)) == set(range(1, n + 1))
        idx = np.loadtxt(out / case / "index.csv", delimiter=",", skiprows=1)
        np.testing.assert_allclose(idx[:, 1], formation_index(results[case]))
    for name in paper.FIGURES:
        assert (out / name).stat().st_size > 10_000
    stored = json.loads((out / "findings.json").read_text())
    assert {f["id"] for f in stored["findings"]} == {f.id for f in paper_run[2]}
    assert (out / "experiment-epuck" / "experiment.md").exists()
    assert {"ideal-coupled", "sampled-coupled"} <= set(experiment.rows)


@pytest.mark.slow
def test_findings_of_the_paper(paper_run):
    _, _, found, _ = paper_run
    by_id = {f.id: f for f in found}
    for fid, f in by_id.items():
        if fid in KNOWN_DISCREPANCIES:
            continue
        assert f.holds, f"{fid} {f.claim}: {f.summary()}"
    assert set(by_id) == ALL_FINDINGS


def _index(r):
    """Eq. (43) written out over the ordered pairs, independently of vsform.core.metrics."""
    pos, pl = r.pose[..., :2], r.place
    n = pos.shape[1]
    return sum((np.linalg.norm(pos[:, i] - pos[:, j], axis=-1) - np.linalg.norm(pl[:, i] - pl[:, j], axis=-1)) ** 2
               for i in range(n) for j in range(n) if i != j)


def _from_peak(t, s, lo, hi, fraction):
    """(peak time, time from the peak on [lo, hi] until s stays below fraction * peak)."""
    m = (t >= lo) & (t <= hi)
    ts, ss = t[m], s[m]
    k = int(np.argmax(ss))
    last = np.flatnonzero(ss >= fraction * ss[k])[-1]
    return ts[k], (ts[last + 1] - ts[k]) if last + 1 < ts.size else np.inf


def _rate(t, s, lo, hi):
    m = (t >= lo) & (t <= hi) & (s > 0)
    return -np.polyfit(t[m], np.log(s[m]), 1)[0]


@pytest.mark.slow
def test_comparison_findings_recomputed_from_the_results(paper_run):
    """The "larger / smaller" and "decays faster" verdicts, recomputed from the trajectories with numpy
    (index (43) by hand, shares of samples, times to 5 % of the peak, log-linear fits)."""
    _, results, found, _ = paper_run
    by_id = {f.id: f for f in found}
    graphs = ("connected", "disconnected")
    for fid, law, (na, nb) in (("F9", "kinematic", graphs), ("F10", "dynamic", graphs),
                               ("F15", "experiment", ("coupled", "uncoupled"))):
        a, b = f"{law}-{na}", f"{law}-{nb}"
        t = results[a].t
        ia, ib = _index(results[a]), _index(results[b])
        t_p = float(results[a].scenario["perturbations"][0]["time"])
        t_end = t[-1]
        if fid == "F15":  # outside the perturbation-peak window: both back below 5 % of their own peaks
            t_back = max(sum(_from_peak(t, s, t_p, t_end, 0.05)) for s in (ia, ib))
            windows = {"a": t < t_p, "b": t >= t_back}
        else:
            windows = {"a": t < t_p, "b": t >= t_p}
        for x, m in windows.items():
            f = by_id[fid + x]
            share = np.mean(ib[m] > ia[m])
            assert f.measured[f"share_of_samples_I_{nb}_above_{na}"] == pytest.approx(share, abs=1e-12)
            assert f.measured["samples_compared"] == m.sum()
            assert f.holds == (share >= 0.8)
        spans = {"c": (t_p, t_end), "d": (0.0, t_p - 1e-9)}
        for x, (lo, hi) in spans.items():
            if fid + x not in by_id:
                assert fid == "F15" and x == "d"
                continue
            f = by_id[fid + x]
            (pa, rec_a), (pb, rec_b) = _from_peak(t, ia, lo, hi, 0.05), _from_peak(t, ib, lo, hi, 0.05)
            w = hi - max(pa, pb)
            rate_a, rate_b = _rate(t, ia, pa, pa + w), _rate(t, ib, pb, pb + w)
            assert f.measured[f"time_to_5pct_of_peak_{na}_s"] == pytest.approx(rec_a, abs=1e-9)
            assert f.measured[f"time_to_5pct_of_peak_{nb}_s"] == pytest.approx(rec_b, abs=1e-9)
            assert f.measured[f"decay_rate_{na}_per_s"] == pytest.approx(rate_a, rel=1e-9)
            assert f.measured[f"decay_rate_{nb}_per_s"] == pytest.approx(rate_b, rel=1e-9)
            assert f.holds == (rec_a < rec_b and rate_a > rate_b)


def test_share_and_peak_window_on_known_signals():
    t = np.linspace(0.0, 10.0, 1001)
    low, high = np.exp(-t), 2 * np.exp(-t)
    assert paper.share_larger(high, low, t < 5)[0] == 1.0
    share, n = paper.share_larger(np.sin(t), np.zeros_like(t), t >= 0)
    assert n == t.size and share == pytest.approx(np.mean(np.sin(t) > 0))
    assert np.isnan(paper.share_larger(high, low, t > 20)[0])
    # two pulses at t = 2: a decays at 1/s (back under 5 % after ln 20 s), b at 0.5/s (2 ln 20 s)
    a = np.where(t >= 2, 3 * np.exp(-(t - 2)), 0.0)
    b = np.where(t >= 2, np.exp(-0.5 * (t - 2)), 0.0)
    start, back = paper.peak_window(t, a, b, 2.0)
    assert start == 2.0 and back == pytest.approx(2 + 2 * np.log(20), abs=0.011)


def test_decay_verdict_needs_both_measures():
    t = np.linspace(0.0, 60.0, 6001)
    slow = np.exp(-0.3 * t)
    fast = np.exp(-0.8 * t)
    f = paper.decay_finding("X", "x", "s", t, fast, slow, (0.0, 60.0), ("a", "b"))
    assert f.holds
    assert f.measured["time_to_5pct_of_peak_a_s"] == pytest.approx(np.log(20) / 0.8, abs=0.011)
    assert f.measured["decay_rate_a_per_s"] == pytest.approx(0.8, rel=1e-6)
    assert f.measured["decay_rate_b_per_s"] == pytest.approx(0.3, rel=1e-6)
    # falls under 5 % at once, then lingers at 4 % of its peak: faster by the threshold, slower by the rate
    lingering = np.maximum(np.exp(-2.0 * t), 0.04 * np.exp(-0.01 * t))
    g = paper.decay_finding("Y", "y", "s", t, lingering, slow, (0.0, 60.0), ("a", "b"))
    assert g.measured["time_to_5pct_of_peak_a_s"] < g.measured["time_to_5pct_of_peak_b_s"]
    assert g.measured["decay_rate_a_per_s"] < g.measured["decay_rate_b_per_s"]
    assert not g.holds


def test_section_api_is_a_few_lines():
    sc = paper.section4(law="dynamic", graph="disconnected")
    assert sc.law == "dynamic" and sc.n_robots == 3
    assert paper.section5(coupled=False).tracking_only
