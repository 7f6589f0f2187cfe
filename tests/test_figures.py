"""Figures, animations and the report look alike and are fit to print (issue 12): legends and axis labels,
paths that fill their panels, one palette and one naming across plot, animate and report, vector output,
and an animation renderer that draws what the old one drew (faster, with progress)."""

from __future__ import annotations

import importlib.util
import json
import re
import subprocess
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pytest
from conftest import triangle
from matplotlib.colors import to_hex

from vsform import paper
from vsform.config.load import scenario_from_dict
from vsform.errors import ScenarioError
from vsform.result import Result
from vsform.sim.run import simulate
from vsform.views import animate as anim
from vsform.views import plot
from vsform.views.frames import even_frames
from vsform.views.report import build_report
from vsform.views.style import ROBOT_COLORS, figure_formats, robot_color, robot_names

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def perturbed() -> Result:
    """The paper's kinematic connected case, 60 s, robot 1 displaced by (15, 26) m at t = 30 s: long and
    thin paths, as in Figure 5."""
    d = paper.scenario("kinematic-connected").to_dict()
    d["duration"] = 60.0
    d["perturbations"][0]["time"] = 30.0
    return simulate(scenario_from_dict(d, "test"))


@pytest.fixture(scope="module")
def named() -> Result:
    """A triangle whose robots have names of their own."""
    sc = triangle(duration=4.0).to_dict()
    for r, name in zip(sc["robots"], ("alpha", "beta", "gamma"), strict=True):
        r["name"] = name
    return simulate(scenario_from_dict(sc, "named"))


def _legend_labels(fig) -> list[str]:
    out = [t.get_text() for leg in fig.legends for t in leg.get_texts()]
    for ax in fig.axes:
        if ax.get_legend() is not None:
            out += [t.get_text() for t in ax.get_legend().get_texts()]
    return [s for s in out if s.strip()]


# ------------------------------------------------------------------------------------------ legends, labels


def test_paths_figure_names_what_it_draws(perturbed: Result) -> None:
    fig = plot.paths_figure(perturbed, zoom=(25.0, 55.0), title="Figure 5 analogue",
                            shapes_at=(0.0, 29.9, 30.0, 40.0))
    try:
        labels = _legend_labels(fig)
        assert [s for s in labels if re.fullmatch(r"r\d+", s)] == ["r1", "r2", "r3"]  # as the Result names them
        for want in ("robot path", "desired path", "start of the drawn path", "robots at those times"):
            assert want in labels
        assert any(s.startswith("virtual structure") and "t = 0, 29.9, 30, 40 s" in s for s in labels)
        assert any(s.startswith("perturbation") and "30" in s for s in labels)
        assert len(fig.axes) == 2
        for ax in fig.axes:
            assert ax.get_xlabel() == "$x$ [m]" and ax.get_ylabel() == "$y$ [m]"
            assert ax.get_aspect() == 1.0  # to scale
        assert fig.axes[0].get_title(loc="left").startswith("(a)")
        assert fig.axes[1].get_title(loc="left").startswith("(b)") and "[25, 55]" in fig.axes[1].get_title(loc="left")
        assert fig.get_suptitle() == "Figure 5 analogue"
    finally:
        plt.close(fig)


@pytest.mark.parametrize("which", ["index", "errors", "inputs"])
def test_time_figures_have_legends_and_labels_with_units(perturbed: Result, which: str) -> None:
    fig = {"index": lambda: plot.index_figure({"connected": perturbed, "again": perturbed}),
           "errors": lambda: plot.errors_figure(perturbed),
           "inputs": lambda: plot.inputs_figure(perturbed)}[which]()
    try:
        labels = _legend_labels(fig)
        if which == "index":
            assert labels == ["connected", "again"]
        else:
            assert labels == ["r1", "r2", "r3", "perturbation"]
        for ax in fig.axes:
            assert re.search(r"\$.+\$ \[.+\]", ax.get_ylabel()), ax.get_ylabel()  # a symbol and its unit
            assert "_" not in ax.get_ylabel().replace("$", "").replace("x_e", "").replace("y_e", "").replace(
                "theta_e", ""), ax.get_ylabel()  # no literal underscore outside mathtext
        assert fig.axes[-1].get_xlabel() == "$t$ [s]"
    finally:
        plt.close(fig)


