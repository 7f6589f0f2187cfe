"""The paper's Section-5 experiment, with robots that are not ideal: E-Pucks in the loop.

Sadowska et al. ran the kinematic law (16) on a PC at a fixed rate, with poses from an overhead
camera and wheel commands sent to three E-Pucks over Bluetooth. :func:`run_experiment` reproduces it
three ways, each uncoupled (all c~ = 0) and coupled (Figure 3(a)):

- ``ideal``: continuous control of ideal unicycles (the ``experiment-*`` cases of ``vsform paper``);
- ``sampled``: the same law sampled every 40 ms on measured poses (noise, latency, dropped frames),
  commands through the e-puck's wheels (limits, stepper quantisation) over a lossy, late link, on the
  ideal kinematic plant (10);
- ``mujoco``: the same loop against e-pucks in the MuJoCo physics engine (extra ``[physics]``).

It writes the analogues of Figures 12 and 13 and a table of how far the realistic runs are from the
ideal one (peak I, time to recover, final index), and states the paper's claims as holding or not.

The laboratory numbers (:class:`LabSetup`) are *assumptions*: the paper gives no camera rate, noise,
latency or loss. :func:`mismatch_study` measures the dynamic law (36) on plants whose m, J differ
from the law's model values.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vsform.build import build_system
from vsform.config.load import scenario_from_dict
from vsform.config.profiles import EPUCK
from vsform.config.scenario import Scenario
from vsform.core.metrics import integral, peak, time_below, window_mean
from vsform.io import atomic_path
from vsform.result import Result, first_perturbation, formation_index, tracking_error_norm
from vsform.sim.run import simulate
from vsform.studies.cases import section5
from vsform.studies.findings import decay_finding, larger_finding, peak_window
from vsform.views import plot
from vsform.views.style import GRID_LW, LABELS, series_style

PLANTS = ("ideal", "sampled", "mujoco")
GRAPHS = ("uncoupled", "coupled")


@dataclass(frozen=True)
class LabSetup:
    """The E-Puck laboratory as modelled (assumed values, typical of an overhead-camera lab of 2010).

    Attributes
    ----------
    sample_period : control period, one camera frame per step [s] (25 Hz)
    position_std, heading_std : camera noise [m], [rad] (2 mm, about 1.1 degrees)
    sensing_latency : image grab + processing delay [s]
    drop : probability that a robot is missing from a frame
    command_latency : Bluetooth delay [s]
    loss : probability that a command is lost
    saturation : wheel-limit policy (see :class:`vsform.config.realistic.Actuation`)
    profile : robot profile name (:mod:`vsform.config.profiles`)
    """

    sample_period: float = 0.04
    position_std: float = 0.002
    heading_std: float = 0.02
    sensing_latency: float = 0.06
    drop: float = 0.02
    command_latency: float = 0.03
    loss: float = 0.01
    saturation: str = "scale"
    profile: str = "epuck"

    def keys(self, plant: str) -> dict[str, Any]:
        """The scenario keys of this lab for plant ``"ideal"`` or ``"mujoco"``."""
        return {
            "sample_period": self.sample_period,
            "sensing": {"position_std": self.position_std, "heading_std": self.heading_std,
                        "latency": self.sensing_latency, "drop": self.drop},
            "actuation": {"saturation": self.saturation, "latency": self.command_latency, "loss": self.loss},
            "plant": plant,
        }


def lab_scenario(base: Scenario, lab: LabSetup, plant: str, name: str) -> Scenario:
    """``base`` (an ideal scenario) run in the lab ``lab`` on plant ``"ideal"`` or ``"mujoco"``."""
    d = base.to_dict()
    d.update(lab.keys(plant))
    d["defaults"] = dict(d["defaults"], profile=lab.profile)
    d["name"] = name
    d["description"] = f"{base.description} -- in the loop: {lab}, plant {plant}"
    return scenario_from_dict(d, name)


def experiment_scenarios(lab: LabSetup = LabSetup(), *, mujoco: bool = True) -> dict[str, Scenario]:
    """The cases ``<plant>-<graph>`` of the study, ideal ones from the shipped paper scenarios."""

    out: dict[str, Scenario] = {}
    for graph in GRAPHS:
        base = section5(coupled=graph == "coupled")
        out[f"ideal-{graph}"] = base
        out[f"sampled-{graph}"] = lab_scenario(base, lab, "ideal", f"epuck-sampled-{graph}")
        if mujoco:
            out[f"mujoco-{graph}"] = lab_scenario(base, lab, "mujoco", f"epuck-mujoco-{graph}")
    return out


def mujoco_available() -> bool:
    try:
        import mujoco  # noqa: F401
    except ImportError:
        return False
    return True


# ---------------------------------------------------------------------------------------------- metrics
def case_metrics(r: Result, ideal: Result) -> dict[str, Any]:
    """The table row of one run: index (43) before/after the perturbation, recovery, distance from
    ``ideal`` (the ideal run with the same graph), link and wheel statistics."""
    t_p, moved = first_perturbation(r)
    t_end = float(r.t[-1])
    index = formation_index(r)
    t_peak, i_peak = peak(r.t, index, t_p)
    err = tracking_error_norm(r)
    others = [i for i in range(r.n_robots) if i != moved]
    dist = np.linalg.norm(r.pose[..., :2] - ideal.pose[..., :2], axis=-1)
    info = r.info or {}
    row: dict[str, Any] = {
        "I_before": window_mean(r.t, index, t_p - 5.0, t_p),
        "I_peak": i_peak,
        "t_peak_after_perturbation_s": t_peak - t_p,
        "time_to_5pct_s": time_below(r.t, index, 0.05, t_p),
        "time_to_1pct_s": time_below(r.t, index, 0.01, t_p),
        "I_final": window_mean(r.t, index, t_end - 5.0, t_end + 1e-9),
        "integral_I_before": integral(r.t, index, -np.inf, t_p, include_until=False),
        "integral_I_after": integral(r.t, index, t_p),
        "neighbours_max_error_after_m": peak(r.t, err[:, others].max(axis=1), t_p)[1],
        "neighbours_error_before_m": window_mean(r.t, err, t_p - 5.0, t_p, columns=others),
        "rms_distance_from_ideal_m": float(np.sqrt(np.mean(dist**2))),
        "max_distance_from_ideal_m": float(dist.max()),
    }
    if info.get("loop") == "sampled":
        row["commands_saturated_pct"] = 100.0 * info["commands_saturated"] / max(1, info["commands"])
        row["frames_dropped_pct"] = 100.0 * info["frames_dropped"] / max(1, info["frames"])
        row["commands_lost_pct"] = 100.0 * info["commands_lost"] / max(1, info["commands"])
    return row


@dataclass(frozen=True)
class Claim:
    """A claim of the paper (or an observation of ours), the numbers measured, and whether it holds."""

    id: str
    claim: str
    measured: dict[str, float]
    holds: bool | None  # None: an observation, not a claim to check


@dataclass(frozen=True)
class ExperimentReport:
    """What :func:`run_experiment` measured: the table rows by case, the claims, the files written."""

    lab: LabSetup
    rows: dict[str, dict[str, Any]]
    claims: list[Claim]
    files: list[str] = field(default_factory=list)
    conclusions: list[str] = field(default_factory=list)

    def markdown(self) -> str:
        """The table and the claims as Markdown."""
        cols = [("I_before", "I before (25-30 s) [m²]"), ("I_peak", "peak I [m²]"),
                ("time_to_5pct_s", "to 5 % of peak [s]"), ("time_to_1pct_s", "to 1 % [s]"),
                ("I_final", "final I (55-60 s) [m²]"), ("rms_distance_from_ideal_m", "RMS dist. from ideal [m]"),
                ("commands_saturated_pct", "saturated [%]")]
        lines = ["# Section-5 experiment with E-Pucks in the loop", "",
                 f"Lab (assumed, not from the paper): `{self.lab}`", "",
                 "| case | " + " | ".join(c[1] for c in cols) + " |",
                 "|---|" + "---|" * len(cols)]
        for case, row in self.rows.items():
            cells = []
            for key, _ in cols:
                v = row.get(key)
                cells.append("" if v is None else f"{v:.3g}" if isinstance(v, float) else str(v))
            lines.append(f"| {case} | " + " | ".join(cells) + " |")
        if self.conclusions:
            lines += ["", "## Conclusions", ""] + [f"- {c}" for c in self.conclusions]
        lines += ["", "## Claims and observations", ""]
        for c in self.claims:
            verdict = "observation" if c.holds is None else ("holds" if c.holds else "DOES NOT HOLD")
            nums = ", ".join(f"{k} = {v:.3g}" for k, v in c.measured.items())
            lines.append(f"- **{c.id}** ({verdict}): {c.claim}. {nums}")
        return "\n".join(lines) + "\n"


def conclusions(rows: dict[str, dict[str, Any]], claims: list[Claim]) -> list[str]:
    """Plain sentences drawn from the numbers (nothing here is tuned: each follows from ``rows``)."""
    out = []
    verdict = {c.id: c.holds for c in claims if c.holds is not None}
    plants = [p for p in PLANTS if f"{p}-coupled" in rows]
    for kind in ("recovery", "smaller I", "neighbours react"):
        held = [p for p in plants if verdict.get(f"{p}: {kind}")]
        if len(held) == len(plants):
            out.append(f"'{kind}' holds on every plant ({', '.join(plants)}).")
        elif not held:
            out.append(f"'{kind}' holds on no plant, the ideal one included: the realistic loop is not the cause.")
        else:
            out.append(f"'{kind}' holds on {', '.join(held)} only.")
    real = [c for c in rows if not c.startswith("ideal")]
    if real:
        floor = [rows[c]["I_final"] for c in real]
        ideal_floor = [rows[f"ideal-{g}"]["I_final"] for g in GRAPHS]
        side = [float(np.sqrt(f / 6.0)) for f in floor]  # I = 6 e^2 when each of the 6 ordered pairs is off by e
        out.append(
            f"Camera noise and latency leave a floor under I: final I {min(floor):.2g}-{max(floor):.2g} m² "
            f"(side lengths off by about {1e3 * min(side):.1f}-{1e3 * max(side):.1f} mm) against "
            f"{min(ideal_floor):.2g}-{max(ideal_floor):.2g} m² for ideal robots."
        )
        sat = [rows[c].get("commands_saturated_pct", 0.0) for c in real]
        peaks = ", ".join(f"{c} {rows[c]['I_peak']:.2g}" for c in real)
        ideal_peaks = ", ".join(f"ideal-{g} {rows[f'ideal-{g}']['I_peak']:.2g}" for g in GRAPHS)
        out.append(
            f"The e-puck's wheel limit (0.129 m/s) binds in {min(sat):.0f}-{max(sat):.0f} % of the commands; it caps "
            f"how fast robots move after the kick, and with it the peak of I ({peaks}; {ideal_peaks} m²)."
        )
        rec = ", ".join(f"{c} {rows[c]['time_to_5pct_s']:.3g} s" for c in real)
        ideal_rec = ", ".join(f"ideal-{g} {rows[f'ideal-{g}']['time_to_5pct_s']:.3g} s" for g in GRAPHS)
        out.append(f"Recovery to 5 % of the peak takes {rec} ({ideal_rec}).")
    for g in GRAPHS:
        if f"mujoco-{g}" in rows and "rms_distance_from_sampled_m" in rows[f"mujoco-{g}"]:
            out.append(
                f"MuJoCo e-pucks ({g}) stay within {rows[f'mujoco-{g}']['rms_distance_from_sampled_m'] * 1e3:.1f} mm "
                f"RMS of the ideal plant driven by the same loop: at these speeds the physics adds little "
                "beyond what sampling, wheels and sensing already do."
            )
    return out


def experiment_claims(rows: dict[str, dict[str, Any]], results: dict[str, Result]) -> list[Claim]:
    """The paper's Section-5 claims, checked on every plant by the criteria of :mod:`vsform.paper` (F15),
    and what the realistic loop costs.

    "smaller I": pointwise, the coupled index below the uncoupled one on at least
    :data:`vsform.studies.findings.SHARE_MIN` of the samples before the perturbation and after the perturbation-peak
    window (:func:`vsform.studies.findings.peak_window`); "recovery": faster decay on both of
    :func:`vsform.studies.findings.decay_finding`'s measures (time to 5 % of the peak and fitted rate)."""

    claims = []
    plants = [p for p in PLANTS if f"{p}-coupled" in rows]
    names = ("coupled", "uncoupled")
    for p in plants:
        c, u = rows[f"{p}-coupled"], rows[f"{p}-uncoupled"]
        rc, ru = results[f"{p}-coupled"], results[f"{p}-uncoupled"]
        t = rc.t
        i_c, i_u = formation_index(rc), formation_index(ru)
        t_p, _ = first_perturbation(rc)
        rec = decay_finding(f"{p}: recovery", "", "", t, i_c, i_u, (t_p, float(t[-1])), names)
        claims.append(Claim(f"{p}: recovery", f"{p}: after the perturbation I decays faster with coupling (Fig. 13; "
                            "time to 5 % of the peak and fitted rate must agree)", rec.measured, rec.holds))
        _, t_back = peak_window(t, i_c, i_u, t_p)
        before = larger_finding("", "", "", t, i_c, i_u, (0.0, t_p), names)
        after = larger_finding("", "", "", t, i_c, i_u, (t_back, np.inf), names)
        key = "share_of_samples_I_uncoupled_above_coupled"
        claims.append(Claim(f"{p}: smaller I", f"{p}: apart from the perturbation peak, I is smaller with coupling "
                            "(Fig. 13): share of samples, before the perturbation and after the peak window, at "
                            "least 0.8",
                            {"share_before": before.measured[key], "share_after": after.measured[key],
                             "peak_window_end_s": t_back,
                             "integral_before_coupled": c["integral_I_before"],
                             "integral_before_uncoupled": u["integral_I_before"]},
                            bool(before.holds and after.holds)))
        claims.append(Claim(f"{p}: neighbours react", f"{p}: the perturbed robot's neighbours leave their "
                            "trajectories with coupling, not without (Fig. 12)",
                            {"max_error_after_coupled_m": c["neighbours_max_error_after_m"],
                             "max_error_after_uncoupled_m": u["neighbours_max_error_after_m"],
                             "error_before_uncoupled_m": u["neighbours_error_before_m"]},
                            bool(c["neighbours_max_error_after_m"] > 5.0 * u["neighbours_max_error_after_m"])))
    for p in plants:
        if p == "ideal":
            continue
        for g in GRAPHS:
            r, i = rows[f"{p}-{g}"], rows[f"ideal-{g}"]
            claims.append(Claim(
                f"{p}-{g}: cost", f"{p}, {g}: the index against the ideal run (noise floor, peak, recovery)",
                {"I_final": r["I_final"], "I_final_ideal": i["I_final"], "I_peak": r["I_peak"],
                 "I_peak_ideal": i["I_peak"], "time_to_5pct_s": r["time_to_5pct_s"],
                 "time_to_5pct_ideal_s": i["time_to_5pct_s"],
                 "rms_distance_from_ideal_m": r["rms_distance_from_ideal_m"],
                 "commands_saturated_pct": r.get("commands_saturated_pct", float("nan"))},
                None))
    return claims


