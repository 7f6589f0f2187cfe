"""The interactive report: its numbers (decimation, frames, the virtual centre of Eq. (12), the graph's
links), a self-contained HTML file, the sweep report, ``vsform report DIR``, and the page in a real
headless browser (Debian's chromium driven by playwright) with the network cut off."""

from __future__ import annotations

import csv
import json
import os
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from conftest import triangle
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from vsform import paper
from vsform.build import build_system
from vsform.config.load import scenario_from_dict
from vsform.errors import ScenarioError
from vsform.result import Result, formation_index, tracking_error_norm
from vsform.sim.check import check
from vsform.sim.run import simulate
from vsform.views.report import (
    REPORT_NAME,
    UID_CURSOR,
    UID_DESIRED,
    UID_LINKS,
    UID_ROBOTS,
    UID_STRUCTURE,
    UID_UNCOUPLED,
    ReportLimits,
    build_report,
    build_sweep_report,
    decimate,
    frame_indices,
    read_rows,
    report_figure,
    structure_outline,
    sweep_columns,
    sweep_figure,
    sweep_layout,
    virtual_centre,
    write_report,
    write_sweep_report,
)

CHROMIUM = "/usr/bin/chromium"
# --disable-dev-shm-usage: containers often give /dev/shm 64 MB, too little for Chromium's compositor.
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                 "--disable-background-networking", "--disable-component-update", "--no-first-run"]


def _plotly_js_size() -> int:
    import plotly

    return (Path(plotly.__file__).parent / "package_data" / "plotly.min.js").stat().st_size


@pytest.fixture(scope="module")
def short_paper() -> tuple[Result, object]:
    """The paper's kinematic connected case, 8 s long, robot 1 displaced at t = 4 s."""
    d = paper.scenario("kinematic-connected").to_dict()
    d["duration"] = 8.0
    d["perturbations"][0]["time"] = 4.0
    sc = scenario_from_dict(d, "short paper case")
    return simulate(sc), sc


@pytest.fixture(scope="module")
def small_run() -> Result:
    return simulate(triangle(duration=3.0))


# ---------------------------------------------------------------------------------------------------
# numbers
# ---------------------------------------------------------------------------------------------------


@settings(max_examples=60, deadline=None)
@given(hnp.arrays(np.float64, st.integers(1, 3000), elements=st.floats(-1e6, 1e6)), st.integers(4, 400))
def test_decimate_keeps_ends_and_extrema(signal: np.ndarray, max_points: int) -> None:
    idx = decimate(signal, max_points)
    assert np.all(np.diff(idx) > 0)
    assert idx.size <= max(max_points, 2) or idx.size == signal.size
    assert idx[0] == 0 and idx[-1] == signal.size - 1
    assert signal[idx].max() == signal.max() and signal[idx].min() == signal.min()
    if signal.size <= max_points:
        assert idx.size == signal.size


def test_frame_indices_bounded_and_keep_perturbations() -> None:
    t = 0.1 * np.arange(3001)
    idx = frame_indices(t, 300, keep_times=[200.0, 123.45])
    assert idx[0] == 0 and idx[-1] == t.size - 1
    assert np.all(np.diff(idx) > 0)
    assert idx.size <= 300 + 4
    k = int(np.searchsorted(t, 200.0))
    assert {k - 1, k} <= set(idx.tolist()) and t[k] >= 200.0 > t[k - 1]
    k = int(np.searchsorted(t, 123.45))
    assert {k - 1, k} <= set(idx.tolist())
    assert np.array_equal(frame_indices(t[:50], 300), np.arange(50))


def test_virtual_centre_is_the_reference_of_eq_12(small_run: Result) -> None:
    """Recovered from the desired positions alone, the centre and heading are the reference's."""
    sc = triangle(duration=3.0)
    ref = build_system(sc).formation.reference.sample(small_run.t)
    out = virtual_centre(small_run.desired[..., :2], small_run.place)
    assert out is not None
    centre, heading = out
    np.testing.assert_allclose(centre, ref.pos[0], atol=1e-9)
    np.testing.assert_allclose(np.angle(np.exp(1j * (heading - ref.theta[0]))), 0.0, atol=1e-9)
    # one robot: the heading is undetermined
    assert virtual_centre(small_run.desired[:, :1, :2], small_run.place[:, :1]) is None


