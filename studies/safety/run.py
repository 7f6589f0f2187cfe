"""The safety study: the paper's triangle and a hexagon, with and without the barrier-certificate filter,
over a perfect and an imperfect network. Writes results.csv, results.md and figure.png beside this file.

    MPLBACKEND=Agg .venv/bin/python studies/safety/run.py          # ~2-4 min on 2 shared cores

Each run: the formation of ``triangle.yaml`` (the paper's Section-4 start: the robots cross the
formation at up to hundreds of m/s) or ``hexagon.yaml`` (robots in formation; one thrown across it at
t = 5 s, driving back through its neighbours' paths), 30 s, the law every 10 ms. Filters:

- ``none``: the paper's law, inputs unbounded;
- ``limits``: the filter with a negligible distance (1 mm): only the speed limits (|v| <= 40 m/s,
  |omega| <= 10 rad/s) act -- what the limits alone cost;
- ``centralized``: one programme for all robots (safety distance 6 m), from the camera's poses;
- ``decentralized``: each robot its own programme, half of each pairwise constraint, from the poses its
  neighbours broadcast over the network (every robot hears every other: a pose channel per ordered
  pair), the margin grown by 40.2 m/s x the pose's age.

Networks: ``ideal`` (no ``network``), ``delay`` (0.1 s on every link), ``delay+loss`` (0.1 s and 30 %
Bernoulli loss); timeout 0.5 s, drop_both. Metrics: least distance between robot centres, episodes of
violation of the 6 m, the share of control instants at which the filter changed a command, and the
cost in formation quality: the integral of I(t) (43) over the run and I's peak after the first second,
relative to the unfiltered run on the same network.
"""

from __future__ import annotations

import csv
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")

import numpy as np

from vsform.config.load import load_scenario, scenario_from_dict
from vsform.core.metrics import integral, peak
from vsform.core.safety import safety_distances, safety_metrics
from vsform.result import formation_index
from vsform.sim.run import simulate

HERE = Path(__file__).resolve().parent
DISTANCE = 6.0
LIMITS = {"max_speed": 40.0, "max_turn_rate": 10.0, "gain": 50.0}
FILTERS = {
    "none": None,
    "limits": {"distance": 1e-3, **LIMITS},
    "centralized": {"distance": DISTANCE, **LIMITS},
    "decentralized": {"distance": DISTANCE, "mode": "decentralized", **LIMITS},
}
NETWORKS = {"ideal": None, "delay": {"delay": 0.1, "timeout": 0.5},
            "delay+loss": {"delay": 0.1, "loss": 0.3, "timeout": 0.5}}
FORMATIONS = ("triangle", "hexagon")
AFTER = 1.0  # [s] the peak of I after the first second (the triangle starts far off its shape)


def run(formation: str, net: str, filt: str) -> tuple[dict[str, object], object]:
    base = load_scenario(HERE / f"{formation}.yaml").to_dict()
    data = {**base, "network": NETWORKS[net], "safety": FILTERS[filt]}
    t0 = time.perf_counter()
    r = simulate(scenario_from_dict(data, f"{formation}/{net}/{filt}"))
    wall = time.perf_counter() - t0
    index = formation_index(r)
    m = safety_metrics(r.t, r.pose, (), None, DISTANCE, None)
    rep = r.info.get("safety") or {}
    row = {"formation": formation, "network": net, "filter": filt,
           "min_distance_m": m.min_distance, "violations": m.violations,
           "violation_s": m.violation_samples * float(r.t[1] - r.t[0]),
           "active_share": rep.get("active_share", 0.0), "mean_change_m_s": rep.get("mean_change", 0.0),
           "slack_instants": rep.get("slack_instants", 0),
           "I_integral": integral(r.t, index), "I_peak": peak(r.t, index, after=AFTER)[1],
           "I_final": float(index[-1]), "wall_s": wall}
    return row, r


def main() -> int:
    rows, keep = [], {}
    for formation in FORMATIONS:
        for net in NETWORKS:
            for filt in FILTERS:
                row, r = run(formation, net, filt)
                rows.append(row)
                if net == "delay+loss":
                    keep[(formation, filt)] = r
                print(f"{formation:8s} {net:10s} {filt:13s} min {row['min_distance_m']:7.3f} m  violations "
                      f"{row['violations']:3d}  active {row['active_share']:.3f}  "
                      f"int I {row['I_integral']:9.1f}  ({row['wall_s']:.1f} s)", flush=True)
    free = {(r["formation"], r["network"]): r["I_integral"] for r in rows if r["filter"] == "none"}
    for r in rows:
        r["I_cost"] = r["I_integral"] / free[(r["formation"], r["network"])]
    with (HERE / "results.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    lines = ["| formation | network | filter | least distance [m] | violations of 6 m (episodes) | time below 6 m [s] | "
             "filter active | ∫ I dt [m² s] | × unfiltered | peak I after 1 s [m²] | slack instants |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['formation']} | {r['network']} | {r['filter']} | {r['min_distance_m']:.2f} | "
                     f"{r['violations']} | {r['violation_s']:.2f} | {100 * r['active_share']:.1f} % | "
                     f"{r['I_integral']:.0f} | {r['I_cost']:.2f} | {r['I_peak']:.0f} | {r['slack_instants']} |")
    (HERE / "results.md").write_text("\n".join(lines) + "\n", encoding="utf-8")
    figure(keep)
    return 0


def figure(keep: dict) -> None:
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(12, 7), sharex=True)
    colours = {"none": "k", "limits": "#7f7f7f", "centralized": "#1f77b4", "decentralized": "#d62728"}
    for col, formation in enumerate(FORMATIONS):
        ax_d, ax_i = axes[0, col], axes[1, col]
        for filt, c in colours.items():
            r = keep[(formation, filt)]
            d, _ = safety_distances(r.pose, ())
            ax_d.plot(r.t, d.min(axis=1), color=c, lw=1, label=filt)
            ax_i.semilogy(r.t, np.maximum(formation_index(r), 1e-6), color=c, lw=1, label=filt)
        ax_d.axhline(DISTANCE, color="#d62728", ls="--", lw=0.8)
        ax_d.set_ylim(0, 25)
        ax_d.set_title(f"{formation}, delay 0.1 s + loss 30 %")
        ax_d.set_ylabel("least distance between robots [m]")
        ax_i.set_ylabel("I(t) (43) [m²]")
        ax_i.set_xlabel("t [s]")
        ax_d.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(HERE / "figure.png", dpi=100)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
