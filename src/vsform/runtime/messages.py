"""The runtime's wire format: versioned, validated messages and one key expression per robot and role.

Every message is a UTF-8 JSON object with a schema version ``v`` (:data:`SCHEMA_VERSION`), the run id
``run`` and a ``kind`` tag; it is decoded by :func:`decode` into one of the pydantic models below
(unknown keys, wrong types, non-finite numbers, a wrong version, another run, or a key expression that
names another robot than the payload are all rejected with :class:`MalformedMessageError`). Floats are
written with the shortest repr that round-trips, so a float sent is the float received, bit for bit.

Key expressions (robot numbers 1-based, as everywhere in vsform's user-facing text)::

    vsform/<run>/robot/<i>/pose        world  -> agent i    PoseMsg     the camera's latest pose, one per sample
    vsform/<run>/robot/<i>/state/<j>   agent j -> agent i   StateMsg    j's error (14) (+ rate (33)), for neighbour i
    vsform/<run>/robot/<i>/ack/<j>     agent j -> agent i   AckMsg      what j has heard (the handshake)
    vsform/<run>/robot/<i>/cmd         agent i -> world     CommandMsg  wheel command of robot i
    vsform/<run>/robot/<i>/report      agent i -> recorder  AgentReport its counters, at the end
    vsform/<run>/world/truth           world  -> recorder   TruthMsg    true state on the output grid
    vsform/<run>/world/event           any    -> recorder   EventMsg    faults and other events
    vsform/<run>/world/done            world  -> all        DoneMsg     the run is over (complete or stopped)
    vsform/<run>/control/stop          launcher -> all      StopMsg     stop now (Ctrl-C)

A robot's messages to its neighbours are addressed: robot j sends its state to each neighbour i on
i's key ``robot/<i>/state/<j>``, and agent i subscribes to ``robot/<i>/state/*`` -- so a message that
reaches i from a robot that is not its neighbour is a real anomaly (a robot with another graph, a
stray process), which i ignores and counts. The sender named in the key must be the message's
``robot`` (else the message is malformed).

Liveliness tokens (Zenoh's, withdrawn by the router when a process dies, even by SIGKILL)::

    vsform/<run>/alive/robot/<i>          agent i is up (declared after its subscribers)
    vsform/<run>/ready/robot/<i>/<digest> agent i sees the world and its neighbours, for this scenario
    vsform/<run>/alive/world, vsform/<run>/alive/recorder, vsform/<run>/alive/launcher
    vsform/<run>/ready/recorder/<digest>

Roles (:func:`may_publish`, the policy that :mod:`vsform.runtime.security` enforces on every message
received, and Zenoh's access control on the links): the world alone publishes poses, truth and done;
agent i (role ``agent-<i>``) alone publishes ``robot/<i>/cmd``, ``robot/<*>/state/<i>``,
``robot/<*>/ack/<i>`` and ``robot/<i>/report``; the world and the agents publish events (an event names
its source, which must be its sender: :func:`decode` with ``sender``); the launcher alone publishes
the stop; the recorder publishes nothing.
"""

from __future__ import annotations

import hashlib
import json
import re
from typing import Annotated, Any, Literal, TypeVar, overload

from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, ValidationError

from vsform.errors import CommunicationError

SCHEMA_VERSION = 1
"""Version of the message schema; a message of another version is malformed."""

RUN_ID = re.compile(r"^[A-Za-z0-9_-]{1,64}$")
PREFIX = "vsform"

Finite = float  # with allow_inf_nan=False below: NaN and infinities are rejected
Vec2 = tuple[Finite, Finite]
Vec3 = tuple[Finite, Finite, Finite]


class MalformedMessageError(CommunicationError):
    """A payload that is not a valid message of this schema, run and key expression."""


class BaseMessage(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, strict=False)

    v: Literal[1] = Field(1, description="schema version (SCHEMA_VERSION)")
    run: str = Field(pattern=RUN_ID.pattern, description="run id")

    def encode(self) -> bytes:
        """UTF-8 JSON of this message."""
        return self.model_dump_json().encode()


