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

import copy
import difflib
import math
import re
import tomllib
import types
import typing
from collections.abc import Sequence
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, ValidationError, model_validator
from pydantic_core import PydanticCustomError

from vsform.sim.baselines import LeaderFollower, check_leader_follower
from vsform.errors import ExpressionError, ScenarioError
from vsform.errors import short_repr as _short
from vsform.expr import parse_expression
from vsform.sim.network import Network, check_network
from vsform.config.profiles import RobotProfile
from vsform.config.realistic import Actuation, Plant, Sensing, check_realistic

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
        parse_expression(value)
    except ExpressionError as exc:
        raise _fail("vs_expression", "{why}", why=str(exc)) from None
    return value


def _const(value: Any) -> Any:
    if isinstance(value, bool) or not isinstance(value, int | float | str):
        raise _fail("vs_constant", "expected a number or a constant expression such as 'pi/3'; got {got}",
                    got=_short(value))
    try:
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


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True, allow_inf_nan=False)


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
    """Settings of scipy's solve_ivp."""

    method: Literal["LSODA", "DOP853", "RK45", "RK23", "Radau", "BDF"] = Field("LSODA", description="solve_ivp method")
    rtol: Real = Field(1e-9, gt=0, lt=1, description="relative tolerance")
    atol: Real = Field(1e-9, gt=0, description="absolute tolerance")
    max_step: Real | None = Field(None, gt=0, description="largest step [s] (default: unlimited)")


class Scenario(_Model):
    """A complete scenario."""

    name: str = Field("scenario", description="name of the scenario, used in outputs")
    description: str = Field("", description="free text")
    seed: Int = Field(0, ge=0, description="seed of every random choice (numpy default_rng)")
    duration: Real = Field(gt=0, description="simulated time [s], from t = 0")
    output_step: Real = Field(0.1, gt=0, description="step of the output time grid [s]")
    law: Literal["kinematic", "dynamic"] = Field("kinematic", description="kinematic law (16) or dynamic law (36)")
    tracking_only: bool = Field(False, description="set every coupling gain to 0 (the single-robot tracking law)")
    reference: Annotated[UnicycleCentre | PathCentre, BeforeValidator(_infer_reference_type)] = Field(
        discriminator="type", description="the virtual centre's trajectory (type inferred from the keys when "
        "not given: v/omega: unicycle, x/y: path)"
    )
    defaults: RobotDefaults = Field(RobotDefaults(), description="values every robot takes unless it states its own")
    robots: list[Robot] = Field(min_length=1, description="the robots, in order (robot 1 first)")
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
        None, description="imperfect communication (vsform.sim.network): per-link delay, jitter, loss, bursts, failures, "
        "switching topologies, timeout policy; needs sample_period. null: every robot knows its neighbours' errors",
    )
    leader_follower: LeaderFollower | None = Field(
        None, description="run the leader-follower baseline (Desai et al. 2001, vsform.sim.baselines) instead of the "
        "coupled law; null: the coupled law",
    )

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
    def _check_references(self) -> Scenario:
        names = self.robot_names()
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
            from vsform.core.graph import topology_edges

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
        from vsform.expr import first_undefined_time

        ref = self.reference
        fields: list[tuple[str, float | str, int]] = (
            [("reference.v", ref.v, 2), ("reference.omega", ref.omega, 2)] if isinstance(ref, UnicycleCentre)
            else [("reference.x", ref.x, 3), ("reference.y", ref.y, 3)]
        )
        for k, r in enumerate(self.robots):
            fields += [(f"robots[{k + 1}].place[{c + 1}]", r.place[c], 3) for c in range(2)]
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
        return [r.name if r.name is not None else f"r{k + 1}" for k, r in enumerate(self.robots)]

    def robot_index(self, ref: int | str, where: str) -> int:
        """0-based index of a robot referred to by 1-based number or by name (a numeric text is a number).

        Raises
        ------
        ScenarioError
            Naming ``where``, when no robot has that number or name.
        """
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
        return len(self.robots)

    def to_dict(self) -> dict[str, Any]:
        """Plain data (JSON/YAML-ready), every default made explicit."""
        return self.model_dump(mode="json")

    def to_yaml(self) -> str:
        return yaml.safe_dump(self.to_dict(), sort_keys=False, allow_unicode=True)


