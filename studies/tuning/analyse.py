"""The study's check on the robots: the base, the paper's and the tuned gains on the e-puck, not only on
the ideal loop the tuner simulates.

For each problem (tune-triangle.yaml, tune-hexagon.yaml) and each set of gains -- the base scenario's
(Table 1 scaled for the triangle, Table 3 for the hexagon), Table 3 (the paper's e-puck gains, Section 5)
and the tuned ones (results-*/tuned.yaml) -- it measures, in every case of the tuning:

* ideal: the loop the tuner optimised (vsform.engine, RK4 0.01 s): the recovery time of the tuning's
  objective, the share of time a wheel would saturate, the fastest wheel relative to its limit, the
  smallest distance between two robots;
* e-puck: the same scenario with the e-puck profile in the loop (vsform.simulate: the law every 0.01 s,
  zero-order hold, each wheel limited to 1000 steps/s by the `scale` rule -- both wheels scaled, the
  curvature kept -- and quantised to whole steps/s): the same recovery time and distance.

    python studies/tuning/analyse.py      # after the two tunings (README.md)

Writes results.md and figure.png (I(t) on the e-puck for each set of gains).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import yaml

from vsform.config.load import scenario_from_dict
from vsform.config.overrides import apply_overrides
from vsform.engine import run as engine_run
from vsform.sim.run import simulate
from vsform.tune import Signals, load_tuning, term_value, wheel_measure
from vsform.tune.objective import min_distance

HERE = Path(__file__).resolve().parent
TABLE3 = ["defaults.gains={c_x: 1, c_y: 30, c_theta: 0.5}", "graph.coupling={ct_x: 2.5, ct_y: 30, ct_theta: 0.1}"]
EPUCK = ["sample_period=0.01", "defaults.profile=epuck", "actuation={saturation: scale, quantise: true}"]


def table3(data: dict[str, Any]) -> dict[str, Any]:
    """Table 3's gains on every robot and edge (robot- and edge-level gains removed)."""
    d = apply_overrides(data, TABLE3)
    for r in d["robots"]:
        r.pop("gains", None)
    for e in d.get("graph", {}).get("edges", []):
        for k in ("ct_x", "ct_y", "ct_theta"):
            e.pop(k, None)
    return d


def _count(info: dict[str, Any], key: str) -> int | None:
    """A counter of the sampled loop's ``Result.info`` (wherever it keeps it)."""
    for d in (info, info.get("loop") if isinstance(info.get("loop"), dict) else {}):
        if key in d:
            return int(d[key])
    return None


def measure(problem: Any, data: dict[str, Any], label: str) -> list[dict[str, Any]]:
    term = problem.tuning.objective.terms[0]
    wheels = problem.tuning.constraints.wheels
    rows = []
    for case in problem.cases:
        ideal_sc = scenario_from_dict(data, label, list(case.overrides))
        ideal = Signals.of_result(engine_run(ideal_sc, problem.options))
        real_sc = scenario_from_dict(data, label, [*case.overrides, *EPUCK])
        res = simulate(real_sc)
        real = Signals.of_result(res)
        w = wheel_measure(ideal, wheels)
        after = problem.after_of(case, term.after)
        rows.append({
            "gains": label, "case": case.name or "push",
            "ideal_recovery_s": term_value(term, ideal, after), "ideal_saturated_share": w.saturated_share,
            "ideal_peak_wheel_ratio": w.peak_ratio, "ideal_min_distance_m": min_distance(ideal),
            "epuck_recovery_s": term_value(term, real, after), "epuck_min_distance_m": min_distance(real),
            "epuck_commands_saturated": _count(res.info, "commands_saturated"),
            "epuck_commands": _count(res.info, "commands"),
            "_t": real.t, "_I": real.index,
            "recovered": term_value(term, real, after) <= real.t[-1] - after,
        })
        r = rows[-1]
        print(f"{problem.tuning.name:16s} {label:8s} {r['case']:8s} ideal {r['ideal_recovery_s']:7.2f} s "
              f"(sat {100 * w.saturated_share:5.2f} %, peak x{w.peak_ratio:6.2f}, "
              f"dmin {r['ideal_min_distance_m']:.3f} m) | e-puck {r['epuck_recovery_s']:7.2f} s, "
              f"dmin {r['epuck_min_distance_m']:.3f} m", flush=True)
    return rows


def _share(r: dict[str, Any]) -> str:
    n, k = r["epuck_commands"], r["epuck_commands_saturated"]
    return "n/a" if not n or k is None else f"{100 * k / n:.2f} %"


def main() -> None:
    out: list[dict[str, Any]] = []
    for file, results in (("tune-triangle.yaml", "results-triangle"), ("tune-hexagon.yaml", "results-hexagon")):
        problem = load_tuning(HERE / file)
        sets = {"base": problem.base_data, "table3": table3(problem.base_data)}
        tuned = HERE / results / "tuned.yaml"
        if tuned.exists():
            sets["tuned"] = yaml.safe_load(tuned.read_text())
        for label, data in sets.items():
            if label == "table3" and file == "tune-hexagon.yaml":
                continue  # the hexagon's base gains are Table 3's
            for row in measure(problem, data, label):
                row["problem"] = problem.tuning.name
                out.append(row)
    lines = ["| problem | gains | case | ideal: recovery [s] | ideal: wheels saturated | ideal: fastest wheel / limit "
             "| ideal: min distance [m] | e-puck: recovery [s] | e-puck: min distance [m] "
             "| e-puck: commands saturated |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in out:
        lines.append(f"| {r['problem']} | {r['gains']} | {r['case']} | {r['ideal_recovery_s']:.2f} | "
                     f"{100 * r['ideal_saturated_share']:.2f} % | {r['ideal_peak_wheel_ratio']:.2f} | "
                     f"{r['ideal_min_distance_m']:.3f} | {r['epuck_recovery_s']:.2f} | "
                     f"{r['epuck_min_distance_m']:.3f} | {_share(r)} |")
    (HERE / "results.md").write_text("\n".join(lines) + "\n", encoding="utf-8")
    problems = sorted({r["problem"] for r in out})
    fig, axes = plt.subplots(len(problems), 1, figsize=(9, 3.6 * len(problems)), layout="constrained", squeeze=False)
    for ax, name in zip(axes[:, 0], problems, strict=True):
        for k, r in enumerate(x for x in out if x["problem"] == name):
            ax.semilogy(r["_t"], np.maximum(r["_I"], 1e-9), lw=1.1, color=f"C{k}",
                        label=f"{r['gains']}, {r['case']}: " + (f"recovery {r['epuck_recovery_s']:.1f} s"
                                                                 if r["recovered"] else "not recovered"))
        ax.set_title(f"{name}: formation index on the e-puck (wheels limited, steppers)")
        ax.set_ylabel("I(t) [m²]")
        ax.set_xlabel("t [s]")
        ax.set_ylim(1e-6, None)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.savefig(HERE / "figure.png", dpi=110)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