def test_structure_outline() -> None:
    square = np.array([[1.0, 1.0], [-1.0, 1.0], [0.0, 0.0], [-1.0, -1.0], [1.0, -1.0]])
    hull = structure_outline(square)
    assert sorted(hull) == [0, 1, 3, 4]  # the centre robot is inside
    line = np.array([[0.0, 0.0], [2.0, 1.0], [1.0, 0.5], [-1.0, -0.5]])
    assert sorted(structure_outline(line)) == [1, 3]
    assert structure_outline(np.zeros((1, 2))) == []


def _trace(fig: dict, uid: str) -> tuple[int, dict]:
    return next((k, tr) for k, tr in enumerate(fig["data"]) if tr.get("uid") == uid)


def _segments(xs: list, ys: list) -> np.ndarray:
    """(S, 2, 2) line segments of a links trace (None between segments)."""
    assert len(xs) % 3 == 0 and all(v is None for v in xs[2::3] + ys[2::3])
    return np.array([[[xs[k], ys[k]], [xs[k + 1], ys[k + 1]]] for k in range(0, len(xs), 3)]).reshape(-1, 2, 2)


def test_frames_carry_the_result(short_paper: tuple[Result, object]) -> None:
    """Every frame shows the robots, places, outline, links and cursors of its sample."""
    r, _ = short_paper
    fig = report_figure(r, ReportLimits(max_frames=40))
    frames = fig["frames"]
    idx = frame_indices(r.t, 40, [4.0])
    assert len(frames) == idx.size == len(fig["layout"]["sliders"][0]["steps"])
    pos_id, _ = _trace(fig, UID_ROBOTS)
    des_id, _ = _trace(fig, UID_DESIRED)
    link_id, _ = _trace(fig, UID_LINKS)
    loose_id, _ = _trace(fig, UID_UNCOUPLED)
    outline_id, _ = _trace(fig, UID_STRUCTURE)
    cursor_id, _ = _trace(fig, f"{UID_CURSOR}-2")
    tol = 1e-4 * np.ptp(r.pose[..., :2])
    for frame, k in zip(frames, idx, strict=True):
        data = dict(zip(frame["traces"], frame["data"], strict=True))
        np.testing.assert_allclose(data[pos_id]["x"], r.pose[k, :, 0], atol=tol)
        np.testing.assert_allclose(data[pos_id]["y"], r.pose[k, :, 1], atol=tol)
        np.testing.assert_allclose(data[des_id]["x"], r.desired[k, :, 0], atol=tol)
        angle = np.asarray(data[pos_id]["marker"]["angle"])
        np.testing.assert_allclose(np.cos(np.radians(90 - angle)), np.cos(r.pose[k, :, 2]), atol=1e-3)
        np.testing.assert_allclose(np.sin(np.radians(90 - angle)), np.sin(r.pose[k, :, 2]), atol=1e-3)
        np.testing.assert_allclose(data[cursor_id]["x"], [r.t[k]] * 2, atol=1e-9)
        # the links are the graph's edges 1-2 and 2-3 of the scenario (none between 1 and 3)
        segs = _segments(data[link_id]["x"], data[link_id]["y"])
        p = r.pose[k, :, :2]
        assert len(segs) == 2
        for i, j in ((0, 1), (1, 2)):
            assert any(np.allclose(sg, p[[i, j]], atol=tol) or np.allclose(sg, p[[j, i]], atol=tol) for sg in segs)
        assert data[loose_id]["x"] == []
        # the outline is closed and runs through the desired places
        ox, oy = data[outline_id]["x"], data[outline_id]["y"]
        assert (ox[0], oy[0]) == (ox[-1], oy[-1]) and len(ox) == 4
    # the follow window moves with the formation
    xr = [f["layout"]["xaxis"]["range"] for f in frames]
    assert xr[0] != xr[-1] and all(np.isclose(b - a, xr[0][1] - xr[0][0]) for a, b in xr)