def test_the_run_figures_and_the_paper_figures(tmp_path: Path, perturbed: Result) -> None:
    """`vsform run` figures: four files, panel (b) around the perturbation; `vsform paper` writes the
    analogues of Figures 5-10, 12, 13 with their numbers in the titles."""
    files = plot.standard_figures(perturbed, tmp_path / "run")
    assert [p.name for p in files] == ["paths.png", "index.png", "errors.png", "inputs.png"]
    assert plot.auto_zoom(perturbed) == (25.0, 55.0)
    results = {k: perturbed for k in ("kinematic-connected", "kinematic-disconnected", "dynamic-connected",
                                      "dynamic-disconnected", "experiment-coupled", "experiment-uncoupled")}
    titles: list[str] = []
    real = plot.write_figure

    def spy(fig, path, formats=("png",), dpi=plot.DPI):
        titles.append(fig.get_suptitle() or fig.axes[0].get_title())
        return real(fig, path, formats, dpi)

    plot.write_figure = spy  # type: ignore[assignment]
    try:
        written = paper.write_figures(results, tmp_path / "paper")
    finally:
        plot.write_figure = real  # type: ignore[assignment]
    assert sorted(p.name for p in written) == sorted(paper.FIGURES)
    numbers = [re.match(r"Figure (\d+) analogue: ", t).group(1) for t in titles]  # type: ignore[union-attr]
    assert numbers == ["5", "6", "7", "8", "9", "10", "12", "13"]


# ---------------------------------------------------------------------------------------------- pixels


def _paths_bbox_share(fig, ax, n: int = 3) -> tuple[float, float]:
    """The share of the axes' width and height that the coloured pixels of ``n`` robots span."""
    fig.canvas.draw()
    img = np.asarray(fig.canvas.buffer_rgba())[..., :3].astype(int)
    h = img.shape[0]
    bb = ax.get_window_extent()
    x0, x1 = int(np.ceil(bb.x0)) + 2, int(bb.x1) - 2
    y0, y1 = int(np.ceil(h - bb.y1)) + 2, int(h - bb.y0) - 2
    inside = img[y0:y1, x0:x1]
    mask = np.zeros(inside.shape[:2], dtype=bool)
    for c in ROBOT_COLORS[:n]:
        rgb = np.array([int(c[k : k + 2], 16) for k in (1, 3, 5)])
        mask |= np.abs(inside - rgb).max(axis=-1) < 40
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    assert rows.size and cols.size, "no robot drawn"
    return (cols[-1] - cols[0] + 1) / mask.shape[1], (rows[-1] - rows[0] + 1) / mask.shape[0]


@pytest.mark.parametrize("zoom", [None, (25.0, 55.0)])
def test_paths_fill_their_panels(perturbed: Result, zoom) -> None:
    """Issue 12: y spanned -400..600 for paths 300 m high in an equal-aspect box. Now the panel takes the
    paths' shape: their bounding box fills most of the axes both ways."""
    fig = plot.paths_figure(perturbed, zoom=zoom, shapes_at=(0.0, 30.0))
    try:
        for ax in fig.axes:
            w, h = _paths_bbox_share(fig, ax)
            assert w > 0.85 and h > 0.85, (w, h)
            # and the panel is not a sliver: the figure is used
            bb = ax.get_window_extent()
            assert bb.width * bb.height > 0.25 * fig.bbox.width * fig.bbox.height / len(fig.axes)
    finally:
        plt.close(fig)


def test_a_run_without_perturbation_and_many_robots() -> None:
    """More than twelve robots: no robot-by-robot legend, still a key; no perturbation: one panel."""
    n_t, n = 200, 15
    t = np.linspace(0.0, 20.0, n_t)
    ang = np.linspace(0, 2 * np.pi, n, endpoint=False)
    place = np.broadcast_to(np.stack([np.cos(ang), np.sin(ang)], -1) * 5.0, (n_t, n, 2)).copy()
    centre = np.stack([t, np.zeros_like(t)], -1)
    des = np.concatenate([centre[:, None] + place, np.zeros((n_t, n, 1))], axis=-1)
    pose = des + 0.3 * np.exp(-t)[:, None, None]
    r = Result(t=t, pose=pose, velocity=np.ones((n_t, n, 2)), desired=des, desired_velocity=np.ones((n_t, n, 2)),
               error=pose - des, place=place, force=None, velocity_error=None,
               names=tuple(f"r{i + 1}" for i in range(n)), law="kinematic", scenario={"name": "ring"})
    assert plot.auto_zoom(r) is None
    fig = plot.paths_figure(r, shapes_at=(0.0,))
    try:
        labels = _legend_labels(fig)
        assert "r1" not in labels and "robot path" in labels and len(fig.axes) == 1
        w, h = _paths_bbox_share(fig, fig.axes[0], n)
        assert w > 0.85 and h > 0.85, (w, h)
    finally:
        plt.close(fig)