# ---------------------------------------------------------------------------------------------------
# The schema, walked: field paths of errors, tuple labels, known keys, and types for --set coercion.
# ---------------------------------------------------------------------------------------------------

_TYPE_TAGS = {"float", "int", "str", "bool", "none", "list", "tuple", "dict"}


def _strip(ann: Any) -> Any:
    """``Annotated[X, ...]`` -> ``X``."""
    while typing.get_origin(ann) is Annotated:
        ann = typing.get_args(ann)[0]
    return ann


def _is_union(ann: Any) -> bool:
    return typing.get_origin(ann) in (typing.Union, types.UnionType)


def _members(ann: Any) -> list[Any]:
    """Members of a union other than None (a non-union is its own single member)."""
    ann = _strip(ann)
    if _is_union(ann):
        return [_strip(a) for a in typing.get_args(ann) if a is not type(None)]
    return [ann]


def _is_model(ann: Any) -> bool:
    return isinstance(ann, type) and issubclass(ann, BaseModel)


def _tag_of(model: Any) -> Any:
    field = model.model_fields.get("type")
    return field.default if field is not None else None


def _descend(ann: Any, part: Any) -> tuple[Any, bool]:
    """The annotation one step below ``ann`` along ``part``; second item: whether the step is a union tag
    (a part of pydantic's location that is not part of the user's path)."""
    members = _members(ann)
    if isinstance(part, str) and len(members) > 1:
        for m in members:
            if _is_model(m) and _tag_of(m) == part:
                return m, True
        for m in members:
            name = getattr(m, "__name__", None) or str(m)
            if part == name or part.split("[")[0] in _TYPE_TAGS or part.startswith(("function-", "literal[")):
                return (m if part == name else None), True
    for m in members:
        if _is_model(m) and isinstance(part, str):
            if part in m.model_fields:
                return m.model_fields[part].annotation, False
            return None, False
        origin = typing.get_origin(m)
        if isinstance(part, int) and origin in (list, tuple, Sequence):
            args = typing.get_args(m)
            if origin is tuple and args and args[-1] is not Ellipsis:
                return (args[part] if part < len(args) else None), False
            return (args[0] if args else None), False
        if isinstance(part, str) and origin is dict:
            return typing.get_args(m)[1], False
    if isinstance(part, str) and (part.split("[")[0] in _TYPE_TAGS or part.startswith("function-")):
        return None, True
    return None, False


def _field_info(model: Any, loc: Sequence[Any]) -> Any:
    """The pydantic FieldInfo of the last key of ``loc`` (or None)."""
    ann: Any = model
    info = None
    for part in loc:
        for m in _members(ann):
            if _is_model(m) and isinstance(part, str) and part in m.model_fields:
                info = m.model_fields[part]
                break
        else:
            if not isinstance(part, int):
                info = None
        ann, _ = _descend(ann, part)
    return info


def _user_loc(model: Any, loc: Sequence[Any]) -> tuple[list[Any], list[Any]]:
    """Pydantic's location -> (the user's path parts, the annotation at each part)."""
    ann: Any = model
    parts: list[Any] = []
    anns: list[Any] = []
    for part in loc:
        nxt, is_tag = _descend(ann, part) if ann is not None else (None, False)
        if is_tag:
            ann = nxt
            continue
        parts.append(part)
        anns.append(nxt)
        ann = nxt
    return parts, anns


def format_path(parts: Sequence[Any]) -> str:
    """``('robots', 1, 'pose')`` -> ``robots[2].pose`` (list indices shown 1-based)."""
    out = ""
    for part in parts:
        if isinstance(part, int):
            out += f"[{part + 1}]"
        else:
            out += f".{part}" if out else str(part)
    return out


def _labels(info: Any) -> str:
    """The ``(x, y, theta)`` of a field's description, if any."""
    desc = getattr(info, "description", None) or ""
    m = re.search(r"\(([^()]*,[^()]*)\)", desc)
    return f" ({m.group(1)})" if m else ""