def test_tracking_only_links_are_drawn_uncoupled() -> None:
    r = simulate(triangle(duration=1.0, tracking_only=True))
    fig = report_figure(r, ReportLimits(max_frames=5))
    _, links = _trace(fig, UID_LINKS)
    _, loose = _trace(fig, UID_UNCOUPLED)
    assert links["x"] == [] and len(_segments(loose["x"], loose["y"])) == 2


def test_report_is_self_contained_and_complete(short_paper: tuple[Result, object]) -> None:
    r, sc = short_paper
    text = build_report(r, check(sc))
    assert "plotly.js v" in text  # the library is inside the file
    assert not re.search(r"<script[^>]*\ssrc\s*=", text, re.I)
    assert not re.search(r"<link\b", text, re.I)
    assert not re.search(r"""(?:src|href)\s*=\s*["']?\s*(?:https?:)?//""", text.replace(_plotly_js(), ""), re.I)
    assert "Theorem 3.1" in text and "positive definite" in text
    assert "c^x_i &gt; 0" in text  # the check report, escaped
    assert "0.2*sin(t)" in text and "kinematic-connected" in text  # the scenario itself
    assert "Section 4, kinematic law (16)" in text


def _plotly_js() -> str:
    from plotly.offline import get_plotlyjs

    return get_plotlyjs()


def test_report_escapes_user_text(small_run: Result) -> None:
    evil = "</script><img src=x onerror=alert(1)>"
    d = dict(small_run.scenario)
    d["name"] = evil
    d["description"] = evil
    r = Result(**{**small_run.__dict__, "scenario": d, "names": (evil, "b", "c")})
    text = build_report(r, {"theorem": "3.1", "law": "kinematic", "ok": False,
                            "conditions": [{"name": evil, "holds": False, "detail": evil, "values": {evil: 1}}]})
    assert "<img src=x" not in text and "&lt;img src=x" in text


def test_long_run_is_decimated() -> None:
    """A long run with many robots stays a small file, and the peak of I(t) survives decimation."""
    n_t, n = 60_000, 8
    t = np.linspace(0.0, 600.0, n_t)
    rng = np.random.default_rng(7)
    place = np.broadcast_to(rng.normal(size=(1, n, 2)) * 3.0, (n_t, n, 2)).copy()
    centre = np.stack([2.0 * t, 20.0 * np.sin(t / 40.0)], axis=-1)
    des = np.concatenate([centre[:, None, :] + place, np.zeros((n_t, n, 1))], axis=-1)
    noise = rng.normal(size=des.shape) * np.exp(-t / 60.0)[:, None, None]
    noise[31_234] = 50.0 * rng.normal(size=(n, 3))  # one sharp spike that stride decimation would miss
    pose = des + noise
    r = Result(t=t, pose=pose, velocity=np.zeros((n_t, n, 2)), desired=des, desired_velocity=np.ones((n_t, n, 2)),
               error=pose - des, place=place, force=None, velocity_error=None,
               names=tuple(f"r{i + 1}" for i in range(n)), law="kinematic")
    limits = ReportLimits(max_frames=200, max_points=20_000)
    fig = report_figure(r, limits)
    assert len(fig["frames"]) <= 202
    total = sum(len(tr.get("x", [])) for tr in fig["data"])
    assert total < 40_000
    index = formation_index(r)
    trace = next(tr for tr in fig["data"] if tr.get("name") == "I(t)")
    assert max(trace["y"]) == pytest.approx(index.max(), rel=1e-6)
    assert index.argmax() == 31_234
    err = tracking_error_norm(r)
    for i in range(n):
        tr = next(x for x in fig["data"] if x.get("name") == f"r{i + 1}" and x.get("xaxis") == "x4")
        assert max(tr["y"]) == pytest.approx(err[:, i].max(), abs=1e-6 * err.max())  # 7 digits of the panel
    text = build_report(r, None, limits=limits)
    assert len(text.encode()) - _plotly_js_size() < 1_500_000


