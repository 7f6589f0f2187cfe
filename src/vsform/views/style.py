"""One look for every view: the robots' colours and names, the colours of what is not a robot, the
symbols of the axis labels, and the figure formats.

:mod:`vsform.views.plot` (PNG/PDF/SVG figures), :mod:`vsform.views.animate` (MP4/GIF) and the HTML
report (:mod:`vsform.views.figure`) all take them from here, so robot ``r2`` has the same colour and the
same name in a figure's legend, an animation and ``report.html``.

Naming rule: a robot is called by its name in the scenario, which is also its name in the
:class:`~vsform.result.Result` (``result.names``) and in ``to_xarray()``; a robot without a name is
``r<k>``, ``k`` its 1-based position in ``robots`` (as :mod:`vsform.config.scenario` names it).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from vsform.errors import ScenarioError
from vsform.result import Result

ROBOT_COLORS: tuple[str, ...] = (
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#17becf", "#bcbd22",
    "#393b79", "#ad494a", "#637939", "#e6550d", "#7b4173", "#3182bd", "#31a354", "#756bb1", "#636363",
    "#d6616b", "#7f7f7f",
)
"""Robot k (0-based) has ``ROBOT_COLORS[k % 20]``: matplotlib's ten colours less grey (grey is the
structure's and the links'), then ten darker ones."""

SERIES: tuple[tuple[str, str], ...] = (
    ("#000000", "-"), ("#d55e00", "--"), ("#0072b2", "-."), ("#009e73", ":"), ("#cc79a7", "-"),
    ("#e69f00", "--"), ("#56b4e9", "-."), ("#7f7f7f", ":"),
)
"""(colour, line style) of the k-th of several compared runs or cases (index figures, the sweep's
groups): colour-blind-safe (Okabe & Ito) and distinct in grey print; never a robot's colour meaning."""

PLOTLY_DASH = {"-": "solid", "--": "dash", "-.": "dashdot", ":": "dot"}
"""The plotly name of each matplotlib line style of :data:`SERIES`."""

STRUCTURE_COLOR = "#333333"
"""The virtual structure (outline of the desired places) and the virtual centre."""
LINK_COLOR = "#555555"
"""The communication graph's links."""
INDEX_COLOR = "#222222"
"""The formation index I(t) of a single run."""
CURSOR_COLOR = "#e4572e"
"""The current time (report cursors, the animation's marker on I(t))."""
GRID_LW = 0.3
OBSTACLE_COLOR = "#a6a6a6"
"""Obstacles (filled, translucent): a light grey, lighter than the structure's and the links'."""
SAFETY_COLOR = "#000000"
"""The safety filter's limits: the robots' safety discs, the closest pair's marks, the safety distance."""
ACTIVE_COLOR = "#f0e442"
"""When and where the safety filter acted (Okabe & Ito's yellow): no robot has it."""

LABELS = {
    "x": "$x$ [m]",
    "y": "$y$ [m]",
    "t": "$t$ [s]",
    "I": "$I$ [m$^2$]",
    "I_E": "$I_E$ [m$^2$]",
    "I_both": "$I$, $I_E$ [m$^2$]",
    "e_pos": r"$\|(x_e, y_e)\|$ [m]",
    "theta_e": r"$\theta_e$ [rad]",
    "v": "$v$ [m/s]",
    "omega": r"$\omega$ [rad/s]",
    "F": "$F$ [N]",
    "tau": r"$\tau$ [N m]",
}
"""Axis labels of the matplotlib figures (mathtext), symbols as in the paper, units in brackets."""

