"""The tuning file of ``vsform tune`` (pydantic schemas: data and validation only).

A tuning file names a base scenario, the gains that are free (per robot, per edge, or tied) with their
bounds, an objective over a set of disturbance cases, the constraints, and the search's settings.
What each key means: docs/tune.md; how the file is read against its base scenario (robot and edge
references, the Theorem-3.1/3.2 region, the engine's step): :mod:`vsform.tune.spec`.

The bounds of a gain must lie inside the region where Theorem 3.1 (kinematic law) or 3.2 (dynamic law)
holds, so that no candidate the search proposes can violate it: c^x, c^theta, the couplings c~ and the
dynamic gains c^vx, c^vv, c^omega strictly positive; c^y > -1 (Remark 4). A coupling is one value per
undirected edge, so C^x, C^y, C^theta stay symmetric, as the theorems require.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BeforeValidator, Field, ValidationInfo, field_validator, model_validator
from pydantic_core import PydanticCustomError

from vsform.config.model import Model
from vsform.config.profiles import RobotProfile
from vsform.config.scenario import Int, Real, RobotRef
from vsform.errors import short_repr

ROBOT_GAINS = ("c_x", "c_y", "c_theta", "c_vx", "c_vv", "c_omega")
"""Per-robot gains of Eq. (16) (c^x, c^y, c^theta) and Eq. (36) (c^vx, c^vv, c^omega)."""
EDGE_GAINS = ("ct_x", "ct_y", "ct_theta")
"""Per-edge coupling gains c~^x, c~^y, c~^theta of Eq. (16) (one value per undirected edge)."""
DYNAMIC_GAINS = ("c_vx", "c_vv", "c_omega")
"""The gains only the dynamic law (36) has."""
GainName = Literal["c_x", "c_y", "c_theta", "c_vx", "c_vv", "c_omega", "ct_x", "ct_y", "ct_theta"]

THEOREM_LOWER = {name: 0.0 for name in (*ROBOT_GAINS, *EDGE_GAINS)} | {"c_y": -1.0}
"""Each gain's bound from Theorems 3.1/3.2: the gain must be > this (c^y > -1 by Remark 4, the others > 0)."""


_Spec = Model


class FreeGain(_Spec):
    """One gain the search may change: on which robots (or edges), tied or not, within which bounds."""

    gain: GainName = Field(description="the gain: c_x, c_y, c_theta, c_vx, c_vv, c_omega (per robot) or ct_x, "
                           "ct_y, ct_theta (per edge)")
    robots: Literal["all"] | list[RobotRef] = Field(
        "all", description="per-robot gains: the robots (1-based numbers or names) whose gain is free, or all")
    edges: Literal["all"] | list[tuple[RobotRef, RobotRef]] = Field(
        "all", description="coupling gains: the edges of the base scenario's graph (pairs of robots) whose gain "
        "is free, or all")
    tie: Literal["none", "all"] = Field(
        "none", description="none: one free value per robot (per edge); all: one value shared by all of them "
        "('all c_x equal')")
    bounds: tuple[Real, Real] = Field(description="(low, high) of the search; inside the region of Theorem 3.1/3.2 "
                                      "(> 0; c_y > -1)")
    log: bool | None = Field(None, description="search on a log scale (default: when low > 0)")

    @field_validator("robots")
    @classmethod
    def _robots(cls, v: Any, info: ValidationInfo) -> Any:
        gain = info.data.get("gain")
        if v != "all" and gain in EDGE_GAINS:
            raise ValueError(f"{gain} is a coupling gain, given per edge: use edges: [[i, j], ...]; got robots {v}")
        if v == []:
            raise ValueError("expected at least one robot (or all); got []")
        return v

    @field_validator("edges")
    @classmethod
    def _edges(cls, v: Any, info: ValidationInfo) -> Any:
        gain = info.data.get("gain")
        if v != "all" and gain is not None and gain not in EDGE_GAINS:
            raise ValueError(f"{gain} is a per-robot gain: use robots: [i, ...]; got edges {[list(e) for e in v]}")
        if v == []:
            raise ValueError("expected at least one edge (or all); got []")
        return v

    @field_validator("bounds")
    @classmethod
    def _bounds(cls, v: tuple[float, float], info: ValidationInfo) -> tuple[float, float]:
        lo, hi = v
        if not lo < hi:
            raise ValueError(f"expected low < high; got [{lo:g}, {hi:g}]")
        gain = info.data.get("gain")
        if gain is not None and not lo > THEOREM_LOWER[gain]:
            why = "Remark 4: c^y_i > -1" if gain == "c_y" else f"{gain} > 0"
            raise ValueError(f"Theorem 3.1/3.2 needs {why}, so a candidate at the low bound would violate it; "
                             f"expected low > {THEOREM_LOWER[gain]:g}; got {lo:g}")
        return v

    @field_validator("log")
    @classmethod
    def _log(cls, v: bool | None, info: ValidationInfo) -> bool | None:
        bounds = info.data.get("bounds")
        if v and bounds is not None and bounds[0] <= 0:
            raise ValueError(f"a log scale needs low > 0; got bounds [{bounds[0]:g}, {bounds[1]:g}] (set log: false)")
        return v

    @property
    def log_scale(self) -> bool:
        """Whether the search is on a log scale (``log``, default: when the low bound is positive)."""
        return self.bounds[0] > 0 if self.log is None else self.log