def test_write_report_uses_summary_and_is_atomic(tmp_path: Path, small_run: Result) -> None:
    """The check report and the metrics of summary.json (as `vsform run` writes it) are shown."""
    rep = check(triangle(duration=3.0)).to_dict()
    rep["conditions"][0]["detail"] = "marker-from-summary"
    summary = {"scenario": "triangle", "n_robots": 3, "check": rep, "solver": {"nfev": 10},
               "formation_index": {"initial": 2.5, "peak": 31.25, "segments": [{"peak": 1.0}]}}
    (tmp_path / "summary.json").write_text(json.dumps(summary))
    path = write_report(small_run, tmp_path)
    assert path == tmp_path / REPORT_NAME
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report.html", "summary.json"]
    text = path.read_text()
    assert "marker-from-summary" in text and "Theorem 3.1" in text
    assert "formation_index.peak" in text and "31.25" in text and "formation_index.segments" not in text


def test_check_computed_when_absent(small_run: Result) -> None:
    text = build_report(small_run)
    assert "Theorem 3.1" in text and "all conditions hold" in text


def test_cli_report(tmp_path: Path, small_run: Result) -> None:
    from typer.testing import CliRunner

    from vsform.cli import app

    run_dir = tmp_path / "run"
    small_run.save(run_dir / "result.nc")
    res = CliRunner().invoke(app, ["report", str(run_dir)])
    assert res.exit_code == 0, res.output
    assert (run_dir / REPORT_NAME).stat().st_size > 1_000_000
    res = CliRunner().invoke(app, ["report", str(tmp_path / "nowhere")])
    assert res.exit_code == 2
    assert "no such run directory" in res.output and "Traceback" not in res.output
    (tmp_path / "empty").mkdir()
    res = CliRunner().invoke(app, ["report", str(tmp_path / "empty")])
    assert res.exit_code == 2 and "result.nc" in res.output


# ---------------------------------------------------------------------------------------------------
# sweeps
# ---------------------------------------------------------------------------------------------------


def _sweep_rows() -> list[dict]:
    rows = []
    k = 0
    for law in ("coupled", "tracking-only"):
        for delay in (0.0, 0.1, 0.2):
            for rep in range(2):
                rows.append({"run": k, "law": law, "delay": delay, "seed": 100 + k,
                             "peak_I": (1.0 if law == "coupled" else 2.0) + delay + 0.01 * rep + 0.001 * k,
                             "recovery_s": 3.0 + 10.0 * delay + 0.1 * rep + 0.0001 * k})
                k += 1
    return rows


def test_sweep_columns_inferred_and_checked() -> None:
    rows = _sweep_rows()
    assert sweep_columns(rows) == (["law", "delay"], ["peak_I", "recovery_s"])
    assert sweep_columns(rows, ["delay"], ["peak_I"]) == (["delay"], ["peak_I"])
    with pytest.raises(ScenarioError, match="no parameter column 'dleay'"):
        sweep_columns(rows, ["dleay"])
    with pytest.raises(ScenarioError, match="holds no numbers"):
        sweep_columns(rows, ["delay"], ["law"])


def test_sweep_report_from_rows_and_csv(tmp_path: Path) -> None:
    rows = _sweep_rows()
    csv_path = tmp_path / "metrics.csv"
    with csv_path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    back = read_rows(csv_path)
    assert back == rows
    out = write_sweep_report(csv_path, tmp_path / "sweep.html")
    text = out.read_text()
    assert "plotly.js v" in text and "<table id='metrics'>" in text
    assert text.count("<tr>") == len(rows) + 1
    assert "<b>delay</b> along x; <b>law</b> colours" in text  # the other parameter: one colour per value
    assert text == build_sweep_report(rows, title="metrics")
    with pytest.raises(ScenarioError, match="no such table"):
        read_rows(tmp_path / "missing.csv")


def _roles(page: Path) -> tuple[list[str], list[str]]:
    """The parameters and metrics a sweep report says it found."""
    m = re.search(r"<p class='sub'>\d+ runs; parameters: ([^;<]*); metrics: ([^<]*)</p>", page.read_text())
    assert m is not None
    return [p for p in m.group(1).split(", ") if p != "none"], [p for p in m.group(2).split(", ") if p != "none"]


STUDY = Path(__file__).resolve().parents[1] / "studies" / "robustness"