def _known_keys(model: Any, parts: Sequence[Any]) -> list[str]:
    """Field names valid at the mapping that holds the last of ``parts``."""
    ann: Any = model
    for part in parts[:-1]:
        ann, _ = _descend(ann, part)
        if ann is None:
            return []
    keys: list[str] = []
    for m in _members(ann):
        if _is_model(m):
            keys += [k for k in m.model_fields if k not in keys]
    return keys


def _literal_values(ann: Any) -> list[Any]:
    out: list[Any] = []
    for m in _members(ann):
        if typing.get_origin(m) is Literal:
            out += list(typing.get_args(m))
    return out


def _lookup(data: Any, loc: Sequence[Any]) -> Any:
    cur = data
    for part in loc:
        try:
            cur = cur[part]
        except (KeyError, IndexError, TypeError):
            return None
    return cur


def _bound_text(kind: str, ctx: dict[str, Any]) -> str:
    sym = {"greater_than": ">", "greater_than_equal": ">=", "less_than": "<", "less_than_equal": "<="}[kind]
    key = {"greater_than": "gt", "greater_than_equal": "ge", "less_than": "lt", "less_than_equal": "le"}[kind]
    bound = ctx.get(key)
    shown = f"{bound:g}" if isinstance(bound, int | float) else str(bound)
    return f"expected a number {sym} {shown}"


