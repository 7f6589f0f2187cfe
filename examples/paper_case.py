"""The paper's kinematic case in a few lines: check Theorem 3.1, simulate, measure the index (43), plot.

Run: ``python examples/paper_case.py [OUT_DIR]`` (default ``example-output/paper-case``).
"""

from __future__ import annotations

import sys
from pathlib import Path

import vsform
from vsform.views.plot import index_figure, paths_figure, save_figure


def main(out: str = "example-output/paper-case", duration: float = 300.0) -> dict[str, float]:
    """Simulate Section 4's kinematic law with the connected graph (Fig. 3(b)) and the disconnected one,
    write the paths and I(t) figures, and return the index at a few moments."""
    out_dir = Path(out)
    results = {}
    for graph in ("connected", "disconnected"):
        sc = vsform.paper.section4(law="kinematic", graph=graph)
        if duration < sc.duration:  # a shorter run for a quick look (the perturbation is at 200 s)
            sc = vsform.scenario_from_dict({**sc.to_dict(), "duration": duration,
                                            "perturbations": []}, f"section 4, {graph}, shortened")
        report = vsform.check(sc)
        print(f"{graph}: Theorem {report.theorem} conditions {'hold' if report.ok else 'are violated'}")
        results[graph] = vsform.simulate(sc)
    save_figure(paths_figure(results["connected"], title="kinematic law, connected graph"), out_dir / "paths.png")
    save_figure(index_figure(results, title="formation index (43)", log=True), out_dir / "index.png")
    summary = {}
    for graph, res in results.items():
        index = vsform.formation_index(res)
        summary[f"I_peak_{graph}"] = float(index.max())
        summary[f"I_final_{graph}"] = float(index[-1])
        print(f"{graph:>12}: I peak {index.max():.3g} m^2, final {index[-1]:.3g} m^2")
    print(f"figures in {out_dir}/")
    return summary


if __name__ == "__main__":
    main(*sys.argv[1:2])