# ------------------------------------------------------------------------------- one palette, one naming


def _report_traces(text: str) -> list[dict]:
    k = text.index("[", text.index("Plotly.newPlot("))
    data, _ = json.JSONDecoder().raw_decode(text, k)
    return data


def test_one_palette_and_one_naming_in_plot_animate_and_report(named: Result) -> None:
    names = robot_names(named)
    assert names == ["alpha", "beta", "gamma"]
    colours = [robot_color(i) for i in range(3)]
    # plot: the legend's robot entries and the drawn paths
    fig = plot.paths_figure(named)
    try:
        handles = [h for leg in fig.legends for h in leg.legend_handles if h.get_label() in names]
        assert [h.get_label() for h in handles] == names
        assert [to_hex(h.get_color()) for h in handles] == colours
        drawn = {to_hex(line.get_color()) for line in fig.axes[0].get_lines()}
        assert set(colours) <= drawn
    finally:
        plt.close(fig)
    fig = plot.errors_figure(named)
    try:
        assert [to_hex(line.get_color()) for line in fig.axes[0].get_lines()[:3]] == colours
    finally:
        plt.close(fig)
    # animate: the robots' bodies, trails and places, and their names
    frames = anim._Frames(named, even_frames(named.n_t, 3), 40, 1.0)
    try:
        assert [to_hex(c) for c in frames.bodies.get_facecolors()] == colours
        assert [to_hex(c) for c in frames.trails.get_colors()] == colours
        assert [to_hex(c) for c in frames.places.get_edgecolors()] == colours
        assert frames.names == names
    finally:
        frames.close()
    # report.html: the robots' markers and each robot's error traces
    traces = _report_traces(build_report(named))
    robots = next(tr for tr in traces if tr.get("uid") == "robots")
    assert robots["marker"]["color"] == colours and robots["text"] == names
    for name, colour in zip(names, colours, strict=True):
        lines = [tr for tr in traces if tr.get("name") == name and "line" in tr]
        assert lines and all(tr["line"]["color"] == colour for tr in lines)


def test_the_palette_is_matplotlibs_first() -> None:
    """r1 blue, r2 orange, r3 green, r4 red: matplotlib's default cycle (less its grey, kept for the
    structure and links), so a user's own matplotlib figures of a Result match too."""
    cycle = [to_hex(c) for c in plt.rcParams["axes.prop_cycle"].by_key()["color"]]
    assert list(ROBOT_COLORS[:7]) == cycle[:7] and len(set(ROBOT_COLORS)) == len(ROBOT_COLORS) == 20


# ------------------------------------------------------------------------------------------------ formats


def test_vector_figures_beside_png(tmp_path: Path, named: Result) -> None:
    files = plot.standard_figures(named, tmp_path / "a", formats=figure_formats("pdf,svg"))
    assert sorted(p.name for p in files) == sorted(f"{s}.{e}" for s in ("paths", "index", "errors", "inputs")
                                                   for e in ("png", "pdf", "svg"))
    assert (tmp_path / "a" / "paths.pdf").read_bytes()[:5] == b"%PDF-"
    svg = (tmp_path / "a" / "paths.svg").read_text()
    assert "<svg" in svg and ">r1<" not in svg and "alpha" in svg  # text stays text
    once = plot.write_figure(plot.errors_figure(named), tmp_path / "b" / "errors.pdf", ("pdf", "svg"))
    again = plot.write_figure(plot.errors_figure(named), tmp_path / "c" / "errors.pdf", ("pdf", "svg"))
    for p, q in zip(once, again, strict=True):  # no date inside: the same bytes
        assert p.read_bytes() == q.read_bytes(), q.name
    assert not list((tmp_path / "a").glob("*.tmp*")) and not list((tmp_path / "a").glob(".*"))


def test_figure_formats_are_checked() -> None:
    assert figure_formats(None) == ("png",)
    assert figure_formats(["SVG", ".pdf", "png", "svg"]) == ("png", "svg", "pdf")
    assert figure_formats(["pdf,svg"]) == figure_formats("pdf, svg") == ("png", "pdf", "svg")
    with pytest.raises(ScenarioError, match="--figure-format: expected one of png, pdf, svg; got 'eps'"):
        figure_formats("pdf,eps")
    with pytest.raises(ScenarioError, match="expected one of png, pdf, svg"):
        plot.write_figure(plt.figure(), "/tmp/never", ("jpg",))