# ---------------------------------------------------------------------------------------------- figures
def write_figures(results: dict[str, Result], out: Path) -> list[Path]:
    """The analogues of Figure 12 (paths) and Figure 13 (index) for every plant of ``results``."""
    import matplotlib.pyplot as plt


    plants = [p for p in PLANTS if f"{p}-coupled" in results]
    t_p, _ = first_perturbation(results[f"{plants[0]}-coupled"])
    fig = plot.paths_grid_figure({p: {g: results[f"{p}-{g}"] for g in GRAPHS} for p in plants},
                                 shapes_at=(0.0, t_p - 0.1, t_p, t_p + 10.0),
                                 title="Figure 12 analogue: paths of the experiment, ideal vs realistic loop")
    paths = [plot.save_figure(fig, out / "fig12-epuck-paths.png")]
    fig, axes = plt.subplots(2, len(plants), figsize=(4.6 * len(plants), 6.6), squeeze=False, sharex=True,
                             layout="constrained")
    for col, p in enumerate(plants):
        for row, scale in enumerate(("linear", "log")):
            ax = axes[row, col]
            for k, g in enumerate(GRAPHS):
                r = results[f"{p}-{g}"]
                color, ls = series_style(k)  # compared runs: the series' styles, never a robot's colour
                ax.plot(r.t, formation_index(r), lw=1.0, color=color, ls=ls, label=g)
            ax.set_yscale(scale)
            ax.grid(True, lw=GRID_LW)
            if row == 0:
                ax.set_title(p)
            else:
                ax.set_xlabel(LABELS["t"])
            if col == 0:
                ax.set_ylabel(LABELS["I"] + (" (log scale)" if scale == "log" else ""))
                ax.legend(fontsize=8, frameon=False)
    fig.suptitle("Figure 13 analogue: formation index (43), uncoupled vs coupled")
    paths.append(plot.save_figure(fig, out / "fig13-epuck-index.png"))
    return paths