# --------------------------------------------------------------------------------------------- objective
class _Term(_Spec):
    weight: Real = Field(1.0, gt=0, description="weight of the term in the objective's sum")


class IndexIntegral(_Term):
    """Integral of the formation index I(t), Eq. (43), over a window [m^2 s]."""

    type: Literal["index_integral"] = Field("index_integral", description="selects this term")
    window: tuple[Real, Real] | None = Field(None, description="(start, end) [s]; null: the whole run")


class IndexPeak(_Term):
    """Largest I(t) at or after ``after`` [m^2]."""

    type: Literal["index_peak"] = Field("index_peak", description="selects this term")
    after: Real | None = Field(None, ge=0, description="[s]; null: each case's first perturbation")


class RecoveryTime(_Term):
    """Time from ``after`` until I(t) - I_pre stays below ``fraction`` of its peak after ``after``, or of its
    value at ``after`` (the jump a perturbation gives it) [s] (:func:`vsform.core.metrics.recovery_time`;
    I_pre the mean of I over ``baseline_window`` before ``after``).

    Relative to the peak, gains that let I rise further after the jump lower the bar they are measured
    against; relative to the jump, the bar is set by the perturbation alone. A run that has not recovered
    by its end scores (end - after) (1 + r), r the excess left at the end relative to the excess it is
    measured against, so that less left over is still better."""

    type: Literal["recovery_time"] = Field("recovery_time", description="selects this term")
    after: Real | None = Field(None, ge=0, description="[s]; null: each case's first perturbation")
    fraction: Real = Field(0.05, gt=0, lt=1, description="recovered once I - I_pre stays below this fraction of "
                           "its peak")
    baseline_window: Real = Field(1.0, ge=0, description="I_pre: mean of I over this long before 'after' [s]; "
                                  "0: I_pre = 0")
    relative_to: Literal["peak", "jump"] = Field(
        "peak", description="peak: the fraction is of the peak of I - I_pre after 'after'; jump: of its value at "
        "'after' (set by the perturbation, not by the gains)")


class DecayRate(_Term):
    """The slowest exponential decay rate among the robots' errors over a window
    (:func:`vsform.core.metrics.decay_rate`); the term is minus that rate, so minimising it makes the
    slowest robot faster [1/s]."""

    type: Literal["decay_rate"] = Field("decay_rate", description="selects this term")
    signal: Literal["position_error", "heading_error", "index"] = Field(
        "position_error", description="position_error ||(xe, ye)|| or heading_error |thetae| of each robot "
        "(the slowest robot counts), or the index I(t)")
    window: tuple[Real, Real] = Field(description="(start, end) of the fit [s]")


class Effort(_Term):
    """Control effort: integral over a window of the sum over robots of u_i^2."""

    type: Literal["effort"] = Field("effort", description="selects this term")
    signal: Literal["v", "omega", "force", "torque"] = Field(
        description="v, omega (the inputs of (10); the velocity states of (29)) or force, torque (F, tau of (36))")
    relative: bool | None = Field(None, description="v, omega: integrate (v - v_d)^2, (omega - omega_d)^2, the "
                                  "feedback part (the default); false: v^2, omega^2. force, torque: false only")
    window: tuple[Real, Real] | None = Field(None, description="(start, end) [s]; null: the whole run")

    @field_validator("relative")
    @classmethod
    def _relative(cls, v: bool | None, info: ValidationInfo) -> bool | None:
        signal = info.data.get("signal")
        if v and signal in ("force", "torque"):
            raise ValueError(f"{signal} has no desired value to subtract; expected false (or no key); got true")
        return v

    @property
    def subtract_desired(self) -> bool:
        """Whether the desired input is subtracted (v, omega; the default for them)."""
        return self.signal in ("v", "omega") and self.relative is not False


class ErrorIntegral(_Term):
    """Integral over a window of the sum over robots of a squared tracking error, Eq. (14)."""

    type: Literal["error_integral"] = Field("error_integral", description="selects this term")
    component: Literal["position", "x", "y", "heading"] = Field(
        "position", description="position xe^2 + ye^2, x xe^2, y ye^2, or heading thetae^2")
    window: tuple[Real, Real] | None = Field(None, description="(start, end) [s]; null: the whole run")


TERM_TYPES = ("index_integral", "index_peak", "recovery_time", "decay_rate", "effort", "error_integral")


