"""What every process of a run is told: the run id, the resolved scenario, the clock, the endpoints,
the timeouts, the faults to inject and the run's public security material (its CA certificate and
every process's public signing key; the private parts are in each process's own credentials file,
:mod:`vsform.runtime.security`). One JSON file, written by the launcher (``launch.json`` in the output
directory), read by ``python -m vsform.runtime.<agent|world|recorder> CONFIG --credentials FILE``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from vsform.errors import ScenarioError
from vsform.io import atomic_path
from vsform.runtime.bus import LOOPBACK, BusConfig
from vsform.runtime.messages import RUN_ID

Clock = Literal["lockstep", "realtime"]


class Faults(BaseModel):
    """Faults injected on purpose (robots 1-based; times in simulated seconds).

    ``kill``: the agent of that robot kills itself with SIGKILL at its first control instant at or after
    the time, before it sends anything of that instant (to the others, a crash). ``join``: that robot's
    agent is started only when the run reaches the time (lockstep: the world waits for it there, so
    the run stays deterministic; realtime: it is started then and joins when it is up).
    """

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    kill: dict[int, float] = Field(default_factory=dict, description="robot -> time it is killed [s]")
    join: dict[int, float] = Field(default_factory=dict, description="robot -> time its agent starts [s]")

    @model_validator(mode="after")
    def _times(self) -> Faults:
        for name in ("kill", "join"):
            for r, t in getattr(self, name).items():
                if r < 1 or t < 0:
                    raise ValueError(f"{name}: expected robot >= 1 and time >= 0; got {r}@{t}")
        return self


class SecurityConfig(BaseModel):
    """The public half of a run's security (docs/security.md): nothing here is secret.

    ``tls``: every link is Zenoh TLS with mutual authentication against the run's own CA (``ca``, PEM),
    Zenoh's access control admits each process by its certificate's common name (its role) to what its
    role may publish, and every message is signed by its sender (Ed25519; ``keys``: role -> public key,
    hex). ``insecure`` (``--insecure``): plain TCP, no access control, unsigned messages -- anyone who
    can reach an endpoint can drive the robots.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    mode: Literal["tls", "insecure"] = Field(description="tls (authenticated; the default) | insecure")
    ca: str = Field("", description="the run's CA certificate (PEM); tls only")
    keys: dict[str, str] = Field(default_factory=dict, description="role -> Ed25519 public key (hex); tls only")
    acl: bool = Field(True, description="tls: Zenoh's access control on every link besides the message checks "
                      "(off only to test the message checks alone)")

    @model_validator(mode="after")
    def _complete(self) -> SecurityConfig:
        if self.mode == "tls" and (not self.ca or not self.keys):
            raise ValueError("mode tls: expected the run's CA certificate and its public keys")
        return self


class RuntimeConfig(BaseModel):
    """The configuration of one run of ``vsform launch`` (shared by all its processes)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    run: str = Field(pattern=RUN_ID.pattern, description="run id (in every key expression)")
    scenario: dict[str, Any] = Field(description="the resolved scenario (Scenario.to_dict())")
    digest: str = Field(description="scenario_digest(scenario)")
    clock: Clock = Field("lockstep", description="lockstep (every agent steps once per sample) | realtime")
    connect: tuple[str, ...] = Field(description="Zenoh endpoints to connect to (the launcher's hub)")
    listen: tuple[str, ...] = Field((LOOPBACK,), description="where the agent, world and recorder processes listen")
    command_timeout: float | None = Field(
        None, gt=0, description="the world stops a robot whose last command is older than this [s] "
        "(default: 5 sample periods)")
    step_timeout: float = Field(10.0, gt=0, description="lockstep: longest wall-clock wait for one message [s]")
    startup_timeout: float = Field(60.0, gt=0, description="longest wait for every process to be up [s]")
    gather: float = Field(0.25, ge=0, lt=1, description="realtime: fraction of a sample period an agent waits for "
                          "its neighbours' messages of the same instant")
    faults: Faults = Field(Faults(), description="faults to inject")
    remote: tuple[int, ...] = Field((), description="robots whose agents the launcher does not start")
    out: str | None = Field(None, description="directory the recorder writes into")
    watch_launcher: bool = Field(True, description="stop when the launcher's session ends")
    security: SecurityConfig = Field(description="tls (default) or insecure, with the run's public keys")

    @property
    def secure(self) -> bool:
        return self.security.mode == "tls"

    def bus(self, connect: tuple[str, ...] | None = None, listen: tuple[str, ...] | None = None) -> BusConfig:
        """The Zenoh endpoints of one process (the run's, unless overridden on its command line)."""
        return BusConfig(listen=listen if listen else self.listen, connect=connect if connect else self.connect)

    def write(self, path: Path) -> Path:
        with atomic_path(path) as tmp:
            tmp.write_text(self.model_dump_json(indent=1), encoding="utf-8")
        return path


def read_config(path: str | Path) -> RuntimeConfig:
    """Read a run's configuration file.

    Raises
    ------
    ScenarioError
        If the file is missing or not a valid configuration (naming the field).
    """
    p = Path(path)
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
        return RuntimeConfig.model_validate(data)
    except FileNotFoundError:
        raise ScenarioError(f"{p}: no such runtime configuration file") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"{p}: not JSON ({exc})") from None
    except ValidationError as exc:
        first = exc.errors()[0]
        raise ScenarioError(f"{p}: {'.'.join(map(str, first['loc']))}: {first['msg']}") from None