@pytest.mark.parametrize("name", ["triangle", "octagon"])
def test_sweep_report_of_the_shipped_study_knows_its_columns(tmp_path: Path, name: str) -> None:
    """The report of a sweep's table takes its parameters and metrics from the sweep (sweep.json next to
    table.csv), not from which values repeat: the repeats repeat the metrics too."""
    from vsform.sweep import METRICS

    table = STUDY / f"results-{name}" / "table.csv"
    want = ["case", "perturbations[1].robot", "network.delay", "network.loss"]
    params, mets = _roles(write_sweep_report(table, tmp_path / "sweep.html"))
    assert params == want
    assert {"I_peak", "I_integral", "recovery_time"} <= set(mets) <= set(METRICS)
    # A copy without sweep.json: guessed, but the known metric names make the same split.
    shutil.copy(table, tmp_path / "table.csv")
    guessed = _roles(write_sweep_report(tmp_path / "table.csv", tmp_path / "guessed.html"))
    assert guessed == (params, mets)
    assert sweep_columns(read_rows(table)) == (params, mets)


def _figure_of(page: Path) -> dict:
    """The plotly figure (data, layout) embedded in a report page."""
    text = page.read_text()
    start = text.index("Plotly.newPlot(")
    dec = json.JSONDecoder()
    k = text.index("[", start)
    data, end = dec.raw_decode(text, k)
    layout, _ = dec.raw_decode(text, text.index("{", end))
    return {"data": data, "layout": layout}


@pytest.mark.parametrize("name", ["triangle", "octagon"])
def test_sweep_report_of_the_shipped_study_is_readable(tmp_path: Path, name: str) -> None:
    """Issue 12: the robot displaced is a category (columns of panels, not an axis with lines between 1
    and 3), one colour per law and one line style per loss rate along the delay, a legend of a few
    entries (not one per combination), every metric a row of panels, and a table that scrolls."""
    table = STUDY / f"results-{name}" / "table.csv"
    page = write_sweep_report(table, tmp_path / "sweep.html")
    text = page.read_text()
    rows = read_rows(table)
    robot = "perturbations[1].robot"
    lay = sweep_layout(rows, ["case", robot, "network.delay", "network.loss"])
    assert (lay.x, lay.colour, lay.facet, lay.dash, lay.averaged) == ("network.delay", "case", robot,
                                                                     "network.loss", ())
    assert robot in lay.categorical and "network.delay" not in lay.categorical
    fig = _figure_of(page)
    legend = [tr["name"] for tr in fig["data"] if tr.get("showlegend")]
    assert legend == ["coupled", "tracking_only", "leader_follower", "leader_follower_predict", "0", "0.3", "0.6"]
    xaxes = [k for k in fig["layout"] if k.startswith("xaxis")]
    _, mets = _roles(page)
    assert len(xaxes) == 2 * len(mets)  # a row per metric, a column per robot displaced
    titles = [a["text"] for a in fig["layout"]["annotations"]]
    assert f"{robot} = 1" in titles and f"{robot} = {3 if name == 'triangle' else 5}" in titles
    for tr in fig["data"]:  # the x values are the delays, never the robot's number
        assert all(x is None or x in (0, 0.1, 0.2, 0.4) for x in tr["x"])
    log_axes = [k for k, v in fig["layout"].items() if k.startswith("yaxis") and v.get("type") == "log"]
    assert log_axes  # I spans decades
    never = any(r["recovery_time"] == float("inf") for r in rows)
    assert never == (name == "triangle")  # the triangle's follower never recovers under the coupled laws
    assert ("▲" in text and "∞" in text) == never  # runs that never recover are shown, not dropped
    assert "<title>vsform sweep: sweep robustness-" in text  # the sweep's name, not the file's
    assert "<div class='tablewrap'><table id='metrics'><thead>" in text
    css = re.search(r"<style>(.*?)</style>", text, re.S).group(1)
    assert re.search(r"\.tablewrap\s*\{[^}]*overflow:\s*auto", css)
    assert re.search(r"\.tablewrap th\s*\{[^}]*position:\s*sticky", css)