def _term_type(value: Any) -> Any:
    """A term without a (known) ``type`` gets a message listing the terms, not the scenario's reference types."""
    if isinstance(value, dict) and "type" not in value:
        raise PydanticCustomError("vs_term", "expected a 'type' key: one of {types}", {"types": ", ".join(TERM_TYPES)})
    return value


Term = Annotated[IndexIntegral | IndexPeak | RecoveryTime | DecayRate | Effort | ErrorIntegral,
                 BeforeValidator(_term_type), Field(discriminator="type")]


class Objective(_Spec):
    """The objective, minimised: the weighted sum of the terms, per case, then the mean or the worst case."""

    terms: list[Term] = Field(min_length=1, description="the terms, summed with their weights")
    aggregate: Literal["mean", "worst"] = Field("mean", description="over the disturbance cases: mean or worst "
                                                "(largest) objective")


# ------------------------------------------------------------------------------------------- constraints
class Wheels(_Spec):
    """The wheel-speed limits of a robot profile: the share of time any wheel of any robot would exceed its
    limit (and, for the dynamic law, its torque limit) on the ideal loop is at most a bound."""

    profile: RobotProfile = Field(description="the robots' profile (every robot): a built-in name (epuck), "
                                  "{base: epuck, <changes>} or a full profile")
    max_saturated_share: Real = Field(0.0, ge=0, le=1, description="largest share of the window's samples at which "
                                      "a wheel would saturate; 0: never")
    window: tuple[Real, Real] | None = Field(None, description="(start, end) [s] measured; null: the whole run")


class Constraints(_Spec):
    """Constraints on the outcome. The conditions of Theorem 3.1/3.2 are always hard (not a key): a
    candidate that violates them is never simulated."""

    wheels: Wheels | None = Field(None, description="wheel-speed limits of a robot profile; null: none")
    min_distance: Real | None = Field(None, gt=0, description="robots never closer than this [m] over the run (on "
                                      "the ideal loop: no collision model); null: none")


# ------------------------------------------------------------------------------------------- the search
class Search(_Spec):
    """The optimiser (optuna) and its budget."""

    sampler: Literal["cmaes", "tpe", "random"] = Field(
        "cmaes", description="cmaes: optuna's CMA-ES (batch = population); tpe: optuna's multivariate TPE; random")
    trials: Int = Field(200, ge=1, description="candidates to evaluate (the base gains are evaluated besides)")
    batch: Int = Field(16, ge=1, description="candidates per ensemble (CMA-ES: its population size)")
    seed: Int = Field(0, ge=0, description="seed of the sampler")


class EngineSettings(_Spec):
    """The fixed-step engine that simulates the candidates (vsform.engine)."""

    step: Real = Field(0.01, gt=0, description="RK4 step [s]; the duration, output step and perturbation times "
                       "must be multiples of it")
    output_step: Real | None = Field(None, gt=0, description="sampling of the metrics [s] (a multiple of step); "
                                     "null: the base scenario's output_step")
    law_evaluation: Literal["stage", "hold"] = Field("stage", description="stage: the continuous loop; hold: "
                                                     "the law held over each step")
    backend: Literal["auto", "numpy", "numba"] = Field("auto", description="auto: numba when installed")


class Tuning(_Spec):
    """A tuning file (see docs/tune.md)."""

    name: str = Field("tuning", description="name of the tuning, used in outputs")
    description: str = Field("", description="free text")
    base: str | dict[str, Any] = Field(description="the base scenario: a file (relative to the tuning file) or "
                                       "a mapping")
    set: dict[str, Any] = Field({}, description="overrides of the base for every case, key path -> value (as "
                                "vsform run --set)")
    gains: list[FreeGain] = Field(min_length=1, description="the free gains")
    objective: Objective = Field(description="what is minimised")
    cases: dict[str, dict[str, Any]] = Field(
        {}, description="disturbance cases to be robust over: name -> overrides of the base (key path -> value: "
        "perturbations, initial poses...); none: one case, the base")
    constraints: Constraints = Field(Constraints(), description="constraints on the outcome")
    search: Search = Field(Search(), description="the optimiser and its budget")
    engine: EngineSettings = Field(EngineSettings(), description="the fixed-step engine's settings")

    @model_validator(mode="after")
    def _check_windows(self) -> Tuning:
        for k, term in enumerate(self.objective.terms):
            window = getattr(term, "window", None)
            if window is not None and not window[0] < window[1]:
                raise ValueError(f"objective.terms[{k + 1}].window: expected start < end; got "
                                 f"{short_repr(list(window))}")
        w = self.constraints.wheels
        if w is not None and w.window is not None and not w.window[0] < w.window[1]:
            raise ValueError(f"constraints.wheels.window: expected start < end; got {short_repr(list(w.window))}")
        for name in self.cases:
            if not name.strip():
                raise ValueError(f"cases: expected a name that is not empty; got {name!r}")
        return self