# ------------------------------------------------------------------------------------------------ study
def run_experiment(
    out: str | Path = "paper-results/experiment-epuck",
    *,
    lab: LabSetup = LabSetup(),
    mujoco: bool | None = None,
    simulate_case: Callable[[str, Scenario], Result] | None = None,
    mismatch: bool = True,
) -> ExperimentReport:
    """Run the Section-5 experiment ideal / sampled / MuJoCo, uncoupled / coupled, and write into ``out``:
    ``<case>/{trajectory,index}.csv``, ``<case>/result.nc``, ``<case>/scenario.yaml`` (re-running it
    reproduces the run), ``fig12-epuck-paths.png``, ``fig13-epuck-index.png``, ``experiment.json`` and
    ``experiment.md`` (the table and the claims).

    Parameters
    ----------
    out : output directory
    lab : the laboratory's assumed numbers
    mujoco : include the MuJoCo plant (default: when mujoco is installed)
    simulate_case : ``simulate_case(name, scenario)`` runs one case (default :func:`vsform.sim.integrate.simulate`)
    mismatch : also run :func:`mismatch_study` into ``out`` (``mismatch.{json,md}``, ``mismatch-errors.png``)
    """

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    use_mujoco = mujoco_available() if mujoco is None else mujoco
    run = simulate_case or (lambda name, sc: simulate(sc))
    results: dict[str, Result] = {}
    for case, sc in experiment_scenarios(lab, mujoco=use_mujoco).items():
        r = run(case, sc)
        results[case] = r
        r.write_csv(out / case)
        r.save(out / case / "result.nc")
        with atomic_path(out / case / "scenario.yaml") as tmp:
            tmp.write_text(sc.to_yaml(), encoding="utf-8")
    rows = {case: case_metrics(r, results[f"ideal-{case.split('-')[1]}"]) for case, r in results.items()}
    for g in GRAPHS:
        if f"mujoco-{g}" in results:
            dist = np.linalg.norm(results[f"mujoco-{g}"].pose[..., :2] - results[f"sampled-{g}"].pose[..., :2], axis=-1)
            rows[f"mujoco-{g}"]["rms_distance_from_sampled_m"] = float(np.sqrt(np.mean(dist**2)))
    claims = experiment_claims(rows, results)
    files = [str(p) for p in write_figures(results, out)]
    report = ExperimentReport(lab, rows, claims, files, conclusions(rows, claims))
    with atomic_path(out / "experiment.json") as tmp:
        tmp.write_text(json.dumps({"lab": asdict(lab), "rows": rows, "claims": [asdict(c) for c in claims],
                                   "conclusions": report.conclusions}, indent=2, default=float) + "\n")
    with atomic_path(out / "experiment.md") as tmp:
        tmp.write_text(report.markdown(), encoding="utf-8")
    files += [str(out / "experiment.json"), str(out / "experiment.md")]
    if mismatch:
        mismatch_study(out)
        files += [str(out / f) for f in ("mismatch.json", "mismatch.md", "mismatch-errors.png")]
    return ExperimentReport(lab, rows, claims, files, report.conclusions)