def test_sweep_layout_rules() -> None:
    """Text, booleans, two values or a thing's name (robot) are categories; the amount with the most
    values is the x axis; a categorical x is drawn as categories."""
    rows = [{"law": law, "gain": g, "leader": ld, "flag": fl, "m": 1.0}
            for law in ("a", "b") for g in (1.0, 2.0, 4.0) for ld in (1, 2, 3) for fl in (True, False)]
    lay = sweep_layout(rows, ["law", "gain", "leader", "flag"])
    assert lay.x == "gain" and lay.categorical == {"law", "leader", "flag"}
    assert lay.colour == "leader" and lay.facet == "law" and lay.dash == "flag"
    only_categories = [{"robot": r, "m": float(r)} for r in (1, 3, 5, 7)]
    lay = sweep_layout(only_categories, ["robot"])
    assert lay.x == "robot" and lay.colour is None
    fig = sweep_figure(only_categories, ["robot"], ["m"])
    assert fig is not None and fig["layout"]["xaxis"]["type"] == "category"
    assert fig["data"][0]["x"] == ["1", "3", "5", "7"]
    # a second amount: the colours while it has a few values; averaged over, and said so, beyond
    many = [{"a": float(a), "b": float(b), "m": a + b} for a in range(5) for b in range(12)]
    lay = sweep_layout(many, ["a", "b"])
    assert lay.x == "b" and lay.colour == "a" and lay.dash is None
    many = [{"a": float(a), "b": float(b), "m": a + b} for a in range(9) for b in range(12)]
    lay = sweep_layout(many, ["a", "b"])
    assert lay.x == "b" and lay.averaged == ("a",)
    assert "averaged over <b>a</b>" in build_sweep_report(many, parameters=["a", "b"], metrics=["m"])


def test_sweep_report_of_a_random_sample_sweep(tmp_path: Path) -> None:
    """A sampled parameter never repeats; it is still a parameter (and run_id, engine are bookkeeping)."""
    import yaml
    from conftest import triangle_dict

    from vsform.sweep import run_sweep

    base = triangle_dict(duration=1.5, perturbations=[{"time": 0.5, "robot": 1, "displacement": [0.6, -0.4]}])
    base.pop("integrator")
    spec = {"name": "sampled", "base": base, "samples": {"n": 3, "keys": {"robots[1].gains.c_x": {"uniform": [1, 3]}}},
            "cases": {"coupled": {}, "tracking_only": {"tracking_only": True}}, "seed": 5,
            "metrics": {"baseline_window": 0.25}, "engine": {"step": 0.01}}
    path = tmp_path / "sampled.yaml"
    path.write_text(yaml.safe_dump(spec))
    res = run_sweep(path, tmp_path / "out", workers=1)
    rows = read_rows(res.table_csv)
    assert {"engine", "run_id"} <= set(rows[0]) and len({r["robots[1].gains.c_x"] for r in rows}) == 3
    params, mets = _roles(write_sweep_report(res.table_csv, tmp_path / "out" / "sweep-report.html"))
    assert params == ["case", "robots[1].gains.c_x"]
    assert mets == ["I_pre", "I_peak", "t_peak", "I_integral", "recovery_time", "I_final", "e_peak",
                    "e_final"]  # not the net_* ones: NaN without a network
    assert sweep_columns(rows) == (params, mets)  # guessed: the same, by the known metric names
    assert sweep_columns([{k: v for k, v in r.items() if k != "I_pre"} for r in rows])[0] == params


# ---------------------------------------------------------------------------------------------------
# a real browser
# ---------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def browser():
    """Debian's chromium through playwright; skipped when either is missing (unless
    VSFORM_REQUIRE_BROWSER is set, as in CI, where a missing browser fails)."""
    required = bool(os.environ.get("VSFORM_REQUIRE_BROWSER"))
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        if required:
            pytest.fail("playwright is not installed")
        pytest.skip("playwright is not installed (pip install playwright)")
    if not (Path(CHROMIUM).exists() or shutil.which("chromium")):
        if required:
            pytest.fail(f"{CHROMIUM} is missing")
        pytest.skip(f"{CHROMIUM} is missing (apt-get install chromium)")
    pw = sync_playwright().start()
    try:
        b = pw.chromium.launch(executable_path=CHROMIUM if Path(CHROMIUM).exists() else shutil.which("chromium"),
                               args=CHROMIUM_ARGS)
    except Exception as exc:  # a browser that cannot start is an environment problem, not a report bug
        pw.stop()
        if required:
            raise
        pytest.skip(f"chromium does not start: {exc}")
    yield b
    b.close()
    pw.stop()