class PoseMsg(BaseMessage):
    """The camera's view of robot ``robot`` at control instant ``k`` (time ``t``), sent by the world.

    ``state`` is the last pose frame received for the robot (x, y, theta), plus the odometry velocity
    (v, omega) for the dynamic law; null until a frame of every robot has arrived (the sampled loop's
    controller waits for them all). ``frame_time`` is when that frame was taken. ``members`` are the
    robots whose agents take part in this step (lockstep waits only for them).
    """

    kind: Literal["pose"] = "pose"
    robot: int = Field(ge=1)
    k: int = Field(ge=0)
    t: Finite = Field(ge=0)
    state: list[Finite] | None = Field(None, min_length=3, max_length=5)
    frame_time: Finite | None = None
    members: list[int] = Field(default_factory=list)


class StateMsg(BaseMessage):
    """Robot ``robot``'s own error (14) at control instant ``k`` and, for the dynamic law, its error
    rate (33) (both null while it has no pose yet); ``hears`` maps each neighbour to the control
    instant of the latest message the sender has received from it (-1: none)."""

    kind: Literal["state"] = "state"
    robot: int = Field(ge=1)
    k: int = Field(ge=0)
    t: Finite = Field(ge=0)
    error: Vec3 | None
    rate: Vec3 | None = None
    hears: dict[int, int] = Field(default_factory=dict)
    pose: list[Finite] | None = Field(None, min_length=3, max_length=5, description="the sender's measured state "
                                      "(x, y, theta[, v, omega]) at instant k, for its neighbours' safety filters "
                                      "(vsform.sim.safety); null without safety or before its first pose")


class AckMsg(BaseMessage):
    """What robot ``robot`` has heard after the messages of instant ``k`` were delivered: the
    handshake of the ``drop_both`` timeout policy (see :mod:`vsform.sim.network`)."""

    kind: Literal["ack"] = "ack"
    robot: int = Field(ge=1)
    k: int = Field(ge=0)
    hears: dict[int, int]


class CommandMsg(BaseMessage):
    """Robot ``robot``'s command computed at control instant ``k``: the wheel speeds (kinematic law) or
    wheel torques (dynamic law) (right, left) for a robot with a profile, and the body command they
    make, (v, omega) [m/s, rad/s] or (F, tau) [N, N m] (for a robot without a profile, the law's output)."""

    kind: Literal["cmd"] = "cmd"
    robot: int = Field(ge=1)
    k: int = Field(ge=0)
    t: Finite = Field(ge=0)
    body: Vec2
    wheels: Vec2 | None = None
    saturated: bool = False


class TruthMsg(BaseMessage):
    """The true plant at output sample ``index`` (time ``t``): state (N, 3|5), velocity (v, omega)
    (N, 2), and the input held (N, 2)."""

    kind: Literal["truth"] = "truth"
    index: int = Field(ge=0)
    t: Finite = Field(ge=0)
    state: list[list[Finite]]
    velocity: list[Vec2]
    applied: list[Vec2]


class EventMsg(BaseMessage):
    """Something that happened at simulated time ``t``: a fault detected, a robot stopped, a join..."""

    kind: Literal["event"] = "event"
    t: Finite
    source: str = Field(max_length=64)
    what: str = Field(max_length=64)
    robot: int | None = None
    detail: str = Field("", max_length=2000)


class AgentReport(BaseMessage):
    """An agent's counters at the end of its run."""

    kind: Literal["report"] = "report"
    robot: int = Field(ge=1)
    counts: dict[str, int | float]
    last_step: int
    notes: dict[str, list[str]] = Field(default_factory=dict, description="why the first dropped messages were")
    security: dict[str, Any] | None = Field(None, description="its message checks (None: an insecure run)")


class DoneMsg(BaseMessage):
    """The world's last word: whether the run reached its duration, where it ended, its counters."""

    kind: Literal["done"] = "done"
    complete: bool
    t_end: Finite
    samples: int = Field(ge=0)
    counts: dict[str, Any]


class StopMsg(BaseMessage):
    """Stop the run now (the launcher on Ctrl-C)."""

    kind: Literal["stop"] = "stop"
    reason: str = Field("", max_length=200)