# ------------------------------------------------------------------------------------- model mismatch
def aligned_dynamic_scenario(base: Scenario, mass: float, inertia: float, gains: tuple[float, float, float],
                             duration: float) -> Scenario:
    """``base`` with the dynamic law (36), model values ``mass``, ``inertia``, gains (c^vx, c^vv, c^omega),
    every robot starting exactly on its desired trajectory (pose and (v_d, omega_d)), no perturbation:
    with a matched plant the errors (14) stay zero, so whatever appears is the mismatch's doing."""

    d = base.to_dict()
    d.update(law="dynamic", duration=duration, perturbations=[], tracking_only=False,
             integrator={"method": "LSODA", "rtol": 1e-9, "atol": 1e-11})  # errors from 0: a tight atol
    d["defaults"] = dict(d["defaults"], mass=mass, inertia=inertia,
                         gains=dict(d["defaults"]["gains"], c_vx=gains[0], c_vv=gains[1], c_omega=gains[2]))
    sc = scenario_from_dict(d, "mismatch")
    des = build_system(sc).formation.desired(np.array([0.0]))
    for i, r in enumerate(d["robots"]):
        r["pose"] = [float(des.x[0, i]), float(des.y[0, i]), float(des.theta[0, i])]
        r["velocity"] = [float(des.v[0, i]), float(des.omega[0, i])]
    return scenario_from_dict(d, "mismatch")