class _Page:
    """A page opened from disk with every request recorded and anything but file:/data:/blob: refused."""

    def __init__(self, browser, path: Path) -> None:
        self.context = browser.new_context(offline=True, viewport={"width": 1400, "height": 1000})
        self.page = self.context.new_page()
        self.requests: list[str] = []
        self.refused: list[str] = []
        self.errors: list[str] = []
        self.context.route("**/*", self._route)
        # Playwright's clock replaces Date, timers and requestAnimationFrame before the page loads, so that
        # playback is driven by page.clock.run_for and never waits on the headless compositor's frames
        # (which a CI container may not produce).
        self.context.clock.install()
        self.page.on("request", lambda req: self.requests.append(req.url))
        self.page.on("console", lambda msg: self.errors.append(f"{msg.text} at {msg.location}")
                     if msg.type == "error" else None)
        self.page.on("pageerror", lambda exc: self.errors.append(str(exc)))
        self.page.goto(path.resolve().as_uri())

    def _route(self, route) -> None:
        url = route.request.url
        if url.startswith(("file:", "data:", "blob:", "about:")):
            route.continue_()
        else:
            self.refused.append(url)
            route.abort()

    def external(self) -> list[str]:
        return self.refused + [u for u in self.requests if not u.startswith(("file:", "data:", "blob:", "about:"))]

    def close(self) -> None:
        self.context.close()


_STATE_JS = """() => {
  const gd = document.querySelector('.js-plotly-plot');
  const r = gd.data.find(d => d.uid === 'robots');
  const c = gd.data.find(d => d.uid === 'cursor-2');
  return {x: Array.from(r.x), y: Array.from(r.y), active: gd.layout.sliders[0].active, color: r.marker.color,
          cursor: c.x[0], current: document.querySelector('.slider-group > .slider-label').textContent};
}"""