Message = Annotated[
    PoseMsg | StateMsg | AckMsg | CommandMsg | TruthMsg | EventMsg | AgentReport | DoneMsg | StopMsg,
    Field(discriminator="kind"),
]
_ADAPTER: TypeAdapter[BaseMessage] = TypeAdapter(Message)
M = TypeVar("M", bound=BaseMessage)
MAX_PAYLOAD = 4 << 20


@overload
def decode(payload: bytes, *, run: str, key: str | None = None, expect: type[M], sender: str | None = None) -> M: ...
@overload
def decode(payload: bytes, *, run: str, key: str | None = None, expect: None = None,
           sender: str | None = None) -> BaseMessage: ...
def decode(payload: bytes, *, run: str, key: str | None = None, expect: type[BaseMessage] | None = None,
           sender: str | None = None) -> BaseMessage:
    """Decode and validate one message.

    Parameters
    ----------
    payload : the bytes received
    run : the run id this process belongs to; a message of another run is malformed
    key : the key expression it arrived on; a robot key (``.../robot/<i>/...``) must carry robot i
    expect : the model the key expression promises (e.g. :class:`StateMsg` on ``.../state``)
    sender : the authenticated role that sent it (``world``, ``agent-3``...; None in an insecure run):
        an event must name its sender as its source (:func:`event_source`)

    Raises
    ------
    MalformedMessageError
        Naming what is wrong (not JSON, a field, the version, the run, the robot).
    """
    if len(payload) > MAX_PAYLOAD:
        raise MalformedMessageError(f"payload of {len(payload)} bytes exceeds {MAX_PAYLOAD}")
    try:
        raw = json.loads(payload)
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise MalformedMessageError(f"not JSON: {exc}") from None
    if not isinstance(raw, dict):
        raise MalformedMessageError(f"expected a JSON object; got {type(raw).__name__}")
    if type(raw.get("v")) is not int or raw.get("v") != SCHEMA_VERSION:  # (true == 1 in Python)
        raise MalformedMessageError(f"schema version {raw.get('v')!r}; this build reads version {SCHEMA_VERSION}")
    if raw.get("run") != run:
        raise MalformedMessageError(f"run {raw.get('run')!r}; expected {run!r}")
    try:
        # strict: a wrong JSON type ("2" for a robot, true for a number) is malformed, never coerced
        msg = _ADAPTER.validate_json(payload, strict=True)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"])
        raise MalformedMessageError(f"{where}: {first['msg']}") from None
    if expect is not None and not isinstance(msg, expect):
        raise MalformedMessageError(f"expected a {expect.__name__} message; got kind {raw.get('kind')!r}")
    if key is not None:
        robot = sender_of_key(key)
        said = getattr(msg, "robot", robot)  # the messages of a robot key name their robot; others have none
        if robot is not None and said != robot:
            raise MalformedMessageError(f"key {key} is robot {robot}'s; the message says robot {said}")
    if sender is not None and isinstance(msg, EventMsg):
        source, robot = event_source(sender)
        if msg.source != source or (robot is not None and msg.robot != robot):
            raise MalformedMessageError(f"an event sent by {sender} says it comes from {msg.source!r} "
                                        f"(robot {msg.robot})")
    return msg


# -------------------------------------------------------------------------------------------- roles
WORLD, RECORDER, LAUNCHER = "world", "recorder", "launcher"
ROLE = re.compile(r"^(world|recorder|launcher|agent-[1-9][0-9]{0,8})$")


def agent_role(robot: int) -> str:
    """The role of robot ``robot``'s agent (1-based): ``agent-<robot>``."""
    return f"agent-{int(robot)}"


def roles_of(n_robots: int) -> list[str]:
    """Every role of a run of ``n_robots`` robots."""
    return [WORLD, RECORDER, LAUNCHER, *(agent_role(r) for r in range(1, n_robots + 1))]


def event_source(role: str) -> tuple[str, int | None]:
    """The ``source`` (and ``robot``) an event of this sender names: 'world', or 'agent 3' with robot 3."""
    if role.startswith("agent-"):
        return f"agent {role[6:]}", int(role[6:])
    return role, None


