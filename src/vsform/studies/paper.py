"""The paper's study as data: its scenarios, its figures and the checks of its findings.

Section 4 (simulations, Figures 5-10): kinematic law (16) and dynamic law (36), each with the
connected graph of Figure 3(a) and the disconnected graph of Figure 3(b). Section 5 (experiment,
Figures 12-13): the trajectory (45)-(46) with ideal robots, coupled vs uncoupled. The scenarios ship
as YAML files (``scenarios/``); every finding listed in equations.md is measured and reported as
holding or not -- nothing is tuned to make it hold.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from vsform.config.scenario import Scenario
from vsform.io import atomic_path
from vsform.result import Result, first_perturbation
from vsform.sim.run import simulate
from vsform.studies.cases import CASES, scenario, scenario_dir, section4, section5
from vsform.studies.experiment import mujoco_available, run_experiment
from vsform.studies.findings import (  # re-exported: public as vsform.paper.*
    BASELINES,
    PEAK_END_FRACTION,
    SHARE_MIN,
    Finding,
    compare_finding,
    converge_finding,
    decay_finding,
    findings,
    larger_finding,
    peak_window,
    react_finding,
    share_larger,
)
from vsform.views import plot

FIGURES = {
    "fig05-kinematic-connected-paths.png": "Figure 5: paths, kinematic law, connected graph",
    "fig06-kinematic-disconnected-paths.png": "Figure 6: paths, kinematic law, disconnected graph",
    "fig07-kinematic-index.png": "Figure 7: index I(t), kinematic law",
    "fig08-dynamic-connected-paths.png": "Figure 8: paths, dynamic law, connected graph",
    "fig09-dynamic-disconnected-paths.png": "Figure 9: paths, dynamic law, disconnected graph",
    "fig10-dynamic-index.png": "Figure 10: index I(t), dynamic law",
    "fig12-experiment-paths.png": "Figure 12: paths, experiment trajectory, (a) uncoupled (b) coupled",
    "fig13-experiment-index.png": "Figure 13: index I(t), experiment trajectory",
}




def write_figures(results: dict[str, Result], out: Path, *, formats: tuple[str, ...] = ("png",)) -> list[Path]:
    """The analogues of Figures 5-10 and 12-13 in ``out``, named as in :data:`FIGURES`, in every one of
    ``formats`` (PNG, PDF, SVG: :func:`vsform.views.style.figure_formats`); returns the files written."""

    titles = {
        "05": "Figure 5 analogue: robot paths, kinematic law (16), connected graph",
        "06": "Figure 6 analogue: robot paths, kinematic law (16), disconnected graph",
        "07": "Figure 7 analogue: formation index $I(t)$, Eq. (43), kinematic law (16)",
        "08": "Figure 8 analogue: robot paths, dynamic law (36), connected graph",
        "09": "Figure 9 analogue: robot paths, dynamic law (36), disconnected graph",
        "10": "Figure 10 analogue: formation index $I(t)$, Eq. (43), dynamic law (36)",
        "12": "Figure 12 analogue: robot paths, trajectory (45)–(46) of the experiment, ideal robots",
        "13": "Figure 13 analogue: formation index $I(t)$, Eq. (43), trajectory (45)–(46), ideal robots",
    }
    paths: list[Path] = []
    for law, (fc, fd, fi) in {"kinematic": ("05", "06", "07"), "dynamic": ("08", "09", "10")}.items():
        conn, disc = results[f"{law}-connected"], results[f"{law}-disconnected"]
        t_p, _ = first_perturbation(conn)
        for key, r, num in ((f"{law}-connected", conn, fc), (f"{law}-disconnected", disc, fd)):
            fig = plot.paths_figure(r, zoom=(t_p - 5.0, t_p + 25.0), title=titles[num],
                                    shapes_at=(0.0, t_p - 0.1, t_p, t_p + 10.0))
            paths += plot.write_figure(fig, out / f"fig{num}-{key}-paths.png", formats)
        fig = plot.index_figure({"disconnected graph": disc, "connected graph": conn}, title=titles[fi])
        paths += plot.write_figure(fig, out / f"fig{fi}-{law}-index.png", formats)
    ec, eu = results["experiment-coupled"], results["experiment-uncoupled"]
    t_p, _ = first_perturbation(ec)
    fig = plot.paths_comparison_figure(
        {"disconnected graph (uncoupled)": eu, "connected graph": ec}, title=titles["12"],
        shapes_at=(0.0, t_p - 0.1, t_p, t_p + 10.0))
    paths += plot.write_figure(fig, out / "fig12-experiment-paths.png", formats)
    fig = plot.index_figure({"disconnected graph (uncoupled)": eu, "connected graph": ec}, title=titles["13"])
    paths += plot.write_figure(fig, out / "fig13-experiment-index.png", formats)
    return paths


@dataclass(frozen=True)
class PaperRun:
    """What :func:`run_paper` produced: the six ideal results, the findings, the E-Puck study and what was
    skipped."""

    results: dict[str, Result]
    findings: list[Finding]
    experiment: Any = None  # vsform.studies.experiment.ExperimentReport, or None when not run
    skipped: tuple[Skipped, ...] = field(default=())


FINDINGS_VERSION = 2
"""Version of findings.json's layout: 2 is an object (version, summary, findings, skipped); 1 was a bare
list of the findings."""

MUJOCO_HINT = ('pip install "vsform[physics]" (from a checkout: pip install ".[physics]"), then run '
               "vsform paper again")


@dataclass(frozen=True)
class Skipped:
    """A part of the study that was not run, why, and how to get it."""

    what: str
    why: str
    how: str

    def text(self) -> str:
        return f"skipped {self.what}: {self.why}; to run them: {self.how}"


def findings_document(found: list[Finding], skipped: tuple[Skipped, ...] = ()) -> dict[str, Any]:
    """findings.json: ``{"version", "summary": {"held", "measured", "not_held"}, "findings": [...],
    "skipped": [...]}``, each finding with its criterion, threshold, measured numbers and verdict
    (:meth:`Finding.to_dict`)."""
    return {
        "version": FINDINGS_VERSION,
        "summary": {"held": sum(f.holds for f in found), "measured": len(found),
                    "not_held": [f.id for f in found if not f.holds]},
        "findings": [f.to_dict() for f in found],
        "skipped": [{"what": s.what, "why": s.why, "how": s.how} for s in skipped],
    }


def skipped_parts(experiment: bool, mujoco: bool) -> tuple[Skipped, ...]:
    """What :func:`run_paper` leaves out on this installation."""
    if experiment and not mujoco:
        return (Skipped("the Section-5 experiment's MuJoCo cases (experiment-epuck/mujoco-uncoupled, "
                        "experiment-epuck/mujoco-coupled)",
                        "mujoco is not installed (the light core, pip install .)", MUJOCO_HINT),)
    return ()


def run_paper(
    out: str | Path = "paper-results",
    *,
    simulate_case: Callable[[str, Scenario], Result] | None = None,
    experiment: bool = True,
) -> PaperRun:
    """Run the six cases, write ``out/<case>/{trajectory,index}.csv`` and ``result.nc``, the figures and
    ``out/findings.json`` (:func:`findings_document`); then (``experiment``) the Section-5 experiment with
    E-Puck robots in the loop (sampled control, camera noise and latency, wheel limits and quantisation,
    ideal plant and, when mujoco is installed, MuJoCo) into ``out/experiment-epuck`` (see
    :func:`vsform.studies.experiment.run_experiment`). What was left out (the MuJoCo cases without
    mujoco) is in ``PaperRun.skipped`` and findings.json's ``skipped``.

    ``simulate_case(name, scenario)`` runs one case (default :func:`vsform.sim.integrate.simulate`); the
    command line passes one that shows progress.
    """

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    run = simulate_case or (lambda name, sc: simulate(sc))
    results: dict[str, Result] = {}
    baselines: dict[str, Result] = {}
    for case in CASES:
        sc = scenario(case)
        r = run(case, sc)
        results[case] = r
        r.write_csv(out / case)
        r.save(out / case / "result.nc")
        if case in BASELINES:
            baselines[case] = run(f"{case} (unperturbed)", sc.model_copy(update={"perturbations": []}))
    write_figures(results, out)
    found = findings(results, baselines)
    use_mujoco = experiment and mujoco_available()
    skipped = skipped_parts(experiment, use_mujoco)
    with atomic_path(out / "findings.json") as tmp:
        tmp.write_text(json.dumps(findings_document(found, skipped), indent=2, default=float) + "\n")
    report = None
    if experiment:
        report = run_experiment(out / "experiment-epuck", simulate_case=simulate_case, mujoco=use_mujoco)
    return PaperRun(results, found, report, skipped)


__all__ = [
    "BASELINES",
    "CASES",
    "FIGURES",
    "FINDINGS_VERSION",
    "PEAK_END_FRACTION",
    "SHARE_MIN",
    "Finding",
    "PaperRun",
    "Skipped",
    "compare_finding",
    "converge_finding",
    "decay_finding",
    "findings",
    "findings_document",
    "larger_finding",
    "peak_window",
    "react_finding",
    "run_paper",
    "scenario",
    "scenario_dir",
    "section4",
    "section5",
    "share_larger",
    "skipped_parts",
    "write_figures",
]
