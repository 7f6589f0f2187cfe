"""Scenario files: the one way into vsform.

A scenario (YAML or TOML, or built in Python) describes the robots, their places in the virtual
structure, the virtual centre's trajectory, the communication graph with its coupling gains, the law,
perturbations and integrator settings. The schema is a set of pydantic models; :func:`load_scenario`
reads a file and turns every validation failure into a :class:`~vsform.errors.ScenarioError` naming
the file, the field path, the rule and what was received.

Expressions in a file (``"0.2*sin(t)"``, ``"pi/3"``) go through the safe parser :mod:`vsform.expr`;
nothing in a file is ever evaluated as Python.
"""

from __future__ import annotations

import difflib
import math
from typing import Annotated, Any, Literal

import yaml
from pydantic import (
    BaseModel,
    BeforeValidator,
    Discriminator,
    Field,
    Tag,
    ValidationInfo,
    field_validator,
    model_validator,
)
from pydantic_core import PydanticCustomError

from vsform import registry
from vsform.config.baselines import LeaderFollower, check_leader_follower
from vsform.config.extensions import Controller, RegisteredCentre, check_extensions
from vsform.config.model import Model
from vsform.config.network import Network, check_network
from vsform.config.profiles import RobotProfile
from vsform.config.realistic import Actuation, Plant, Sensing, check_realistic
from vsform.config.safety import ArenaBounds, Obstacle, Safety, _obstacle_type, check_safety
from vsform.core.graph import topology_edges
from vsform.errors import ExpressionError, ScenarioError
from vsform.errors import short_repr as _short
from vsform.expr import first_undefined_time, number_value, parse_expression

MAX_FILE_BYTES = 10_000_000
"""Largest scenario file read [bytes]; anything larger is refused before parsing."""

def constant_value(value: float | str, where: str = "") -> float:
    """Value of a constant expression (no ``t``), parsed safely."""
    expr = parse_expression(value, where)
    pre = f"{where}: " if where else ""
    if expr.free_symbols:
        raise ExpressionError(f"{pre}expected a constant; got {_short(value)}, which depends on t")
    try:
        out = float(expr.evalf())
    except (TypeError, ValueError):
        raise ExpressionError(f"{pre}expected a real number; got {_short(value)} = {expr}") from None
    if not math.isfinite(out):
        raise ExpressionError(f"{pre}expected a finite number; got {_short(value)} = {out}")
    return out


def _fail(kind: str, template: str, **ctx: Any) -> PydanticCustomError:
    return PydanticCustomError(kind, template, ctx)


def _real(value: Any) -> Any:
    """A number; numeric text (YAML 1.1 reads ``1e-6`` as text) and constant expressions ('pi/3')
    are turned into floats, booleans are refused."""
    if isinstance(value, bool) or not isinstance(value, int | float | str):
        raise _fail("vs_number", "expected a number; got {got}", got=_short(value))
    if isinstance(value, str):
        try:
            return float(value.strip())
        except ValueError:
            pass
        try:
            return constant_value(value)
        except ExpressionError:
            raise _fail("vs_number", "expected a number (or a constant expression such as 'pi/3'); got {got}",
                        got=_short(value)) from None
    return value


def _int(value: Any) -> Any:
    if isinstance(value, bool) or not isinstance(value, int | float | str):
        raise _fail("vs_int", "expected a whole number; got {got}", got=_short(value))
    if isinstance(value, float):
        if not value.is_integer():
            raise _fail("vs_int", "expected a whole number; got {got}", got=_short(value))
        return int(value)
    return value


def _expr(value: Any) -> Any:
    if isinstance(value, bool) or not isinstance(value, int | float | str):
        raise _fail("vs_expression", "expected a number or an expression in t such as '0.2*sin(t)'; got {got}",
                    got=_short(value))
    try:
        if number_value(value) is None:  # a plain number needs no parse (the same checks, without sympy)
            parse_expression(value)
    except ExpressionError as exc:
        raise _fail("vs_expression", "{why}", why=str(exc)) from None
    return value