def may_publish(role: str, key: str, run: str) -> bool:
    """Whether the process of ``role`` may publish on key expression ``key`` of run ``run`` (the module
    docstring's roles). Wildcards in ``key`` are never allowed: a received sample names one key."""
    parts = key.split("/")
    if len(parts) < 4 or parts[0] != PREFIX or parts[1] != run or any("*" in p or "$" in p for p in parts):
        return False
    rest = parts[2:]
    if role == WORLD:
        return (rest in (["world", "truth"], ["world", "event"], ["world", "done"])
                or (len(rest) == 3 and rest[0] == "robot" and rest[1].isdigit() and rest[2] == "pose"))
    if role == LAUNCHER:
        return rest == ["control", "stop"]
    if role.startswith("agent-") and ROLE.match(role):
        me = role[6:]
        return (rest == ["world", "event"] or rest in (["robot", me, "cmd"], ["robot", me, "report"])
                or (len(rest) == 4 and rest[0] == "robot" and rest[1].isdigit() and rest[2] in ("state", "ack")
                    and rest[3] == me))
    return False  # the recorder only listens; an unknown role says nothing


# --------------------------------------------------------------------------------------------- keys
def check_run_id(run: str) -> str:
    """A run id usable in key expressions: letters, digits, '_' and '-', at most 64 characters."""
    if not RUN_ID.match(run):
        raise ValueError(f"run id: expected 1-64 letters, digits, '_' or '-'; got {run!r}")
    return run


def robot_key(run: str, robot: int, topic: Literal["pose", "cmd", "report"]) -> str:
    """``vsform/<run>/robot/<robot>/<topic>`` (robot 1-based)."""
    return f"{PREFIX}/{run}/robot/{int(robot)}/{topic}"


def link_key(run: str, receiver: int, sender: int | str, topic: Literal["state", "ack"]) -> str:
    """``vsform/<run>/robot/<receiver>/<topic>/<sender>``: a message of robot ``sender`` for its neighbour
    ``receiver`` (``sender`` '*': the receiver's whole inbox of that topic)."""
    return f"{PREFIX}/{run}/robot/{int(receiver)}/{topic}/{sender}"


def robots_key(run: str, topic: str) -> str:
    """The wildcard ``vsform/<run>/robot/*/<topic>`` (every robot's)."""
    return f"{PREFIX}/{run}/robot/*/{topic}"


def world_key(run: str, topic: Literal["truth", "event", "done"]) -> str:
    return f"{PREFIX}/{run}/world/{topic}"


def stop_key(run: str) -> str:
    return f"{PREFIX}/{run}/control/stop"


def alive_key(run: str, role: str, robot: int | None = None) -> str:
    """Liveliness token of a process: ``vsform/<run>/alive/<role>[/<robot>]``."""
    return f"{PREFIX}/{run}/alive/{role}" + (f"/{int(robot)}" if robot is not None else "")


def ready_key(run: str, role: str, digest: str, robot: int | None = None) -> str:
    """Readiness token: ``vsform/<run>/ready/<role>[/<robot>]/<digest>``."""
    return f"{PREFIX}/{run}/ready/{role}" + (f"/{int(robot)}" if robot is not None else "") + f"/{digest}"


def sender_of_key(key: str) -> int | None:
    """The robot that may publish on a key: i for ``.../robot/<i>/<topic>``, j for
    ``.../robot/<i>/<topic>/<j>``; None for other keys, -1 where the segment is not a number."""
    parts = key.split("/")
    if len(parts) < 5 or parts[2] != "robot":
        return None
    seg = parts[5] if len(parts) >= 6 else parts[3]
    return int(seg) if seg.isdigit() else -1


def parse_token(key: str) -> tuple[str, str, int | None, str | None]:
    """(kind, role, robot, digest) of a liveliness key ``vsform/<run>/<alive|ready>/<role>[/<i>][/<digest>]``."""
    parts = key.split("/")[2:]
    kind, role = parts[0], parts[1] if len(parts) > 1 else ""
    rest = parts[2:]
    robot = int(rest[0]) if rest and rest[0].isdigit() and (role == "robot") else None
    if robot is not None:
        rest = rest[1:]
    return kind, role, robot, (rest[0] if rest else None)


def scenario_digest(data: dict[str, Any]) -> str:
    """First 16 hex digits of the SHA-256 of a resolved scenario's canonical JSON: every process of a
    run must hold the same scenario."""
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()[:16]