RC = {
    "font.size": 9.0,
    "axes.titlesize": 9.5,
    "axes.labelsize": 9.0,
    "xtick.labelsize": 8.0,
    "ytick.labelsize": 8.0,
    "legend.fontsize": 8.0,
    "figure.titlesize": 10.5,
    "axes.linewidth": 0.7,
    "lines.solid_capstyle": "butt",
    "mathtext.fontset": "dejavusans",
    "pdf.fonttype": 42,  # TrueType in PDF: editable text, accepted by journals' checks
    "svg.fonttype": "none",  # text as text in SVG
    "svg.hashsalt": "vsform",  # the same ids in every SVG of the same figure
}
"""matplotlib settings of the figures: sizes for a 7-inch (two-column) page width."""

FIGURE_FORMATS = ("png", "pdf", "svg")
"""Formats a figure can be written in: PNG (raster) and the vector formats PDF and SVG."""


FIGURE_ROBOTS = 200
"""With more robots than this, the figures of a run draw a seeded sample of this many (:func:`robot_sample`)
-- paths, errors, inputs -- with bands over every robot where they are cheap (percentiles at each time), and
say so in the figure (:func:`sample_note`) and on the console."""

SAMPLE_SEED = 0
"""Seed of the robots a figure samples (numpy default_rng): the same robots in every figure and every run."""


def robot_sample(n_robots: int, keep: Sequence[int] = (), limit: int = FIGURE_ROBOTS,
                 seed: int = SAMPLE_SEED) -> np.ndarray | None:
    """The robots (0-based, sorted) a figure draws: None (every one) for at most ``limit`` robots; else
    ``limit`` of them -- the robots of ``keep`` first (the perturbed ones, so that their jumps are drawn),
    then a seeded choice of the others."""
    if n_robots <= limit:
        return None
    kept = np.unique(np.asarray([k for k in keep if 0 <= k < n_robots], dtype=np.int64))[:limit]
    rest = np.setdiff1d(np.arange(n_robots), kept, assume_unique=True)
    chosen = np.random.default_rng(seed).choice(rest, size=limit - kept.size, replace=False)
    return np.sort(np.concatenate([kept, chosen]))


def sample_note(shown: int, n_robots: int, bands: bool = True) -> str:
    """The note of a figure that draws ``shown`` of ``n_robots`` robots."""
    note = f"showing {shown} of {n_robots} robots (a seeded sample)"
    return note + (f"; grey bands: all {n_robots} robots (min-max, 5-95 %, median)" if bands else "")


def robot_color(i: int) -> str:
    """The colour of robot ``i`` (0-based)."""
    return ROBOT_COLORS[i % len(ROBOT_COLORS)]


def robot_colors(n: int) -> list[str]:
    """The colours of robots 0 .. n-1."""
    return [robot_color(i) for i in range(n)]


def robot_names(result: Result) -> list[str]:
    """The robots' names (the naming rule of this module's docstring)."""
    names = list(result.names)
    return [str(names[i]) if i < len(names) and str(names[i]) else f"r{i + 1}" for i in range(result.n_robots)]


def series_style(k: int) -> tuple[str, str]:
    """(colour, matplotlib line style) of the k-th compared series."""
    return SERIES[k % len(SERIES)]


def figure_formats(formats: Sequence[str] | str | None, *, option: str = "--figure-format") -> tuple[str, ...]:
    """The formats to write a figure in: PNG and then each of ``formats`` (``"pdf"``, ``"svg"``; a string
    or a sequence of strings, each possibly comma-separated, as a repeatable command-line option gives
    them; case and a leading dot ignored), without repeats.

    Raises
    ------
    ScenarioError
        For a format not in :data:`FIGURE_FORMATS` (the message names ``option``).
    """
    items = [formats] if isinstance(formats, str) else list(formats or ())
    given = [part for item in items for part in str(item).split(",")]
    out = ["png"]
    for f in given:
        name = str(f).strip().lower().lstrip(".")
        if not name:
            continue
        if name not in FIGURE_FORMATS:
            raise ScenarioError(f"{option}: expected one of {', '.join(FIGURE_FORMATS)}; got {f!r}")
        if name not in out:
            out.append(name)
    return tuple(out)