def _const(value: Any) -> Any:
    if isinstance(value, bool) or not isinstance(value, int | float | str):
        raise _fail("vs_constant", "expected a number or a constant expression such as 'pi/3'; got {got}",
                    got=_short(value))
    try:
        if number_value(value) is None:  # a plain number is a finite constant (the same checks, without sympy)
            constant_value(value)
    except ExpressionError as exc:
        raise _fail("vs_constant", "{why}", why=str(exc)) from None
    return value


def _robot_ref(value: Any) -> Any:
    if isinstance(value, bool) or not isinstance(value, int | str) or (isinstance(value, str) and not value):
        raise _fail("vs_robot", "expected a robot's 1-based number or its name; got {got}", got=_short(value))
    return value


Number = float
Real = Annotated[float, BeforeValidator(_real)]
"""A number (constant expressions such as 'pi/3' accepted and evaluated once)."""
Int = Annotated[int, BeforeValidator(_int)]
Expr = Annotated[float | str, BeforeValidator(_expr)]
"""A number or an expression in t, kept as written and parsed by :mod:`vsform.expr`."""
ConstExpr = Annotated[float | str, BeforeValidator(_const)]
"""A number or a constant expression such as 'pi/3', kept as written."""


#: At most this many output times per run (a Result holds ~152 bytes per time and robot).
MAX_OUTPUT_TIMES = 10_000_000
#: At most this many sampled-data control steps per run (``duration / sample_period``).
MAX_CONTROL_STEPS = 10_000_000


_Model = Model


class Gains(_Model):
    """Per-robot gains; a robot's own entry overrides ``defaults.gains`` key by key."""

    c_x: Real | None = Field(None, description="tracking gain c^x_i of Eq. (16) [1/s]")
    c_y: Real | None = Field(None, description="tracking gain c^y_i of Eq. (16) [-]")
    c_theta: Real | None = Field(None, description="tracking gain c^theta_i of Eq. (16) [1/s]")
    c_vx: Real | None = Field(None, description="dynamic-law gain c^vx_i of Eq. (36) [1/s^2]")
    c_vv: Real | None = Field(None, description="dynamic-law gain c^vv_i of Eq. (36) [1/s]")
    c_omega: Real | None = Field(None, description="dynamic-law gain c^omega_i of Eq. (36) [1/s]")


class RobotDefaults(_Model):
    """Values every robot takes unless it states its own."""

    gains: Gains = Field(
        Gains(c_x=1.0, c_y=1.0, c_theta=1.0, c_vx=1.0, c_vv=1.0, c_omega=1.0),
        description="gains of every robot",
    )
    mass: Real = Field(1.0, gt=0, description="mass m_i of the dynamic model (29), the law's own (not taken from a "
                       "profile: state the profile's for a matched model) [kg]")
    inertia: Real = Field(1.0, gt=0, description="moment of inertia J_i of the dynamic model (29), the law's own "
                          "(not taken from a profile) [kg m^2]")
    velocity: tuple[Real, Real] = Field((0.0, 0.0), description="initial (v, omega) of the dynamic model [m/s, rad/s]")
    profile: RobotProfile | None = Field(
        None, description="physical robot (wheels, limits, steppers, mass): a built-in name (epuck), "
        "{base: epuck, <changes>} or a full profile; null: ideal actuation. Needs sample_period",
    )


class Robot(_Model):
    """One robot: its initial pose, its place in the formation, and optional overrides."""

    name: str | None = Field(None, description="name used in outputs and to refer to the robot (default r<number>)")
    pose: tuple[ConstExpr, ConstExpr, ConstExpr] = Field(description="initial pose (x, y, theta) [m, m, rad]")
    place: tuple[Expr, Expr] = Field(
        description="place p_i = (p_x, p_y) in the virtual centre's frame, numbers or expressions in t [m]"
    )
    gains: Gains = Field(Gains(), description="overrides of defaults.gains for this robot")
    mass: Real | None = Field(None, gt=0, description="mass m_i [kg] (default defaults.mass)")
    inertia: Real | None = Field(None, gt=0, description="inertia J_i [kg m^2] (default defaults.inertia)")
    velocity: tuple[Real, Real] | None = Field(None, description="initial (v, omega) [m/s, rad/s]")
    profile: RobotProfile | None = Field(None, description="this robot's profile (default defaults.profile)")