# ----------------------------------------------------------------------------------------------- animate

OLD_REV = "1390614b86c9b7aaed2f14a54ce45001daedffae"  # the last commit with the full-redraw renderer


def _old_renderer():
    spec = importlib.util.spec_from_file_location("bench_animate", ROOT / "benchmarks" / "bench_animate.py")
    assert spec is not None and spec.loader is not None
    bench = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("bench_animate", bench)
    spec.loader.exec_module(bench)
    try:
        return bench, bench.old_module(OLD_REV, aligned=True)
    except (subprocess.CalledProcessError, FileNotFoundError, OSError) as exc:
        pytest.skip(f"the old renderer is not in this checkout's git history ({exc})")


def test_animation_frames_match_the_old_renderer(perturbed: Result) -> None:
    """The same pictures as the renderer that redrew the whole figure for every frame (its colours
    aligned where they changed on purpose): under 1.5 % of the pixels differ noticeably (tick labels may
    sit a pixel off, the names are new)."""
    bench, old = _old_renderer()
    got = bench.compare_frames(old, perturbed, n=4, frames=40)
    assert got["differing_pixels_share_max"] < 0.015, got
    assert got["mean_abs_difference_max"] < 2.0, got


def test_animation_background_stays_and_view_moves(perturbed: Result) -> None:
    """What does not move is the same in every frame (the titles, the I(t) panel's axes, ticks and
    labels); the view and the progress on I(t) move."""
    idx = even_frames(perturbed.n_t, 12)
    frames = anim._Frames(perturbed, idx, 60, 6.0)
    try:
        a = frames.draw(2)[..., :3].copy()
        b = frames.draw(9)[..., :3].copy()
        again = frames.draw(2)[..., :3].copy()
        h = a.shape[0]
        inner = frames.ax_i.bbox
        left = frames.ax.bbox
    finally:
        frames.close()
    assert np.array_equal(a, again)  # a frame depends on its time only
    changed = np.abs(a.astype(int) - b).max(axis=-1) > 0
    still = np.ones_like(changed)
    rows, cols = slice(int(h - inner.y1) - 1, int(np.ceil(h - inner.y0)) + 1), slice(int(inner.x0) - 1, None)
    still[rows, cols.start : int(np.ceil(inner.x1)) + 1] = False
    still[:, : int(np.ceil(left.x1)) + 2] = False  # the followed view, its ticks, its time
    assert not changed[still].any()  # the title, I(t)'s axes, ticks and labels
    assert changed[int(h - inner.y1) : int(h - inner.y0), int(inner.x0) : int(inner.x1)].any()  # I(t) progresses
    view = changed[int(h - left.y1) : int(h - left.y0), int(left.x0) : int(left.x1)]
    assert view.mean() > 0.02  # the view follows the formation


@pytest.mark.parametrize("fmt", ["gif", "mp4"])
def test_animate_reports_progress(tmp_path: Path, named: Result, fmt: str) -> None:
    calls: list[tuple[int, int]] = []
    path = anim.animate(named, tmp_path / f"a.{fmt}", max_frames=7, dpi=40, progress=lambda d, t: calls.append((d, t)))
    assert calls[0] == (0, 7) and calls[-1] == (7, 7)
    assert [d for d, _ in calls] == list(range(8)) and {t for _, t in calls} == {7}
    if fmt == "gif":
        from PIL import Image

        with Image.open(path) as im:
            assert im.n_frames == 7
    else:
        import imageio_ffmpeg

        assert imageio_ffmpeg.count_frames_and_secs(str(path))[0] == 7
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"a.{fmt}"]


def test_what_is_not_a_robot_never_takes_a_robots_colour():
    """views/style.py: obstacles, safety limits, the filter's activity, structure, links, index and cursor
    have colours no robot has (a figure's colour means one thing)."""
    from vsform.views import style

    others = [style.OBSTACLE_COLOR, style.SAFETY_COLOR, style.ACTIVE_COLOR, style.STRUCTURE_COLOR,
              style.LINK_COLOR, style.INDEX_COLOR, style.CURSOR_COLOR]
    robots = {c.lower() for c in style.ROBOT_COLORS}
    assert not robots & {c.lower() for c in others}
