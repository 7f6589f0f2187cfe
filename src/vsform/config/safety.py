"""The ``safety:``, ``obstacles:`` and ``arena:`` scenario keys (pydantic schemas) and their cross-field rules.

What they do: :mod:`vsform.core.safety` (the barrier certificates), :mod:`vsform.sim.safety` (the filter
stage and its quadratic programme) and docs/safety.md.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Annotated, Literal

from pydantic import Field, model_validator

from vsform.config.model import Model
from vsform.core.safety import is_convex

if TYPE_CHECKING:
    from vsform.config.scenario import Scenario

SOLVERS = ("daqp", "quadprog", "osqp", "clarabel", "piqp")
"""QP solvers the filter may use through ``qpsolvers`` (each its own package)."""

#: Most control instants of a continuous run with a safety filter (``duration / control_period``).
MAX_SAFETY_STEPS = 10_000_000


_Spec = Model


class Safety(_Spec):
    """The barrier-certificate safety filter between the law and the wheels (see docs/safety.md)."""

    distance: float = Field(gt=0, description="safety distance between robot centres: the filter keeps every two "
                            "robots at least this far apart [m]")
    projection: float | None = Field(None, gt=0, description="distance l of the point ahead of each robot that the "
                                     "barriers act on (near-identity projection; the guarantee is conservative by "
                                     "2 l) [m] (default: distance / 10)")
    gain: float = Field(2.0, gt=0, description="barrier gain gamma of dh/dt >= -gamma alpha(h), h in m^2 "
                        "[1/s (linear) or 1/(s m^4) (cubic)]")
    class_k: Literal["linear", "cubic"] = Field("linear", description="class-K function: linear (gamma h) or cubic "
                                                "(gamma h^3, the Robotarium's)")
    velocity_gain: float = Field(5.0, gt=0, description="dynamic law: gain beta of the second barrier "
                                 "d(dh/dt + alpha(h))/dt >= -beta (dh/dt + alpha(h)) [1/s]")
    max_speed: float | None = Field(None, gt=0, description="limit |v| of the filtered command (kinematic law: a hard "
                                    "bound; dynamic law: the accelerations are bounded so that the speed stays within "
                                    "it over each hold) [m/s] (null: none)")
    max_turn_rate: float | None = Field(None, gt=0, description="limit |omega| of the filtered command [rad/s] (null: "
                                        "none)")
    clearance: float | None = Field(None, ge=0, description="least distance from a robot's centre to an obstacle or "
                                    "an arena wall [m] (default: distance / 2, the robot's safety disc)")
    mode: Literal["centralized", "decentralized"] = Field(
        "centralized", description="centralized: one quadratic programme for all robots; decentralized: each robot "
        "its own, with the robots it senses, taking half of each pairwise constraint (Wang-Ames-Egerstedt 2017)")
    sensing_radius: float | None = Field(None, gt=0, description="decentralized: a robot senses the robots whose "
                                         "projected points are within this distance of its own [m] (null: all)")
    control_period: float | None = Field(None, gt=0, description="a run without sample_period: the filter and the "
                                         "law run every control_period seconds, held in between [s] (default: "
                                         "output_step / 10); with a sample_period the control instants are its own")
    solver: Literal["daqp", "quadprog", "osqp", "clarabel", "piqp"] = Field(
        "daqp", description="QP solver (through qpsolvers; each is its own package; daqp and qpsolvers are the "
        "[safety] extra)")
    slack_weight: float = Field(1e6, gt=0, description="weight of the slack of the fallback programme, used when "
                                "the constraints cannot all hold (reported, never an exception) [-]")

    @model_validator(mode="after")
    def _check(self) -> Safety:
        if self.sensing_radius is not None and self.mode != "decentralized":
            raise ValueError(f"sensing_radius: only with mode: decentralized (a centralised filter sees every "
                             f"robot); got {self.sensing_radius:g} with mode: {self.mode}")
        return self

    @property
    def projection_distance(self) -> float:
        return self.projection if self.projection is not None else self.distance / 10.0

    @property
    def clearance_distance(self) -> float:
        return self.clearance if self.clearance is not None else self.distance / 2.0


class CircleObstacle(_Spec):
    """A static circular obstacle."""

    type: Literal["circle"] = Field("circle", description="selects this kind of obstacle")
    centre: tuple[float, float] = Field(description="centre (x, y) [m]")
    radius: float = Field(gt=0, description="radius [m]")


class PolygonObstacle(_Spec):
    """A static convex polygonal obstacle."""

    type: Literal["polygon"] = Field("polygon", description="selects this kind of obstacle")
    vertices: list[tuple[float, float]] = Field(min_length=3, description="the corners (x, y) in order around "
                                                "the polygon, either way round; convex [m]")

    @model_validator(mode="after")
    def _convex(self) -> PolygonObstacle:
        if not is_convex(self.vertices):  # type: ignore[arg-type]
            raise ValueError(f"vertices: expected the corners of a convex polygon in order (no three on a line, "
                             f"no crossing); got {[list(v) for v in self.vertices]}")
        return self


def _obstacle_type(value: object) -> object:
    """``type`` inferred from the keys when not given: centre/radius: circle, vertices: polygon."""
    if isinstance(value, dict) and "type" not in value:
        if "vertices" in value:
            return {"type": "polygon", **value}
        if "radius" in value or "centre" in value:
            return {"type": "circle", **value}
    return value


class ArenaBounds(_Spec):
    """A rectangular arena that the robots stay inside."""

    x: tuple[float, float] = Field(description="(x_min, x_max) [m]")
    y: tuple[float, float] = Field(description="(y_min, y_max) [m]")

    @model_validator(mode="after")
    def _order(self) -> ArenaBounds:
        for key in ("x", "y"):
            lo, hi = getattr(self, key)
            if not lo < hi:
                raise ValueError(f"{key}: expected (min, max) with min < max; got ({lo:g}, {hi:g})")
        return self


Obstacle = Annotated[CircleObstacle | PolygonObstacle, Field(discriminator="type")]


def check_safety(sc: Scenario) -> None:
    """Cross-field rules of ``safety``, ``obstacles`` and ``arena`` (called by the Scenario validator).

    Raises
    ------
    ValueError
        With the field path, the rule and the value received.
    """
    s = sc.safety
    if sc.arena is not None:
        m = s.clearance_distance if s is not None else 0.0
        for axis, (lo, hi) in (("x", sc.arena.x), ("y", sc.arena.y)):
            if hi - lo <= 2 * m:
                raise ValueError(f"arena.{axis}: the arena ({lo:g}, {hi:g}) is no wider than twice the clearance "
                                 f"{m:g} m: no robot fits")
    if s is None:
        return
    if sc.sample_period is not None and s.control_period is not None:
        raise ValueError(f"safety.control_period: only for a run without sample_period (the control instants are "
                         f"those of sample_period {sc.sample_period:g} s); got {s.control_period:g}")
    period = sc.sample_period or s.control_period or sc.output_step / 10.0
    if period > sc.duration:
        raise ValueError(f"safety.control_period: expected at most the duration {sc.duration:g} s; got {period:g}")
    if sc.sample_period is None and sc.duration / period > MAX_SAFETY_STEPS:
        raise ValueError(f"safety.control_period: {period:g} s gives {sc.duration / period:.3g} control instants over "
                         f"{sc.duration:g} s; at most {MAX_SAFETY_STEPS:.0e}")
    if s.class_k == "linear" and s.gain * period >= 1.0:
        where = "sample_period" if sc.sample_period is not None else "safety.control_period"
        raise ValueError(f"safety.gain: with the linear class-K function, gain x control period must be below 1 (the "
                         f"barrier may fall by that fraction per instant); got {s.gain:g} x {period:g} s = "
                         f"{s.gain * period:.3g} ({where})")
    if sc.network is not None and (s.max_speed is None or s.max_turn_rate is None):
        missing = "max_speed" if s.max_speed is None else "max_turn_rate"
        raise ValueError(f"safety.{missing}: required with network (the margin to a neighbour grows by the largest "
                         "speed of its projected point, sqrt(max_speed^2 + (projection max_turn_rate)^2), times the "
                         "age of its latest pose); got none")