def test_report_in_a_browser(browser, tmp_path: Path, short_paper: tuple[Result, object]) -> None:
    from PIL import Image

    r, sc = short_paper
    limits = ReportLimits(max_frames=120)
    path = write_report(r, tmp_path, check(sc), limits=limits)
    idx = frame_indices(r.t, limits.max_frames, [4.0])
    view = _Page(browser, path)
    page = view.page
    try:
        page.wait_for_function("""() => { const gd = document.querySelector('.js-plotly-plot');
            return gd && gd._fullLayout && gd._transitionData && gd._transitionData._frames.length > 0; }""",
                               timeout=30_000, polling=100)
        before = page.evaluate(_STATE_JS)
        assert before["active"] == 0
        np.testing.assert_allclose(before["x"], r.pose[0, :, 0], atol=1e-3)

        # drag-free seek: click the slider's rail three quarters along
        rail = page.locator(".slider-rail-rect").first.bounding_box()
        assert rail is not None
        page.mouse.click(rail["x"] + 0.75 * rail["width"], rail["y"] + rail["height"] / 2)
        page.wait_for_function("(a0) => document.querySelector('.js-plotly-plot').layout.sliders[0].active !== a0",
                               arg=before["active"], timeout=10_000, polling=100)
        page.wait_for_timeout(200)
        after = page.evaluate(_STATE_JS)
        m = after["active"]
        assert 0.6 * len(idx) < m < 0.9 * len(idx)
        k = idx[m]
        assert not np.allclose(after["x"], before["x"]) and not np.allclose(after["y"], before["y"])
        np.testing.assert_allclose(after["x"], r.pose[k, :, 0], atol=1e-3)  # the robots of that sample
        np.testing.assert_allclose(after["y"], r.pose[k, :, 1], atol=1e-3)
        assert after["cursor"] == pytest.approx(r.t[k], abs=1e-6)  # the time plots' cursor followed
        assert f"{r.t[k]:.6g}" in after["current"]
        assert after["color"] == before["color"] and len(set(after["color"])) == r.n_robots  # merged, not replaced

        # play, then pause: time advances by itself
        page.clock.pause_at(page.evaluate("Date.now()") + 1)  # time moves only when the test says so
        page.locator(".updatemenu-button").nth(0).click()
        page.clock.run_for(10 * limits.frame_ms)  # about ten frames at frame_ms each
        page.locator(".updatemenu-button").nth(1).click()
        page.clock.run_for(10 * limits.frame_ms)  # paused: nothing moves any more
        played = page.evaluate(_STATE_JS)
        assert m + 3 <= played["active"] <= m + 13, (m, played["active"])
        k = idx[played["active"]]
        np.testing.assert_allclose(played["x"], r.pose[k, :, 0], atol=1e-3)
        page.clock.run_for(10 * limits.frame_ms)
        assert page.evaluate(_STATE_JS)["active"] == played["active"]
        page.clock.resume()

        # a click on a point of the I(t) plot moves everything to the nearest frame
        m2 = len(idx) // 4
        spot = page.evaluate("""(t) => {
            const gd = document.querySelector('.js-plotly-plot');
            const tr = gd.data.find(d => d.name === 'I(t)');
            let b = 0;
            for (let i = 1; i < tr.x.length; i++) { if (Math.abs(tr.x[i] - t) < Math.abs(tr.x[b] - t)) { b = i; } }
            const xa = gd._fullLayout.xaxis3, ya = gd._fullLayout.yaxis3, box = gd.getBoundingClientRect();
            return {x: box.left + xa._offset + xa.l2p(tr.x[b]), y: box.top + ya._offset + ya.l2p(tr.y[b])};
        }""", float(r.t[idx[m2]]))
        page.mouse.move(spot["x"] + 3, spot["y"] + 3)
        page.mouse.click(spot["x"], spot["y"])
        page.wait_for_function("(a) => document.querySelector('.js-plotly-plot').layout.sliders[0].active === a",
                               arg=m2, timeout=10_000, polling=100)
        seeked = page.evaluate(_STATE_JS)
        np.testing.assert_allclose(seeked["x"], r.pose[idx[m2], :, 0], atol=1e-3)

        shot = tmp_path / "report.png"
        page.screenshot(path=str(shot))
        assert view.errors == []
        assert view.external() == [], "the report made network requests"
        assert all(u.startswith("file:") for u in view.requests)
    finally:
        view.close()

    img = np.asarray(Image.open(shot).convert("RGB")).astype(int)
    assert img.shape[0] >= 900 and img.shape[1] >= 1300
    assert img.std() > 15  # not a blank page
    small = img[::4, ::4].reshape(-1, 3)
    assert len({tuple(c) for c in small.tolist()}) > 50
    # the robots' colours (r1 blue, r2 orange: vsform.views.style) are on screen: the plots were drawn
    for rgb in ((0x1F, 0x77, 0xB4), (0xFF, 0x7F, 0x0E)):
        near = np.all(np.abs(img - np.array(rgb)) < 30, axis=-1)
        assert near.sum() > 50


def test_browser_checks_catch_requests_and_errors(browser, tmp_path: Path) -> None:
    """The checks above can fail: a page that fetches something and logs an error is caught."""
    page = tmp_path / "bad.html"
    page.write_text("<html><body><img src='http://192.0.2.1/x.png'>"
                    "<script>console.error('boom'); Promise.reject(new Error('lost'));</script></body></html>")
    view = _Page(browser, page)
    try:
        view.page.wait_for_timeout(300)
        assert any(u.startswith("http://192.0.2.1/") for u in view.external())
        assert any("boom" in e for e in view.errors) and any("lost" in e for e in view.errors)
    finally:
        view.close()


def test_sweep_report_in_a_browser(browser, tmp_path: Path) -> None:
    path = write_sweep_report(_sweep_rows(), tmp_path / "sweep.html", title="delay study")
    view = _Page(browser, path)
    try:
        view.page.wait_for_selector(".js-plotly-plot .scatterlayer .trace", timeout=30_000)
        n_traces = view.page.evaluate("() => document.querySelector('.js-plotly-plot').data.length")
        assert n_traces == 2 * 2 + 2  # 2 laws x 2 metrics, and a legend entry per law
        rows = view.page.locator("table#metrics tr").count()
        assert rows == len(_sweep_rows()) + 1
        assert view.errors == [] and view.external() == []
    finally:
        view.close()