def _message(err: Any, model: Any, data: Any, parts: list[Any], anns: list[Any]) -> tuple[list[Any], str]:
    """The user's path and the sentence for one pydantic error."""
    kind = err["type"]
    got = err.get("input")
    ctx = err.get("ctx") or {}
    ann = anns[-1] if anns else model
    info = _field_info(model, parts) if parts else None
    parent_info = _field_info(model, parts[:-1]) if len(parts) > 1 else None
    parent_ann = anns[-2] if len(anns) > 1 else model

    def tuple_len(members: Any) -> int | None:
        for m in _members(members):
            args = typing.get_args(m)
            if typing.get_origin(m) is tuple and args and args[-1] is not Ellipsis:
                return len(args)
        return None

    def items(n: int, members: Any) -> str:
        m = _members(members)[0]
        args = [_strip(a) for a in typing.get_args(m)]
        numeric = all(set(_members(a)) & {float, int} for a in args)
        return f"{n} number{'s' if n != 1 else ''}" if numeric else f"{n} item{'s' if n != 1 else ''}"

    # a fixed-length tuple (pose, place, ...) given the wrong number of items
    if kind == "missing" and parts and isinstance(parts[-1], int) and tuple_len(parent_ann):
        n = tuple_len(parent_ann)
        value = _lookup(data, parts[:-1]) if data is not None else None
        have = len(value) if isinstance(value, list | tuple) else "fewer"
        return parts[:-1], f"expected {items(n, parent_ann)}{_labels(parent_info)}; got {have}"  # type: ignore[arg-type]
    if kind in ("too_long", "too_short", "tuple_too_long", "tuple_too_short") and tuple_len(ann):
        n = tuple_len(ann)
        return parts, f"expected {items(n, ann)}{_labels(info)}; got {ctx.get('actual_length', '?')}"  # type: ignore[arg-type]
    if kind == "too_short":
        return parts, f"expected at least {ctx.get('min_length')} item(s); got {ctx.get('actual_length')}"
    if kind == "too_long":
        return parts, f"expected at most {ctx.get('max_length')} item(s); got {ctx.get('actual_length')}"
    if kind == "extra_forbidden":
        known = _known_keys(model, parts)
        close = difflib.get_close_matches(str(parts[-1]), known, n=1, cutoff=0.5)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        return parts, (f"unknown key{hint}; known keys here: {', '.join(known)}" if known else "unknown key")
    if kind == "missing":
        return parts, "required field missing"
    if kind == "union_tag_invalid":
        tags = [t for t in (_tag_of(m) for m in _members(ann) if _is_model(m)) if t is not None]
        close = difflib.get_close_matches(str(ctx.get("tag")), [str(t) for t in tags], n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        return [*parts, "type"], f"expected one of {', '.join(map(repr, tags))}; got {_short(ctx.get('tag'))}{hint}"
    if kind == "union_tag_not_found":
        return parts, "expected a 'type' key: 'unicycle' (keys v, omega, start) or 'path' (keys x, y)"
    if kind == "literal_error":
        values = _literal_values(ann)
        close = difflib.get_close_matches(str(got), [str(v) for v in values], n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        return parts, f"expected one of {', '.join(map(repr, values))}; got {_short(got)}{hint}"
    if kind in ("greater_than", "greater_than_equal", "less_than", "less_than_equal"):
        return parts, f"{_bound_text(kind, ctx)}; got {_short(got)}"
    if kind == "finite_number":
        return parts, f"expected a finite number; got {_short(got)}"
    if kind in ("float_type", "float_parsing"):
        return parts, f"expected a number; got {_short(got)}"
    if kind in ("int_type", "int_parsing", "int_from_float"):
        return parts, f"expected a whole number; got {_short(got)}"
    if kind in ("bool_type", "bool_parsing"):
        return parts, f"expected true or false; got {_short(got)}"
    if kind in ("string_type",):
        return parts, f"expected text; got {_short(got)}"
    if kind in ("list_type", "tuple_type"):
        n = tuple_len(ann)
        what = f"a list of {items(n, ann)}{_labels(info)}" if n else "a list"
        return parts, f"expected {what}; got {_short(got)}"
    if kind in ("model_type", "model_attributes_type", "dict_type"):
        keys = _known_keys(model, [*parts, "?"])
        what = f" (keys {', '.join(keys)})" if keys else ""
        return parts, f"expected a mapping of keys{what}; got {_short(got)}"
    text = err["msg"]
    if text.startswith("Value error, "):
        text = text[len("Value error, "):]
    elif kind.startswith("vs_") or kind == "value_error":
        pass
    elif got is not None:
        text = f"{text}; got {_short(got)}"
    return parts, text


def format_validation_error(
    exc: ValidationError,
    source: str,
    model: type[BaseModel] | None = None,
    data: Any = None,
    max_lines: int = 20,
) -> str:
    """One line per problem: ``source: field.path: rule; got value``.

    Parameters
    ----------
    exc : the pydantic error
    source : the file (or other origin) named first on every line
    model : the model validated (default :class:`Scenario`)
    data : the data validated (used to count the items of a short list)
    max_lines : at most this many lines, then a count of the rest
    """
    model = model or Scenario
    seen: dict[str, str] = {}
    under: list[str] = []
    listed: set[str] = set()
    for err in exc.errors():
        parts, anns = _user_loc(model, err["loc"])
        parts, text = _message(err, model, data, parts, anns)
        if err["type"] == "extra_forbidden":
            parent = format_path(parts[:-1])
            if parent in listed:  # the known keys of a mapping are listed once
                text = text.split("; known keys here: ")[0]
            listed.add(parent)
        path = format_path(parts)
        if not path and re.match(r"^[\w.\[\]]+: ", text):
            path, text = text.split(": ", 1)
        if path in seen or any(path.startswith(u + "[") or path.startswith(u + ".") for u in under):
            continue
        if "expected" in text and path and text.startswith("expected") and "number" in text and "got" in text:
            under.append(path)
        seen[path] = text
    lines = [f"{source}: {p}: {t}" if p else f"{source}: {t}" for p, t in seen.items()]
    if len(lines) > max_lines:
        lines = [*lines[:max_lines], f"{source}: ... and {len(lines) - max_lines} more problem(s)"]
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------------
# --set key.path=value overrides
# ---------------------------------------------------------------------------------------------------

_SEGMENT = re.compile(r"\s*(?:\.?\s*([A-Za-z_][A-Za-z0-9_]*|\d+)|\[\s*([^\[\]]+?)\s*\])\s*")


def parse_override(text: str) -> tuple[list[str | int], str]:
    """Split ``key.path=value`` into path parts and the value text.

    Path parts are keys (``graph.coupling.ct_x``), 1-based indices (``robots[2]``, ``robots.2``) and robot
    names in brackets (``robots[leader]``); indices and names are resolved against the data later.

    Raises
    ------
    ScenarioError
        If there is no ``=`` or the path is malformed.
    """
    if not isinstance(text, str) or "=" not in text:
        raise ScenarioError(f"--set {_short(text)}: expected key.path=value, e.g. --set duration=20")
    key, value = text.split("=", 1)
    key = key.strip()
    parts: list[str | int] = []
    pos = 0
    while pos < len(key):
        m = _SEGMENT.match(key, pos)
        if not m or m.end() == pos or (pos == 0 and key.startswith(".")):
            raise ScenarioError(f"--set {_short(text)}: malformed key path {key!r} at {key[pos:]!r}; "
                                "expected e.g. robots[2].gains.c_x")
        name, bracket = m.group(1), m.group(2)
        token = name if name is not None else bracket
        if token.isdigit():
            if int(token) < 1:
                raise ScenarioError(f"--set {_short(text)}: indices are 1-based; got {token}")
            parts.append(int(token))
        else:
            parts.append(token)
        pos = m.end()
    if not parts or isinstance(parts[0], int):
        raise ScenarioError(f"--set {_short(text)}: expected a key path such as duration or robots[2].pose")
    return parts, value


def _wants_text(ann: Any) -> bool:
    """Whether a field takes text as it is (names, descriptions, literals)."""
    members = _members(ann)
    return bool(members) and all(m is str or typing.get_origin(m) is Literal for m in members)


def _accepts_text(ann: Any) -> bool:
    return any(m is str for m in _members(ann))


def _coerce(value_text: str, ann: Any, where: str) -> Any:
    """The value of a ``--set``, typed by the schema: YAML for numbers/lists/mappings, text for text."""
    if ann is not None and _wants_text(ann):
        return value_text.strip()
    try:
        value = yaml.safe_load(value_text) if value_text.strip() else None
    except yaml.YAMLError as exc:
        raise ScenarioError(f"{where}: invalid value: {exc}".replace("\n", " ")) from None
    if ann is not None and _accepts_text(ann) and (value is None or isinstance(value, bool)) and value_text.strip():
        return value_text.strip()
    return value


def apply_overrides(
    data: dict[str, Any], overrides: Sequence[str], model: type[BaseModel] | None = None
) -> dict[str, Any]:
    """A copy of ``data`` with every ``key.path=value`` of ``overrides`` set, in order.

    Values are YAML (``5``, ``[1, 2, pi/3]``, ``{c_x: 2}``), typed by the schema: a text field keeps the text
    as written. List items are numbered from 1, robots may be named (``robots[leader].mass=2``), and
    the index one past the end appends. Nothing is evaluated: expressions stay text, checked later by
    the same validation as a file.

    Raises
    ------
    ScenarioError
        Naming the override, if its path does not fit the data.
    """
    model = model or Scenario
    out = copy.deepcopy(data)
    for text in overrides:
        parts, value_text = parse_override(text)
        where = f"--set {_short(text)}"
        cur: Any = out
        ann: Any = model
        user: list[Any] = []
        for k, part in enumerate(parts):
            last = k == len(parts) - 1
            if isinstance(cur, list):
                if isinstance(part, str):
                    names = [(r.get("name") if isinstance(r, dict) else None) or f"r{n + 1}" for n, r in enumerate(cur)]
                    if part not in names:
                        close = difflib.get_close_matches(part, names, n=1)
                        hint = f" (did you mean {close[0]!r}?)" if close else ""
                        listed = ", ".join(names[:12]) + (", ..." if len(names) > 12 else "")
                        raise ScenarioError(f"{where}: {format_path(user)} has no item named {part!r}{hint}; "
                                            f"names are {listed}")
                    idx = names.index(part)
                else:
                    idx = part - 1
                    if idx > len(cur):
                        raise ScenarioError(f"{where}: {format_path(user)} has {len(cur)} item(s); expected an "
                                            f"index in 1..{len(cur)} (or {len(cur) + 1} to append)")
                ann, _ = _descend(ann, idx) if ann is not None else (None, False)
                user.append(idx)
                if last:
                    value = _coerce(value_text, ann, where)
                    if idx == len(cur):
                        cur.append(value)
                    else:
                        cur[idx] = value
                elif idx == len(cur):
                    cur.append({} if isinstance(parts[k + 1], str) else [])
                    cur = cur[idx]
                else:
                    cur = cur[idx]
            elif isinstance(cur, dict):
                if isinstance(part, int):
                    raise ScenarioError(f"{where}: {format_path(user) or 'the scenario'} is a mapping of keys, "
                                        f"not a list; got index {part}")
                ann, _ = _descend(ann, part) if ann is not None else (None, False)
                user.append(part)
                if last:
                    cur[part] = _coerce(value_text, ann, where)
                else:
                    if part not in cur or cur[part] is None:
                        cur[part] = {} if isinstance(parts[k + 1], str) else []
                    cur = cur[part]
            else:
                raise ScenarioError(f"{where}: {format_path(user)} is {_short(cur)}, which has no "
                                    f"{'item' if isinstance(part, int) else 'key'} {part!r}")
    return out


def _blame(lines: str, overrides: Sequence[str], source: str) -> str:
    """Add ``(from --set ...)`` to the error lines whose field an override set."""
    if not overrides:
        return lines
    paths = []
    for text in overrides:
        try:
            parts, _ = parse_override(text)
        except ScenarioError:
            continue
        paths.append((re.sub(r"\[[^\]]*\]|\.\d+", "", ".".join(str(p) if isinstance(p, str) else f"[{p}]"
                                                               for p in parts).replace(".[", "[")), text))
    out = []
    for line in lines.split("\n"):
        rest = line[len(source) + 2:] if line.startswith(source + ": ") else line
        field = re.sub(r"\[\d+\]", "", rest.split(": ", 1)[0])
        hits = [t for p, t in paths if field == p or field.startswith(p + ".") or p.startswith(field + ".")]
        out.append(line + (f" (from --set {_short(hits[-1])})" if hits else ""))
    return "\n".join(out)


# ---------------------------------------------------------------------------------------------------
# Loading
# ---------------------------------------------------------------------------------------------------


def scenario_from_dict(data: Any, source: str = "<scenario>", overrides: Sequence[str] = ()) -> Scenario:
    """Validate plain data into a :class:`Scenario`, after applying ``--set``-style ``overrides``.

    Raises
    ------
    ScenarioError
        Naming ``source``, the field path, the rule and what was received (and the override, if one
        set the field).
    """
    if not isinstance(data, dict):
        raise ScenarioError(f"{source}: expected a mapping of keys at the top level (name: ..., duration: ..., "
                            f"robots: ...); got {type(data).__name__ if data is not None else 'an empty file'}")
    if overrides:
        data = apply_overrides(data, overrides)
    try:
        return Scenario.model_validate(data)
    except ValidationError as exc:
        raise ScenarioError(_blame(format_validation_error(exc, source, data=data), overrides, source)) from None
    except ExpressionError as exc:
        raise ScenarioError(f"{source}: {exc}") from None


class _UniqueKeyLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that refuses a key repeated in one mapping (PyYAML silently keeps the last)."""


def _construct_unique_mapping(loader: _UniqueKeyLoader, node: yaml.MappingNode, deep: bool = False) -> Any:
    seen: dict[Any, int] = {}
    for key_node, _ in node.value:
        if key_node.tag == "tag:yaml.org,2002:merge":
            continue
        key = loader.construct_object(key_node, deep=True)
        try:
            first = seen.setdefault(key, key_node.start_mark.line + 1)
        except TypeError:  # an unhashable key: construct_mapping reports it
            continue
        if first != key_node.start_mark.line + 1:
            raise yaml.constructor.ConstructorError(
                "while constructing a mapping", node.start_mark,
                f"found the key {key!r} twice (first on line {first}); give each key once", key_node.start_mark)
    return loader.construct_mapping(node, deep=deep)


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_unique_mapping)


def read_scenario_data(path: str | Path) -> dict[str, Any]:
    """The plain data of a YAML (``.yaml``/``.yml``) or TOML (``.toml``) scenario file, not yet validated.

    Raises
    ------
    ScenarioError
        If the file is missing, unreadable, too large or not valid YAML/TOML.
    """
    p = Path(path)
    source = str(path)
    if p.suffix.lower() not in (".yaml", ".yml", ".toml"):
        raise ScenarioError(f"{source}: expected a .yaml, .yml or .toml file; got the suffix {p.suffix or '(none)'!r}")
    try:
        size = p.stat().st_size
        if p.is_dir():
            raise ScenarioError(f"{source}: is a directory, not a scenario file")
        if size > MAX_FILE_BYTES:
            raise ScenarioError(f"{source}: file too large ({size} bytes; at most {MAX_FILE_BYTES})")
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ScenarioError(f"{source}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"{source}: cannot read: {exc}") from None
    if p.suffix.lower() == ".toml":
        try:
            data: Any = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ScenarioError(f"{source}: invalid TOML: {exc}") from None
    else:
        try:
            loader = _UniqueKeyLoader(text)  # a SafeLoader subclass: no Python objects
            try:
                data = loader.get_single_data()
            finally:
                loader.dispose()
        except yaml.YAMLError as exc:
            raise ScenarioError(f"{source}: invalid YAML: {exc}".replace("\n", " ")) from None
    if not isinstance(data, dict):
        raise ScenarioError(f"{source}: expected a mapping of keys at the top level (name: ..., duration: ..., "
                            f"robots: ...); got {type(data).__name__ if data is not None else 'an empty file'}")
    return data


def load_scenario(path: str | Path, overrides: Sequence[str] = ()) -> Scenario:
    """Read a scenario from a YAML (``.yaml``/``.yml``) or TOML (``.toml``) file.

    Parameters
    ----------
    path : the file
    overrides : ``key.path=value`` texts applied before validation (as ``vsform run --set``)

    Raises
    ------
    ScenarioError
        If the file is missing, unreadable, not valid YAML/TOML, or does not satisfy the schema.
    """
    return scenario_from_dict(read_scenario_data(path), str(path), overrides)


# ---------------------------------------------------------------------------------------------------
# Starter files (`vsform new FILE`): the same scenario in YAML and in TOML
# ---------------------------------------------------------------------------------------------------

STARTER_YAML = """\
# A vsform scenario: four robots keep a square while its centre drives a wavy path.
# Check it:  vsform check THIS_FILE        Run it:  vsform run THIS_FILE --out runs/first
# Every key, its type, unit and default: docs/scenario.md. Numbers may be written as constant
# expressions ("pi/3"); places and the centre's motion may be expressions in t (seconds).
name: starter
description: four robots on a ring graph keep a 2 m square (kinematic law (16))
seed: 0                  # seed of every random choice (e.g. graph.topology: random_geometric)
duration: 40             # simulated time [s]
output_step: 0.1         # output grid [s]
law: kinematic           # kinematic (16) | dynamic (36)
tracking_only: false     # true: every coupling gain 0 (robots only track their own places)

reference:               # the virtual centre; type unicycle (v, omega) or path (x(t), y(t))
  type: unicycle
  v: 1.0                 # forward speed v_vc(t) [m/s]; must keep the robots' speeds nonzero
  omega: "0.1 + 0.3*sin(0.4*t)"   # turn rate omega_vc(t) [rad/s]; a straight line (omega = 0) is not PE
  start: [0, 0, 0]       # x, y [m], heading [rad] at t = 0

defaults:                # what every robot takes unless it says otherwise
  gains: {c_x: 1.5, c_y: 15, c_theta: 1.5, c_vx: 4.0, c_vv: 4.0, c_omega: 4.0}   # c_y large: turns are slow
  mass: 1.0              # [kg], dynamic law only
  inertia: 1.0           # [kg m^2], dynamic law only

robots:                  # pose: initial (x [m], y [m], theta [rad]); place: (p_x, p_y) in the centre's frame [m]
  - {name: a, pose: [1.5, 1.2, 0.3], place: [1, 1]}
  - {name: b, pose: [-1.4, 0.6, -0.2], place: [-1, 1]}
  - {name: c, pose: [-0.7, -1.6, "pi/6"], place: [-1, -1]}
  - {name: d, pose: [0.9, -0.8, 0], place: [1, -1], gains: {c_x: 1.5}}   # own gains override defaults

graph:                   # who talks to whom, and how strongly
  topology: ring         # none | path | ring | complete | star | grid | random_geometric
  coupling: {ct_x: 1.0, ct_y: 8.0, ct_theta: 0.5}   # every edge's coupling gains
  edges:                 # extra edges, or the topology's edges with their own gains
    - {between: [a, c], ct_x: 0.5, ct_y: 4.0, ct_theta: 0.2}

perturbations:           # a robot's pose jumps at a time (robot by number or name)
  - {time: 20, robot: b, displacement: [0.8, -0.5], heading: 0.3}

integrator: {method: LSODA, rtol: 1.0e-9, atol: 1.0e-9}
"""

STARTER_TOML = """\
# A vsform scenario: four robots keep a square while its centre drives a wavy path.
# Check it:  vsform check THIS_FILE        Run it:  vsform run THIS_FILE --out runs/first
# Every key, its type, unit and default: docs/scenario.md. Numbers may be written as constant
# expressions ("pi/3"); places and the centre's motion may be expressions in t (seconds).
name = "starter"
description = "four robots on a ring graph keep a 2 m square (kinematic law (16))"
seed = 0                 # seed of every random choice (e.g. graph.topology = "random_geometric")
duration = 40            # simulated time [s]
output_step = 0.1        # output grid [s]
law = "kinematic"        # kinematic (16) | dynamic (36)
tracking_only = false    # true: every coupling gain 0 (robots only track their own places)

[reference]              # the virtual centre; type unicycle (v, omega) or path (x(t), y(t))
type = "unicycle"
v = 1.0                  # forward speed v_vc(t) [m/s]; must keep the robots' speeds nonzero
omega = "0.1 + 0.3*sin(0.4*t)" # turn rate omega_vc(t) [rad/s]; a straight line (omega = 0) is not PE
start = [0, 0, 0]        # x, y [m], heading [rad] at t = 0

[defaults]               # what every robot takes unless it says otherwise
gains = { c_x = 1.5, c_y = 15, c_theta = 1.5, c_vx = 4.0, c_vv = 4.0, c_omega = 4.0 }  # c_y large: turns are slow
mass = 1.0               # [kg], dynamic law only
inertia = 1.0            # [kg m^2], dynamic law only

# pose: initial (x [m], y [m], theta [rad]); place: (p_x, p_y) in the centre's frame [m]
[[robots]]
name = "a"
pose = [1.5, 1.2, 0.3]
place = [1, 1]

[[robots]]
name = "b"
pose = [-1.4, 0.6, -0.2]
place = [-1, 1]

[[robots]]
name = "c"
pose = [-0.7, -1.6, "pi/6"]
place = [-1, -1]

[[robots]]
name = "d"
pose = [0.9, -0.8, 0]
place = [1, -1]
gains = { c_x = 1.5 }    # own gains override defaults

[graph]                  # who talks to whom, and how strongly
topology = "ring"        # none | path | ring | complete | star | grid | random_geometric
coupling = { ct_x = 1.0, ct_y = 8.0, ct_theta = 0.5 }   # every edge's coupling gains
edges = [                # extra edges, or the topology's edges with their own gains
  { between = ["a", "c"], ct_x = 0.5, ct_y = 4.0, ct_theta = 0.2 },
]

[[perturbations]]        # a robot's pose jumps at a time (robot by number or name)
time = 20
robot = "b"
displacement = [0.8, -0.5]
heading = 0.3

[integrator]
method = "LSODA"
rtol = 1.0e-9
atol = 1.0e-9
"""