def mismatch_study(
    out: str | Path | None = None,
    *,
    ratios: tuple[float, ...] = (0.5, 0.8, 1.0, 1.25, 2.0),
    alone: tuple[float, ...] = (0.5, 2.0),
    duration: float = 30.0,
) -> dict[str, dict[str, float]]:
    """The dynamic law (36) with the e-puck's m, J as model values on plants with m_true = rho m,
    J_true = rho J (both for every rho of ``ratios``, each alone for those of ``alone``): Section-5
    trajectory and coupled graph, aligned start
    (:func:`aligned_dynamic_scenario`), gains c^vx = c^vv = c^omega = 15 (Table 2's, the paper ran no
    dynamic experiment). Continuous control on the ideal plant (29), so only the mismatch acts.

    Returns ``{"<what>-<rho>": {max tracking error [m], mean I over the last 10 s [m^2], max |ve|}}``;
    with ``out`` also writes ``mismatch.json``, ``mismatch.md`` and ``mismatch-errors.png`` there.
    """

    base = aligned_dynamic_scenario(section5(True), EPUCK.mass, EPUCK.inertia, (15.0, 15.0, 15.0), duration)
    d = base.to_dict()
    rows: dict[str, dict[str, float]] = {}
    runs: dict[str, Result] = {}
    for what in ("both", "mass", "inertia"):
        for rho in ratios:
            if what != "both" and (rho == 1.0 or rho not in alone):
                continue
            plant: dict[str, float] = {}
            if what in ("both", "mass"):
                plant["mass"] = rho * EPUCK.mass
            if what in ("both", "inertia"):
                plant["inertia"] = rho * EPUCK.inertia
            key = f"{what}-{rho:g}"
            r = simulate(scenario_from_dict(dict(d, plant=plant), key))
            runs[key] = r
            index = formation_index(r)
            ve = r.velocity_error if r.velocity_error is not None else np.zeros((r.n_t, r.n_robots, 2))
            rows[key] = {
                "rho": rho,
                "max_tracking_error_m": float(tracking_error_norm(r).max()),
                "mean_I_last_10s": window_mean(r.t, index, r.t[-1] - 10.0, r.t[-1] + 1e-9),
                "max_abs_ve": float(np.abs(ve[..., 0]).max()),
                "max_abs_omegae": float(np.abs(ve[..., 1]).max()),
            }
    if out is not None:
        import matplotlib.pyplot as plt


        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        with atomic_path(out / "mismatch.json") as tmp:
            tmp.write_text(json.dumps(rows, indent=2) + "\n")
        lines = ["# Dynamic law (36) with plant m, J differing from the model", "",
                 "e-puck model values m = 0.16 kg, J = 9.8e-5 kg m²; true values rho times those; aligned start.", "",
                 "| plant | rho | max tracking error [m] | mean I last 10 s [m²] | max abs ve [m/s] "
                 "| max abs omegae [rad/s] |",
                 "|---|---|---|---|---|---|"]
        for key, row in rows.items():
            lines.append(f"| {key.split('-')[0]} | {row['rho']:g} | {row['max_tracking_error_m']:.3g} | "
                         f"{row['mean_I_last_10s']:.3g} | {row['max_abs_ve']:.3g} | {row['max_abs_omegae']:.3g} |")
        with atomic_path(out / "mismatch.md") as tmp:
            tmp.write_text("\n".join(lines) + "\n", encoding="utf-8")
        fig, ax = plt.subplots(figsize=(7.0, 3.8))
        for k, (key, r) in enumerate((k, r) for k, r in runs.items() if k.startswith("both")):
            ax.plot(r.t, tracking_error_norm(r).max(axis=1), color=f"C{k}", lw=1.0, label=f"rho = {key.split('-')[1]}")
        ax.set_yscale("symlog", linthresh=1e-6)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("max_i ‖(xe, ye)‖ [m]")
        ax.set_title("dynamic law (36), plant m, J = rho x model")
        ax.grid(True, lw=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        plot.save_figure(fig, out / "mismatch-errors.png")
    return rows
