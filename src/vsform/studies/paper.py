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
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from vsform.config.scenario import Scenario
from vsform.io import atomic_path
from vsform.result import Result, first_perturbation
from vsform.sim.run import simulate
from vsform.studies.cases import CASES, scenario, scenario_dir, section4, section5
from vsform.studies.experiment import run_experiment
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




def write_figures(results: dict[str, Result], out: Path) -> list[Path]:
    """The analogues of Figures 5-10 and 12-13 as PNG files in ``out``."""

    paths = []
    for law, (fc, fd, fi) in {"kinematic": ("05", "06", "07"), "dynamic": ("08", "09", "10")}.items():
        conn, disc = results[f"{law}-connected"], results[f"{law}-disconnected"]
        t_p, _ = first_perturbation(conn)
        for key, r, num in ((f"{law}-connected", conn, fc), (f"{law}-disconnected", disc, fd)):
            fig = plot.paths_figure(r, zoom=(t_p - 5.0, t_p + 25.0), title=FIGURES[f"fig{num}-{key}-paths.png"],
                                    shapes_at=(0.0, t_p - 0.1, t_p, t_p + 10.0))
            paths.append(plot.save_figure(fig, out / f"fig{num}-{key}-paths.png"))
        fig = plot.index_figure({"disconnected": disc, "connected": conn}, title=FIGURES[f"fig{fi}-{law}-index.png"])
        paths.append(plot.save_figure(fig, out / f"fig{fi}-{law}-index.png"))
    ec, eu = results["experiment-coupled"], results["experiment-uncoupled"]
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.8))
    plot.draw_paths(eu, axes[0], shapes_at=(0.0, 29.9, 30.0, 40.0))
    axes[0].set_title("(a) uncoupled")
    plot.draw_paths(ec, axes[1], shapes_at=(0.0, 29.9, 30.0, 40.0), legend=False)
    axes[1].set_title("(b) coupled (Figure 3(a))")
    fig.suptitle(FIGURES["fig12-experiment-paths.png"])
    fig.tight_layout()
    paths.append(plot.save_figure(fig, out / "fig12-experiment-paths.png"))
    fig = plot.index_figure({"uncoupled": eu, "coupled": ec}, title=FIGURES["fig13-experiment-index.png"])
    paths.append(plot.save_figure(fig, out / "fig13-experiment-index.png"))
    return paths


@dataclass(frozen=True)
class PaperRun:
    """What :func:`run_paper` produced: the six ideal results, the findings and the E-Puck study."""

    results: dict[str, Result]
    findings: list[Finding]
    experiment: Any = None  # vsform.studies.experiment.ExperimentReport, or None when not run


def run_paper(
    out: str | Path = "paper-results",
    *,
    simulate_case: Callable[[str, Scenario], Result] | None = None,
    experiment: bool = True,
) -> PaperRun:
    """Run the six cases, write ``out/<case>/{trajectory,index}.csv`` and ``result.nc``, the figures and
    ``out/findings.json``; then (``experiment``) the Section-5 experiment with E-Puck robots in the loop
    (sampled control, camera noise and latency, wheel limits and quantisation, ideal plant and MuJoCo)
    into ``out/experiment-epuck`` (see :func:`vsform.studies.experiment.run_experiment`).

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
    with atomic_path(out / "findings.json") as tmp:
        tmp.write_text(json.dumps([asdict(f) for f in found], indent=2, default=float) + "\n")
    report = None
    if experiment:

        report = run_experiment(out / "experiment-epuck", simulate_case=simulate_case)
    return PaperRun(results, found, report)


__all__ = [
    "BASELINES",
    "CASES",
    "FIGURES",
    "Finding",
    "PEAK_END_FRACTION",
    "PaperRun",
    "SHARE_MIN",
    "compare_finding",
    "converge_finding",
    "decay_finding",
    "findings",
    "larger_finding",
    "peak_window",
    "react_finding",
    "run_paper",
    "scenario",
    "scenario_dir",
    "section4",
    "section5",
    "share_larger",
    "write_figures",
]