#: At most this many robots in a generated formation (``formation.robots``).
MAX_GENERATED_ROBOTS = 10_000_000
#: At most this many edges of a named topology over a generated formation (``graph.topology``).
MAX_GENERATED_EDGES = 20_000_000


class GeneratedFormation(_Model):
    """N robots generated instead of listed: places on a layout, initial poses the desired poses at t = 0 plus a seeded
    normal offset, optionally a graph over the places. Robot k is named rk; every robot takes ``defaults`` (gains,
    mass, inertia, velocity). Its places are numbers, stored as one array (no expression per robot): 10^5 robots are
    checked in seconds (benchmarks/bench_check.py). It runs the continuous closed loop (vsform check, vsform run);
    sample_period, robot profiles, a plant mass or inertia of its own and safety need the robots listed under
    robots. Which integrator: a generated formation of 1000 robots or more runs on the compiled fixed-step engine
    (vsform.engine: classical RK4 with the law at every stage), not on solve_ivp, whose LSODA forms a dense 3N x 3N
    Jacobian; its step h is integrator.max_step when given, else the largest step of at most 0.01 s that divides
    output_step and the duration (the perturbation times must be multiples of h too); integrator.method, rtol and
    atol are then not used, and vsform run says so. Its outputs: summary.json adds formation_index_edges (the index
    over the graph's edges) and lists the 100 worst robots with the distribution over all; the figures draw a seeded
    sample of 200 robots over bands of all (docs/large-formations.md, benchmarks/bench_run_large.py)."""

    robots: Int = Field(gt=0, le=MAX_GENERATED_ROBOTS, description="number of robots N")
    layout: Literal["circle", "grid", "random"] = Field(
        description="places p_i in the virtual centre's frame: circle (robot 1 on its x axis, then "
        "counter-clockwise), grid (centred; rows filled in turn, robot 1 at the lower left; the last row may be "
        "partial) or random (uniform in a centred square, seeded)")
    spacing: Real = Field(1.0, gt=0, description="circle: the arc between neighbours (unless radius is given); grid: "
                          "the pitch; random: the square's side is spacing sqrt(N) (unless side is given) [m]")
    radius: Real | None = Field(None, gt=0, description="circle: its radius (default N spacing / (2 pi)) [m]")
    rows: Int | None = Field(None, gt=0, description="grid: number of rows (default round(sqrt(N)))")
    side: Real | None = Field(None, gt=0, description="random: side of the square (default spacing sqrt(N)) [m]")
    topology: Literal["ring", "grid", "geometric"] | None = Field(
        None, description="the graph over the generated places, with graph.coupling (graph.edges still add or "
        "override): ring (robots in order), grid (neighbours in the rows and columns of layout: grid), geometric "
        "(places closer than link_radius); null: graph.topology")
    link_radius: Real | None = Field(None, gt=0, description="topology: geometric: robots whose places are closer "
                                     "than this are neighbours [m]")
    offset: tuple[Real, Real, Real] = Field(
        (0.0, 0.0, 0.0), description="standard deviations (x, y, theta) of the normal offset of each initial pose "
        "from its desired pose at t = 0 (position (12), heading (13)) [m, m, rad]")
    seed: Int | None = Field(None, ge=0, description="seed of the random layout and of the offsets (default: the "
                             "scenario's seed); two streams spawned from it (numpy SeedSequence), the first for "
                             "the layout, the second for the offsets")

    @model_validator(mode="after")
    def _check_layout(self) -> GeneratedFormation:
        n = self.robots
        for key, layout in (("radius", "circle"), ("rows", "grid"), ("side", "random")):
            if getattr(self, key) is not None and self.layout != layout:
                raise ValueError(f"formation.{key}: only for layout: {layout}; got layout: {self.layout}")
        if self.rows is not None and self.rows > n:
            raise ValueError(f"formation.rows: expected at most the number of robots ({n}); got {self.rows}")
        if self.rows is not None and (self.rows - 1) * -(-n // self.rows) >= n:
            cols = -(-n // self.rows)
            raise ValueError(f"formation.rows: {n} robots in rows of {cols} fill {-(-n // cols)} rows, not "
                             f"{self.rows}; got {self.rows}")
        if any(s < 0 for s in self.offset):
            raise ValueError(f"formation.offset: expected standard deviations >= 0; got {list(self.offset)}")
        if self.topology == "ring" and n < 3:
            raise ValueError(f"formation.topology: a ring needs at least 3 robots; got formation.robots = {n}")
        if self.topology == "grid" and self.layout != "grid":
            raise ValueError("formation.topology: grid joins the neighbours of layout: grid; got layout: "
                             f"{self.layout}")
        if (self.topology == "geometric") != (self.link_radius is not None):
            raise ValueError("formation.link_radius: required with topology: geometric, and only there; got "
                             f"topology: {self.topology}, link_radius: {self.link_radius}")
        return self


class UnicycleCentre(_Model):
    """Virtual centre driven as a unicycle, Eq. (44)."""

    type: Literal["unicycle"] = Field("unicycle", description="selects this kind of virtual centre")
    v: Expr = Field(description="forward speed v_vc(t) [m/s]")
    omega: Expr = Field(description="turn rate omega_vc(t) [rad/s]")
    start: tuple[ConstExpr, ConstExpr, ConstExpr] = Field(
        (0.0, 0.0, 0.0), description="pose (x, y, theta) at t = 0 [m, m, rad]"
    )


class PathCentre(_Model):
    """Virtual centre on a closed-form path x_vc(t), y_vc(t), Eqs. (45)-(46)."""

    type: Literal["path"] = Field("path", description="selects this kind of virtual centre")
    x: Expr = Field(description="x_vc(t) [m]")
    y: Expr = Field(description="y_vc(t) [m]")


def _reference_tag(value: Any) -> str | None:
    """Which model a ``reference`` is: the paper's two by their ``type``, anything else a registered one."""
    if not isinstance(value, (dict, BaseModel)):
        return "unicycle"  # not a mapping at all: the model's own message ("expected a mapping")
    kind = value.get("type") if isinstance(value, dict) else getattr(value, "type", None)
    if kind is None:
        return None  # no type and keys of neither: the union's own message
    if kind in ("unicycle", "path"):
        return kind
    return "registered" if kind in registry.keys(registry.REFERENCES) else str(kind)  # else: not a tag, its message


def _infer_reference_type(value: Any) -> Any:
    """``reference`` without ``type``: 'unicycle' if its keys are those of Eq. (44) (v, omega, start),
    'path' if they are x, y; anything else is left to the schema's own message."""
    if isinstance(value, dict) and "type" not in value and value:
        keys = set(value)
        if keys <= {"v", "omega", "start"} and keys & {"v", "omega"}:
            return {"type": "unicycle", **value}
        if keys <= {"x", "y"}:
            return {"type": "path", **value}
    return value


RobotRef = Annotated[int | str, BeforeValidator(_robot_ref)]
"""A robot, by 1-based number or by name."""


class Edge(_Model):
    """An edge of the communication graph; gains not given take ``graph.coupling``."""

    between: tuple[RobotRef, RobotRef] = Field(description="the two robots (i, j), by 1-based number or name")
    ct_x: Real | None = Field(None, ge=0, description="coupling gain c~^x_ij [1/s]")
    ct_y: Real | None = Field(None, ge=0, description="coupling gain c~^y_ij [-]")
    ct_theta: Real | None = Field(None, ge=0, description="coupling gain c~^theta_ij [1/s]")


class Coupling(_Model):
    """Default coupling gains of every edge."""

    ct_x: Real = Field(1.0, ge=0, description="c~^x [1/s]")
    ct_y: Real = Field(1.0, ge=0, description="c~^y [-]")
    ct_theta: Real = Field(1.0, ge=0, description="c~^theta [1/s]")


class GraphSpec(_Model):
    """The communication graph: a named topology and/or explicit edges (which override its gains)."""

    topology: Literal["none", "path", "ring", "complete", "star", "grid", "random_geometric"] = Field(
        "none", description="named topology over the robots in their order"
    )
    coupling: Coupling = Field(Coupling(), description="gains of every edge unless the edge states its own")
    edges: list[Edge] = Field([], description="explicit edges; an edge already in the topology overrides its gains")
    rows: Int | None = Field(None, gt=0, description="grid topology: number of rows (default about sqrt(N))")
    radius: Real = Field(0.3, gt=0, description="random_geometric: connection radius in the unit square [-]")
    seed: Int | None = Field(None, ge=0, description="random_geometric: seed (default: the scenario's seed)")
    center: RobotRef = Field(1, description="star topology: the hub robot")


class Perturbation(_Model):
    """A jump of one robot's pose at a given time (restart of the integration)."""

    time: Real = Field(ge=0, description="time of the jump [s]")
    robot: RobotRef = Field(description="the robot, by 1-based number or name")
    displacement: tuple[Real, Real] = Field(
        (0.0, 0.0), description="jump (dx, dy) of the position in the world frame [m]"
    )
    heading: ConstExpr = Field(0.0, description="jump of the heading [rad]")


class Integrator(_Model):
    """Settings of scipy's solve_ivp. A generated formation of 1000 robots or more runs on the fixed-step
    engine instead (RK4; see GeneratedFormation): there max_step is its step and the other keys are not used."""

    method: Literal["LSODA", "DOP853", "RK45", "RK23", "Radau", "BDF"] = Field("LSODA", description="solve_ivp method")
    rtol: Real = Field(1e-9, gt=0, lt=1, description="relative tolerance")
    atol: Real = Field(1e-9, gt=0, description="absolute tolerance")
    max_step: Real | None = Field(None, gt=0, description="largest step [s] (default: unlimited); a generated "
                                  "formation of >= 1000 robots: the fixed-step engine's RK4 step (default: the "
                                  "largest step <= 0.01 s dividing output_step and the duration)")


class Scenario(_Model):
    """A complete scenario."""

    name: str = Field("scenario", description="name of the scenario, used in outputs")
    description: str = Field("", description="free text")
    seed: Int = Field(0, ge=0, description="seed of every random choice (numpy default_rng)")
    duration: Real = Field(gt=0, description="simulated time [s], from t = 0")
    output_step: Real = Field(0.1, gt=0, description="step of the output time grid [s]")
    law: Literal["kinematic", "dynamic"] = Field("kinematic", description="kinematic law (16) or dynamic law (36)")
    controller: Controller | None = Field(
        None, description="a registered control law of your own in place of (16)/(36), of the same law kind "
        "(docs/extending.md); null: the paper's law")
    tracking_only: bool = Field(False, description="set every coupling gain to 0 (the single-robot tracking law)")
    reference: Annotated[
        Annotated[UnicycleCentre, Tag("unicycle")] | Annotated[PathCentre, Tag("path")]
        | Annotated[RegisteredCentre, Tag("registered")],
        Discriminator(_reference_tag), BeforeValidator(_infer_reference_type)] = Field(
        description="the virtual centre's trajectory: unicycle (44), path (45)-(46) (type inferred from the keys "
        "when not given: v/omega: unicycle, x/y: path) or the key of a registered reference (docs/extending.md)"
    )
    defaults: RobotDefaults = Field(RobotDefaults(), description="values every robot takes unless it states its own")
    formation: GeneratedFormation | None = Field(
        None, description="generate the robots instead of listing them (large formations): N places on a layout, "
        "poses the desired ones at t = 0 plus a seeded offset, a named topology; null: the robots are listed")
    robots: list[Robot] = Field(None, description="the robots, in order (robot 1 first); required unless "  # type: ignore[arg-type]
                                "formation generates them")  # None: not given (the validators below decide)
    graph: GraphSpec = Field(GraphSpec(), description="the communication graph")
    perturbations: list[Perturbation] = Field([], description="jumps of robot poses")
    integrator: Integrator = Field(Integrator(), description="ODE solver settings")
    sample_period: Real | None = Field(
        None, gt=0, description="run the law every sample_period seconds, zero-order hold (sampled-data "
        "loop, vsform.realistic) [s]; null: continuous control",
    )
    sensing: Sensing | None = Field(None, description="localisation (camera): frame period, noise, latency, drops")
    actuation: Actuation | None = Field(None, description="wheel commands: saturation, quantisation, latency, loss")
    plant: Plant = Field(Plant(), description="what the commands drive: ideal | mujoco, and its true mass and inertia")
    network: Network | None = Field(
        None, description="imperfect communication (vsform.sim.network): per-link delay, jitter, loss, bursts, "
        "failures, switching topologies, timeout policy; needs sample_period. null: every robot knows its "
        "neighbours' errors",
    )
    leader_follower: LeaderFollower | None = Field(
        None, description="run the leader-follower baseline (Desai et al. 2001, vsform.sim.baselines) instead of the "
        "coupled law; null: the coupled law",
    )
    safety: Safety | None = Field(
        None, description="barrier-certificate safety filter between the law and the wheels (vsform.sim.safety, "
        "docs/safety.md); null: none",
    )
    obstacles: list[Annotated[Obstacle, BeforeValidator(_obstacle_type)]] = Field(
        [], description="static obstacles (circles, convex polygons) the safety filter keeps the robots off; "
        "measured and drawn without one too",
    )
    arena: ArenaBounds | None = Field(None, description="rectangular arena the safety filter keeps the robots in; "
                                      "null: none")
    metrics: list[str] = Field([], description="registered run metrics of your own to compute for the run "
                               "(summary.json, report, sweep tables; docs/extending.md)")

    @field_validator("robots", mode="before")
    @classmethod
    def _robots_given(cls, value: Any, info: ValidationInfo) -> Any:
        """Robots listed, or generated by ``formation`` (an invalid formation is its own error)."""
        if value is None:
            if info.data.get("formation") is not None or "formation" not in info.data:
                return []
            raise PydanticCustomError("missing", "Field required")
        return value

    @field_validator("robots")
    @classmethod
    def _robots_or_formation(cls, value: list[Robot], info: ValidationInfo) -> list[Robot]:
        generated = info.data.get("formation")
        if value and generated is not None:
            raise ValueError(f"give the robots or a generated formation, not both; got {len(value)} "
                             f"robot(s) and formation: ({generated.robots} robots)")
        if not value and generated is None and "formation" in info.data:
            raise PydanticCustomError("too_short", "expected at least 1 item(s)", {"min_length": 1, "actual_length": 0})
        return value

    @model_validator(mode="after")
    def _check_formation(self) -> Scenario:
        """A generated formation: its graph not given twice, not too many edges, and only the drivers that
        take one (the continuous closed loop: vsform check, vsform run)."""
        f = self.formation
        if f is None:
            return self
        n = f.robots
        if f.topology is not None and self.graph.topology != "none":
            raise ValueError(f"formation.topology: the graph is formation.topology or graph.topology, not both; got "
                             f"{f.topology} and {self.graph.topology}")
        top = self.graph.topology
        edges = {"complete": n * (n - 1) / 2,
                 "random_geometric": n * (n - 1) / 2 * min(1.0, math.pi * self.graph.radius**2)}.get(top, 0.0)
        if edges > MAX_GENERATED_EDGES:
            hint = " (formation.topology: geometric joins neighbouring places)" if top == "random_geometric" else ""
            raise ValueError(f"graph.topology: {top} over {n} robots has about {edges:.2g} edges; at most "
                             f"{MAX_GENERATED_EDGES:.0e} over a generated formation{hint}")
        for key, value in (("sample_period", self.sample_period), ("defaults.profile", self.defaults.profile),
                           ("plant.mass", self.plant.mass), ("plant.inertia", self.plant.inertia),
                           ("safety", self.safety)):
            if value is not None:
                raise ValueError(f"{key}: not with a generated formation (it runs the continuous closed loop of "
                                 "vsform check and vsform run); list the robots under robots: for it")
        return self

    @model_validator(mode="after")
    def _check_size(self) -> Scenario:
        """Refuse runs whose output or number of control steps would not fit in memory or in a day."""
        n_out = self.duration / self.output_step + 1
        if n_out > MAX_OUTPUT_TIMES:
            raise ValueError(
                f"output_step: {self.output_step:g} s gives {n_out:.3g} output times over {self.duration:g} s; at "
                f"most {MAX_OUTPUT_TIMES:.0e} (each holds ~150 bytes per robot): use a larger output_step (the "
                "integrator's own steps do not depend on it)"
            )
        if self.sample_period is not None and self.duration / self.sample_period > MAX_CONTROL_STEPS:
            raise ValueError(
                f"sample_period: {self.sample_period:g} s gives {self.duration / self.sample_period:.3g} control "
                f"steps over {self.duration:g} s; at most {MAX_CONTROL_STEPS:.0e}"
            )
        return self

    @model_validator(mode="after")
    def _check_realistic(self) -> Scenario:
        check_realistic(self)
        return self

    @model_validator(mode="after")
    def _check_network(self) -> Scenario:
        check_leader_follower(self)
        check_network(self)
        return self

    @model_validator(mode="after")
    def _check_extensions(self) -> Scenario:
        check_extensions(self)
        return self

    @model_validator(mode="after")
    def _check_safety(self) -> Scenario:
        check_safety(self)
        return self

    @model_validator(mode="after")
    def _check_references(self) -> Scenario:
        names = self.robot_names() if self.formation is None else []  # generated: r1..rN, unique
        for k, r in enumerate(self.robots):
            if r.name is not None and (not r.name.strip() or r.name.strip().isdigit()):
                raise ValueError(f"robots[{k + 1}].name: expected a name that is not empty and not a number "
                                 f"(robots are also referred to by number); got {r.name!r}")
        if len(set(names)) != len(names):
            dup = sorted({n for n in names if names.count(n) > 1})
            raise ValueError(f"robots: names must be unique; {', '.join(dup)} repeated")
        seen: dict[tuple[int, int], int] = {}
        for k, e in enumerate(self.graph.edges):
            where = f"graph.edges[{k + 1}].between"
            i, j = (self.robot_index(r, where) for r in e.between)
            if i == j:
                raise ValueError(f"{where}: an edge joins two different robots; got robot {i + 1} twice")
            key = (min(i, j), max(i, j))
            if key in seen:
                raise ValueError(f"{where}: the edge {i + 1}-{j + 1} is already graph.edges[{seen[key] + 1}]")
            seen[key] = k
        if self.graph.topology != "none":


            center = self.robot_index(self.graph.center, "graph.center") if self.graph.topology == "star" else 0
            topology_edges(self.graph.topology, self.n_robots, rows=self.graph.rows, radius=self.graph.radius,
                           seed=self.graph.seed if self.graph.seed is not None else self.seed, center=center)
        self._check_expressions_over_run()
        for k, p in enumerate(self.perturbations):
            self.robot_index(p.robot, f"perturbations[{k + 1}].robot")
            if p.time > self.duration:
                raise ValueError(
                    f"perturbations[{k + 1}].time: expected a time within the duration {self.duration:g} s; "
                    f"got {p.time:g} (to shorten a run, move or drop it too, e.g. --set perturbations=[])"
                )
        return self

    def _check_expressions_over_run(self) -> None:
        """Every expression in t (the centre's motion, the places) defined and finite, with the derivatives
        the laws take of it, over the whole run [0, duration]: a pole such as 1/(3 - t) is named here,
        not found by the integrator as a stall."""


        ref = self.reference
        fields: list[tuple[str, float | str, int]] = (
            [("reference.v", ref.v, 2), ("reference.omega", ref.omega, 2)] if isinstance(ref, UnicycleCentre)
            else [("reference.x", ref.x, 3), ("reference.y", ref.y, 3)] if isinstance(ref, PathCentre)
            else []  # a registered reference: its own code (sampled over the run by vsform check)
        )
        for k, r in enumerate(self.robots):  # a number is defined everywhere: only expressions are asked
            fields += [(f"robots[{k + 1}].place[{c + 1}]", r.place[c], 3) for c in range(2)
                       if isinstance(r.place[c], str)]
        for where, text, order in fields:
            try:
                t_bad = first_undefined_time(text, float(self.duration), order)
            except ExpressionError as exc:
                raise ValueError(f"{where}: {exc}") from None
            if t_bad is not None:
                raise ValueError(
                    f"{where}: expected an expression defined and finite over the run [0, {self.duration:g}] s "
                    f"(with its derivatives up to order {order}); {_short(text)} is not, at t = {t_bad:.6g} s"
                )

    def robot_names(self) -> list[str]:
        if self.formation is not None:
            return [f"r{k + 1}" for k in range(self.formation.robots)]
        return [r.name if r.name is not None else f"r{k + 1}" for k, r in enumerate(self.robots)]

    def robot_index(self, ref: int | str, where: str) -> int:
        """0-based index of a robot referred to by 1-based number or by name (a numeric text is a number).

        Raises
        ------
        ScenarioError
            Naming ``where``, when no robot has that number or name.
        """
        if self.formation is not None:  # robots r1..rN: no list of N names to search
            n = self.formation.robots
            text = ref.strip() if isinstance(ref, str) else ""
            if text[:1] == "r" and text[1:].isdigit() and text[1:2] != "0" and int(text[1:]) <= n:
                return int(text[1:]) - 1
            if text.isdigit():
                ref = int(text)
            if isinstance(ref, int) and not isinstance(ref, bool):
                if 1 <= ref <= n:
                    return ref - 1
                raise ScenarioError(f"{where}: expected a robot number in 1..{n}; got {ref}")
            raise ScenarioError(f"{where}: no robot named {_short(ref)}; the generated robots are r1, ..., r{n}")
        names = self.robot_names()
        if isinstance(ref, str) and ref not in names and ref.strip().isdigit():
            ref = int(ref.strip())
        if isinstance(ref, int) and not isinstance(ref, bool):
            if 1 <= ref <= len(names):
                return ref - 1
            raise ScenarioError(f"{where}: expected a robot number in 1..{len(names)}; got {ref}")
        if isinstance(ref, str) and ref in names:
            return names.index(ref)
        close = difflib.get_close_matches(str(ref), names, n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        listed = ", ".join(names[:12]) + (f", ... ({len(names)} robots)" if len(names) > 12 else "")
        raise ScenarioError(f"{where}: no robot named {_short(ref)}{hint}; robots are {listed}")

    @property
    def n_robots(self) -> int:
        return self.formation.robots if self.formation is not None else len(self.robots)

    def to_dict(self) -> dict[str, Any]:
        """Plain data (JSON/YAML-ready), every default made explicit -- but ``safety``, ``obstacles`` and
        ``arena`` only when given, so that a scenario without them (its results' metadata, resolved file,
        fingerprints and digests) dumps as before those keys existed."""
        data = self.model_dump(mode="json")
        for key in ("safety", "obstacles", "arena"):
            if not data[key]:
                del data[key]
        return data

    def to_yaml(self) -> str:
        return yaml.safe_dump(self.to_dict(), sort_keys=False, allow_unicode=True)
