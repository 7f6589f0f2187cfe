"""``vsform launch``: one agent process per robot, the world and the recorder, over Zenoh.

The launcher opens the hub: a Zenoh peer listening on ``tls/127.0.0.1:<a free port>`` (or
``LaunchOptions.listen``). Every other process is a peer that listens on its own loopback port and
connects to the hub (and to ``LaunchOptions.connect``); gossip over those links makes a full mesh, with
multicast scouting off, so nothing leaves the machine unless an endpoint says so. To run some agents on
other machines, listen on a reachable address (``--listen tls/0.0.0.0:7447``), name them ``--remote``,
and start each there as :func:`remote_instructions` says: ``python -m vsform.runtime.agent launch.json
--robot I --credentials agent-I.json --connect tls/<this host>:7447 --listen tls/<that host>:0``, with
``launch.json`` and ``credentials/agent-I.json`` of the output directory copied there.

Security (:mod:`vsform.runtime.security`, docs/security.md): each launch makes its own CA and
credentials, one file per process (mode 0600, ``<out>/credentials/``, removed when the run ends); the
links are TLS with mutual authentication, Zenoh's access control admits each process to what its role
may publish, and every message is signed by its sender. Plain ``tcp/`` endpoints are refused unless
``LaunchOptions.insecure`` (``--insecure``), which turns all of it off, with an
:class:`InsecureBusWarning`.

A run that does not complete as asked -- the world or the recorder fails, an agent is lost (one not
killed on purpose by ``--kill``), a robot's agent never takes part -- raises :class:`LaunchFailedError`,
naming the root cause (the failing process's exit and last log lines; a full disk as "no space left
on <path>"), after what was recorded has been kept with the logs, marked ``complete: false``
(runtime.json's ``info``): in ``failed_out`` (default: ``NAME.failed`` beside the output directory
when that is the command line's temporary ``.NAME.*.partial`` one; else the output directory itself).

Ctrl-C (SIGTERM too, from the CLI): the launcher publishes a stop message, and publishes it again
every ``STOP_REPEAT`` seconds while any process of the run is still there -- Zenoh keeps no history, so
a process that subscribes after the first one (one still starting up) hears a later one. The world ends
the run at its next instant (stopped while starting, it still waits a little for the recorder and
publishes the initial sample, so that the run is written, stopped at t = 0) and says so, the agents
report and exit, the recorder writes what it recorded. ``STOP_WAIT`` seconds after the stop the
launcher stops waiting; then it ends every process it started that is still there (SIGTERM, then
SIGKILL). A second Ctrl-C kills them at once. A Ctrl-C while the processes are being started is held
until they all are (so that none is left unknown to the launcher), then handled as above.
"""

from __future__ import annotations

import contextlib
import dataclasses
import errno
import json
import os
import re
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
import warnings
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from vsform import registry
from vsform.config.extensions import named_extensions
from vsform.config.scenario import Scenario
from vsform.errors import CommunicationError, ScenarioError, SimulationError
from vsform.io import atomic_path, umask
from vsform.runtime import messages as m
from vsform.runtime import security as sec
from vsform.runtime.bus import LOOPBACK, LOOPBACK_TLS, Bus, BusConfig, free_port
from vsform.runtime.config import Clock, Faults, RuntimeConfig, SecurityConfig

EXIT_GRACE = 5.0
"""Seconds the launcher gives its processes to end on their own before SIGTERM (then as long before SIGKILL)."""
STOP_REPEAT = 0.5
"""Seconds between two publications of the stop message (for the processes that subscribe late)."""
STOP_WAIT = 20.0
"""Seconds after a stop the launcher waits for the run to wind down before it ends what is left."""
WILDCARD_HOSTS = ("0.0.0.0", "[::]", "::")
LOG_TAIL = 6
"""Lines of a failing process's log quoted in the message of :class:`LaunchFailedError`."""
INSECURE_TEXT = ("--insecure: this run is unauthenticated -- plain TCP links, no access control, unsigned "
                 "messages: anyone who can reach its endpoints can read the bus, drive the robots and forge "
                 "poses and states")


class InsecureBusWarning(UserWarning):
    """A launch with ``insecure=True``: anyone who can reach its endpoints can drive its robots."""


class LaunchFailedError(SimulationError):
    """A launch that did not complete as asked (exit 1 on the command line, as a failed run).

    Attributes
    ----------
    out : where what was recorded and the logs were kept (``complete: false`` in runtime.json)
    reasons : one line per root cause (the message adds each failing process's last log lines)
    """

    def __init__(self, message: str, out: Path, reasons: list[str]) -> None:
        super().__init__(message)
        self.out = out
        self.reasons = reasons


@dataclass(frozen=True)
class LaunchOptions:
    """How to launch a run (see the module docstring)."""

    clock: Clock = "lockstep"
    listen: str | None = None
    """The hub's endpoint (default ``tls/127.0.0.1:<free port>``; ``tcp/...`` only with ``insecure``)."""
    connect: tuple[str, ...] = ()
    """Further endpoints every process connects to."""
    remote: tuple[int, ...] = ()
    """Robots (1-based) whose agents are started elsewhere (the launcher starts the others)."""
    run_id: str | None = None
    command_timeout: float | None = None
    step_timeout: float = 10.0
    startup_timeout: float = 60.0
    gather: float = 0.25
    faults: Faults = field(default_factory=Faults)
    python: str = sys.executable
    insecure: bool = False
    """Plain TCP, no access control, unsigned messages (``--insecure``; the default is authenticated)."""
    acl: bool = True
    """With security: Zenoh's access control too (off only to test the message checks on their own)."""


@dataclass(frozen=True)
class LaunchOutcome:
    """What a launch did: where the results are, whether the run completed, the processes' exit codes."""

    out: Path
    run: str
    complete: bool
    interrupted: bool
    t_end: float | None
    returncodes: dict[str, int | None]
    hub: str
    wall_s: float
    secure: bool = True
    """Whether the run was authenticated (False: ``--insecure``)."""
    security: dict[str, Any] = field(default_factory=dict)
    """The launcher's own message-check counters (:meth:`vsform.runtime.security.Auth.summary`); the
    world's, the agents' and the recorder's are in runtime.json (``runtime.security``)."""


def check_launchable(sc: Scenario, options: LaunchOptions) -> None:
    """Rules a scenario and options must meet to be launched.

    Raises
    ------
    ScenarioError
        Naming the field or option, the rule and the value received.
    """
    if sc.sample_period is None:
        raise ScenarioError("sample_period: vsform launch runs the law every sample_period seconds; got none "
                            "(add one, e.g. --set sample_period=0.05)")
    if sc.leader_follower is not None:
        raise ScenarioError("leader_follower: the runtime runs the coupled law (16)/(36); the leader-follower "
                            "baseline runs only in the simulator")
    check_extensions_installed(sc)
    n = sc.n_robots
    for name, robots in (("--remote", options.remote), ("--kill", tuple(options.faults.kill)),
                         ("--join", tuple(options.faults.join))):
        bad = [r for r in robots if not 1 <= r <= n]
        if bad:
            raise ScenarioError(f"{name}: expected robot numbers in 1..{n}; got {bad}")
    if options.run_id is not None and not m.RUN_ID.match(options.run_id):
        raise ScenarioError(f"--run-id: expected 1-64 letters, digits, '_' or '-'; got {options.run_id!r}")
    if options.remote and options.listen is None:
        raise ScenarioError(f"--remote {', '.join(map(str, options.remote))}: give --listen ENDPOINT too (e.g. "
                            "tls/0.0.0.0:7447), the hub the remote agents connect to")
    if set(options.remote) & set(options.faults.join):
        raise ScenarioError("--join: a remote agent joins when it is started there; do not name it in --join")
    endpoints = [("--listen", options.listen)] if options.listen is not None else []
    endpoints += [("--connect", e) for e in options.connect]
    for name, ep in endpoints:
        proto = ep.split("/", 1)[0]
        if not options.insecure and proto != "tls":
            raise ScenarioError(
                f"{name} {ep}: a plain endpoint, unauthenticated: anyone who can reach it could drive the robots; "
                f"use tls/{ep.split('/', 1)[-1]} (mutual TLS with this run's own certificates, the default) or "
                "pass --insecure to run without authentication")
        if options.insecure and proto == "tls":
            raise ScenarioError(f"{name} {ep}: --insecure runs plain endpoints (tcp/...); drop --insecure to use TLS")
    if not options.insecure and not sec.HAVE_CRYPTOGRAPHY:  # pragma: no cover - depends on the installation
        raise ScenarioError("an authenticated launch needs the cryptography package: pip install 'vsform[runtime]' "
                            "(or pass --insecure)")


def check_extensions_installed(sc: Scenario) -> None:
    """Refuse a law, plant, reference or metric of your own that the launched processes cannot find (issue 17).

    Every agent, the world and the recorder is a process of its own that reads the scenario again and
    builds it (:func:`vsform.build.build_system`): it finds what an installed package declares as an entry
    point (origin ``"entry point"``, :mod:`vsform.registry`), never what :func:`vsform.register` added to
    this process only (origin ``"python"``). Such a key would make every process fail its validation, so it
    is refused here, before anything starts (a ``--remote`` agent's machine needs the package installed
    too). With an entry point the agents run the law and the world the
    plant (:meth:`vsform.core.closed_loop.System.robot_law`, :func:`vsform.sim.sampled.make_plant`), a
    robot's state being the plant's ``state_size`` numbers.

    Raises
    ------
    ScenarioError
        ``FIELD: KEY ...``: the field (controller, plant.type, reference.type, metrics[k]), the key, the rule
        and what to do instead.
    """
    for where, group, key in named_extensions(sc):
        entry = registry.lookup(group, key, where)
        if entry.origin != "entry point":
            raise ScenarioError(
                f"{where}: {key!r} is registered from Python (vsform.register), in this process only; vsform launch "
                "cannot run it: each agent, the world and the recorder is a process of its own, which finds only "
                f"installed entry points. Install it as a package with an entry point in the group {group!r} "
                "(docs/extending.md), or run vsform.simulate(scenario), whose sampled-data loop models the same "
                "agents")


def default_run_id(sc: Scenario) -> str:
    base = re.sub(r"[^A-Za-z0-9_-]+", "-", sc.name).strip("-")[:40] or "run"
    return f"{base}-{secrets.token_hex(4)}"


class _Children:
    """The processes the launcher started, by role; ends them on request, SIGKILL as the last resort."""

    def __init__(self, logs: Path) -> None:
        self.logs = logs
        self.procs: dict[str, subprocess.Popen[bytes]] = {}
        self._files: list[IO[bytes]] = []
        self.ended: set[str] = set()  # the roles the launcher itself had to end

    def start(self, role: str, argv: list[str]) -> None:
        self.logs.mkdir(parents=True, exist_ok=True)
        log = open(self.logs / f"{role}.log", "wb")  # noqa: SIM115 - closed in close()
        self._files.append(log)
        env = {**os.environ, "PYTHONUNBUFFERED": "1", "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS", "1")}
        # a session of its own: Ctrl-C in the terminal reaches the launcher only, which stops the run in order
        self.procs[role] = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                            env=env, start_new_session=True)

    def pids(self) -> dict[str, int]:
        return {r: p.pid for r, p in self.procs.items()}

    def returncodes(self) -> dict[str, int | None]:
        return {r: p.poll() for r, p in self.procs.items()}

    def running(self) -> list[str]:
        return [r for r, p in self.procs.items() if p.poll() is None]

    def wait(self, roles: list[str], timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        for r in roles:
            p = self.procs.get(r)
            if p is None:
                continue
            try:
                p.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                return False
        return True

    def end_all(self, grace: float) -> None:
        """SIGTERM to every process still running, then SIGKILL after ``grace`` seconds."""
        for sig in (signal.SIGTERM, signal.SIGKILL):
            alive = self.running()
            if not alive:
                break
            for r in alive:
                self.ended.add(r)
                with contextlib.suppress(ProcessLookupError):
                    self.procs[r].send_signal(sig)
            self.wait(alive, grace if sig == signal.SIGTERM else 10.0)

    def close(self) -> None:
        for r, p in self.procs.items():
            if p.poll() is None:
                self.ended.add(r)
                p.kill()
                p.wait(10)
        for f in self._files:
            f.close()


def open_hub(options: LaunchOptions, tries: int = 5, *, run: str = "", security: SecurityConfig | None = None,
             credentials: sec.Credentials | None = None) -> tuple[Bus, str]:
    """The launcher's session, listening on the hub endpoint (a free loopback port unless given); with
    ``security`` and the launcher's ``credentials``, TLS, access control and sealed messages."""
    last: Exception | None = None
    secure = security is not None and security.mode == "tls" and credentials is not None
    for _ in range(tries if options.listen is None else 1):
        endpoint = options.listen or f"{'tls' if secure else 'tcp'}/127.0.0.1:{free_port()}"
        try:
            if not secure:
                return Bus(BusConfig(listen=(endpoint,), connect=options.connect, listen_must_succeed=True)), endpoint
            assert security is not None and credentials is not None
            config = BusConfig(listen=(endpoint,), connect=options.connect, listen_must_succeed=True,
                               tls=sec.zenoh_tls(security.ca, credentials),
                               acl=sec.zenoh_acl(run, sec.robots_of(security)) if security.acl else None)
            return Bus(config, auth=sec.Auth.of(security, run, credentials)), endpoint
        except CommunicationError as exc:  # the port was taken meanwhile: try another
            last = exc
    raise CommunicationError(f"could not open the hub: {last}")


def _peer_listen(endpoint: str) -> tuple[str, ...]:
    """Where the processes the launcher starts listen: loopback, or -- when the hub listens on another
    address, for agents on other machines -- that address with a free port (every peer must be able
    to reach every other: Zenoh peers connect directly, they do not relay for each other here)."""
    host = re.sub(r":\d+$", "", endpoint)
    if host in ("tcp/127.0.0.1", "tcp/localhost"):
        return (LOOPBACK,)
    if host in ("tls/127.0.0.1", "tls/localhost"):
        return (LOOPBACK_TLS,)
    return (f"{host}:0",)


def _connectable(endpoint: str) -> str:
    """The endpoint other processes connect to: a wildcard listening address is reached on loopback."""
    return endpoint.replace("/0.0.0.0:", "/127.0.0.1:").replace("/[::]:", "/[::1]:")


def connect_hint(listen: str, host: str | None = None) -> str:
    """The endpoint an agent on another machine connects to, for the hub listening on ``listen``.

    A wildcard address (``0.0.0.0``, ``[::]``) is where the hub listens, not an address to connect to:
    it is replaced by ``host`` (default: this machine's name, :func:`socket.gethostname`, or the
    placeholder ``<this-host>`` where it has none). Any other endpoint is returned as it is.

    >>> connect_hint("tcp/0.0.0.0:7447", "lab-pc")
    'tcp/lab-pc:7447'
    >>> connect_hint("tcp/192.168.1.10:7447")
    'tcp/192.168.1.10:7447'
    """
    match = re.fullmatch(r"(?P<proto>[A-Za-z0-9+.-]+/)(?P<host>\[[^\]]*\]|[^:/]*)(?P<rest>:.*)?", listen)
    if match is None or match["host"] not in WILDCARD_HOSTS:
        return listen
    if host is None:
        host = socket.gethostname() or "<this-host>"
    return f"{match['proto']}{host}{match['rest'] or ''}"


def remote_command(robot: int, options: LaunchOptions, host: str | None = None) -> str:
    """The command that starts robot ``robot``'s agent on another machine, in the folder where
    ``launch.json`` (and, unless insecure, ``agent-<robot>.json``, its credentials) were copied."""
    if options.listen is None:
        raise ScenarioError("--remote: give --listen ENDPOINT too, the hub the remote agents connect to")
    proto = options.listen.split("/", 1)[0]
    creds = "" if options.insecure else f" --credentials {m.agent_role(robot)}.json"
    return (f"python -m vsform.runtime.agent launch.json --robot {int(robot)}{creds} --connect "
            f"{connect_hint(options.listen, host)} --listen {proto}/<its-address>:0")


def remote_files(out: Path, robot: int, options: LaunchOptions) -> list[Path]:
    """The files to copy to the machine of robot ``robot``'s agent: launch.json and its credentials."""
    files = [Path(out) / "launch.json"]
    if not options.insecure:
        files.append(sec.credentials_path(out, m.agent_role(robot)))
    return files


def remote_instructions(out: Path, options: LaunchOptions, host: str | None = None) -> str:
    """What the operator is told for ``--remote`` agents: the files to copy and the command to start each."""
    lines = [f"waiting for the remote agents {sorted(options.remote)}; on each one's machine, in one folder:"]
    for r in sorted(options.remote):
        files = remote_files(out, r, options)
        keep = "" if options.insecure else " (the credentials are private: copy them by scp/ssh and keep them mode 600)"
        lines.append(f"  robot {r}: copy {' and '.join(map(str, files))}{keep}, then run")
        lines.append(f"    {remote_command(r, options, host)}")
    return "\n".join(lines)


@contextlib.contextmanager
def _signals_held() -> Iterator[None]:
    """Hold SIGINT and SIGTERM while the processes are being started: a KeyboardInterrupt raised inside
    ``subprocess.Popen`` could leave a child the launcher does not know of. Each signal that came is
    raised again afterwards, to the handler there was (the main thread only: elsewhere, no handlers)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    came: list[int] = []
    held = (signal.SIGINT, signal.SIGTERM)
    before = {sig: signal.signal(sig, lambda signum, frame: came.append(signum)) for sig in held}
    try:
        yield
    finally:
        for sig, handler in before.items():
            signal.signal(sig, handler if handler is not None else signal.SIG_DFL)
        for signum in dict.fromkeys(came):
            signal.raise_signal(signum)


class _Stop:
    """The stop message of a run: published once asked for, then again every ``STOP_REPEAT`` seconds."""

    def __init__(self, hub: Bus, run: str) -> None:
        self.hub, self.run = hub, run
        self.reason: str | None = None
        self.since = self.last = 0.0

    def ask(self, reason: str) -> None:
        if self.reason is None:
            self.reason, self.since = reason, time.monotonic()
            self.publish()

    def publish(self) -> None:
        self.last = time.monotonic()
        self.hub.put(m.stop_key(self.run), m.StopMsg(run=self.run, reason=self.reason or "stopped"))

    def repeat(self) -> None:
        if self.reason is not None and time.monotonic() - self.last >= STOP_REPEAT:
            self.publish()

    def overdue(self) -> bool:
        return self.reason is not None and time.monotonic() - self.since > STOP_WAIT


def launch(
    scenario: Scenario,
    out: str | Path,
    options: LaunchOptions | None = None,
    *,
    progress: Callable[[float, float], None] | None = None,
    on_start: Callable[[dict[str, int]], None] | None = None,
    failed_out: str | Path | None = None,
) -> LaunchOutcome:
    """Run a scenario as one process per robot, a world and a recorder; write the results into ``out``.

    Parameters
    ----------
    scenario : with a ``sample_period`` (the law runs every sample_period seconds)
    out : directory for result.nc, trajectory.csv, index.csv, scenario.yaml, runtime.json, launch.json, logs/
        (and, while the run lasts, credentials/)
    options : clock, endpoints, timeouts, faults, security (:class:`LaunchOptions`)
    progress : called with (t, duration) as the recorder's samples go by
    on_start : called once with the process ids by role ('world', 'recorder', 'agent-3', ...)
    failed_out : where a run that fails is kept (see the module docstring; default ``NAME.failed``
        beside a command line's ``.NAME.*.partial`` directory, else ``out`` itself)

    Returns
    -------
    LaunchOutcome

    Raises
    ------
    ScenarioError
        If the scenario or the options cannot be launched.
    CommunicationError
        If the hub cannot be opened.
    LaunchFailedError
        If the run did not complete as asked (what was recorded is kept, marked ``complete: false``).
    KeyboardInterrupt
        On a second Ctrl-C (every process is killed; the caller discards ``out``).
    """
    options = options if options is not None else LaunchOptions()
    check_launchable(scenario, options)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    run = options.run_id or default_run_id(scenario)
    data = scenario.to_dict()
    private: dict[str, sec.Credentials] = {}
    if options.insecure:
        warnings.warn(INSECURE_TEXT, InsecureBusWarning, stacklevel=2)
        security = SecurityConfig(mode="insecure")
    else:
        security, private = sec.issue(run, m.roles_of(scenario.n_robots), valid_s=10 * scenario.duration + 7 * 86400)
        security = security.model_copy(update={"acl": options.acl})
    hub, endpoint = open_hub(options, run=run, security=security, credentials=private.get(m.LAUNCHER))
    t_start = time.monotonic()
    children = _Children(out / "logs")
    interrupted = False
    lost_at: dict[int, float] = {}
    done: m.DoneMsg | None = None
    codes: dict[str, int | None] = {}
    hub_security: dict[str, Any] = {}
    try:
        try:
            cfg = RuntimeConfig(
                run=run, scenario=data, digest=m.scenario_digest(data), clock=options.clock,
                connect=(_connectable(endpoint), *options.connect), listen=_peer_listen(endpoint),
                command_timeout=options.command_timeout,
                step_timeout=options.step_timeout, startup_timeout=options.startup_timeout, gather=options.gather,
                faults=options.faults, remote=tuple(options.remote), out=str(out), security=security,
            )
            cfg_path = cfg.write(out / "launch.json")
            paths = sec.write_credentials(out, {r: c for r, c in private.items() if r != m.LAUNCHER})
        except OSError as exc:
            raise _os_failure(exc, out) from None
        hub.subscribe(m.world_key(run, "event"), "event")
        hub.subscribe(m.world_key(run, "done"), "done")
        hub.subscribe(m.world_key(run, "truth"), "truth")
        hub.token(m.alive_key(run, "launcher"))
        py = [options.python, "-m"]
        stop = _Stop(hub, run)

        def creds(role: str) -> list[str]:
            return ["--credentials", str(paths[role])] if role in paths else []

        def start_agent(r: int) -> None:
            role = m.agent_role(r)
            if role not in children.procs:
                children.start(role, [*py, "vsform.runtime.agent", str(cfg_path), "--robot", str(r), *creds(role)])

        late = dict(options.faults.join)
        try:
            with _signals_held():
                children.start("world", [*py, "vsform.runtime.world", str(cfg_path), *creds(m.WORLD)])
                children.start("recorder", [*py, "vsform.runtime.recorder", str(cfg_path), "--out", str(out),
                                            *creds(m.RECORDER)])
                for r in range(1, scenario.n_robots + 1):
                    if r not in options.remote and r not in late:
                        start_agent(r)
            if on_start is not None:
                on_start(children.pids())
        except KeyboardInterrupt:
            interrupted = True
            stop.ask("interrupted (Ctrl-C)")
        t_run0: float | None = None
        while True:
            try:
                recorder, world = children.procs.get("recorder"), children.procs.get("world")
                if recorder is None or recorder.poll() is not None:
                    break
                if (world is None or world.poll() is not None) and done is None:
                    # the world died without a word: tell the others, the recorder writes what it has
                    stop.ask("the world process ended")
                if stop.overdue():
                    break  # what is still there is ended below
                stop.repeat()  # a process that subscribed after the last one hears this one
                if options.clock == "realtime" and t_run0 is not None and stop.reason is None:
                    for r, tj in list(late.items()):
                        if time.monotonic() - t_run0 >= tj:
                            start_agent(r)
                            del late[r]
                item = hub.get(0.05)
                if item is None:
                    continue
                if item.tag == "truth" and progress is not None:
                    with contextlib.suppress(m.MalformedMessageError):
                        progress(m.decode(item.payload, run=run, expect=m.TruthMsg).t, scenario.duration)
                elif item.tag == "event":
                    try:
                        ev = m.decode(item.payload, run=run, key=item.key, expect=m.EventMsg, sender=item.sender)
                    except m.MalformedMessageError:
                        continue
                    if ev.source != "world":
                        continue
                    if ev.what == "started":
                        t_run0 = time.monotonic()
                    elif ev.what == "agent_lost" and ev.robot is not None:
                        lost_at.setdefault(ev.robot, ev.t)
                    elif ev.what == "join_due" and ev.robot is not None and ev.robot in late and stop.reason is None:
                        start_agent(ev.robot)
                        del late[ev.robot]
                elif item.tag == "done":
                    with contextlib.suppress(m.MalformedMessageError):
                        done = m.decode(item.payload, run=run, key=item.key, expect=m.DoneMsg)
            except KeyboardInterrupt:
                if interrupted:  # the second Ctrl-C: no more waiting
                    raise
                interrupted = True
                stop.ask("interrupted (Ctrl-C)")
        deadline = time.monotonic() + EXIT_GRACE  # a Ctrl-C here kills them all (below, in close())
        while children.running() and time.monotonic() < deadline:
            stop.repeat()  # an agent still starting up hears it yet
            children.wait(children.running(), 0.1)
        children.end_all(EXIT_GRACE)
        codes = children.returncodes()
    finally:
        children.close()
        hub_security = sec.security_summary(hub) or {}
        hub.close()
        sec.remove_credentials(out)  # every process that needed them has ended; a copied one is of no use now
    outcome = LaunchOutcome(out=out, run=run, complete=bool(done is not None and done.complete),
                            interrupted=interrupted, t_end=None if done is None else done.t_end, returncodes=codes,
                            hub=endpoint, wall_s=time.monotonic() - t_start, secure=not options.insecure,
                            security=hub_security)
    reasons = _failures(scenario, options, out, outcome, done, lost_at, children.ended)
    if reasons:
        raise _keep_failed(out, failed_out, reasons, outcome)
    if not outcome.complete and not interrupted:  # the world ended well, but its done did not reach the hub
        recorded = _recorded_info(out)
        if not recorded.get("complete"):
            raise _keep_failed(out, failed_out, [(m.WORLD, "the run ended without the world's last word (its "
                                                  "done message)")], outcome)
        outcome = dataclasses.replace(outcome, complete=True)
    return outcome


def _recorded_info(out: Path) -> dict[str, Any]:
    """The ``info`` of the recorder's runtime.json (empty when there is none)."""
    try:
        info = json.loads((out / "runtime.json").read_text(encoding="utf-8")).get("info", {})
    except (OSError, ValueError, AttributeError):
        return {}
    return info if isinstance(info, dict) else {}


# -------------------------------------------------------------------------------------------- failures
def _exit_text(rc: int | None) -> str:
    if rc is None:
        return "still running"
    if rc < 0:
        with contextlib.suppress(ValueError):
            return f"exit {rc}: killed by {signal.Signals(-rc).name}"
    return f"exit {rc}"


def _log_tail(out: Path, role: str, lines: int = LOG_TAIL) -> list[str]:
    """The last non-empty lines of a process's log (each at most 200 characters)."""
    try:
        text = (out / "logs" / f"{role}.log").read_bytes()[-16384:].decode("utf-8", errors="replace")
    except OSError:
        return []
    tail = [ln.rstrip() for ln in text.splitlines() if ln.strip()][-lines:]
    return [ln if len(ln) <= 200 else ln[:197] + "..." for ln in tail]


_NO_SPACE = re.compile(r"no space left on (?P<path>\S.*?)\s*$", re.IGNORECASE)


def _no_space(out: Path, tail: list[str]) -> str | None:
    """"no space left on <path>" when a process's log says so, or the output's file system is full."""
    for line in reversed(tail):
        match = _NO_SPACE.search(line)
        if match and "device" not in match["path"]:
            return f"no space left on {match['path']}"
        if "[Errno 28]" in line or "No space left on device" in line:
            where = re.search(r"'([^']+)'\s*$", line)
            return f"no space left on {where[1] if where else out}"
    with contextlib.suppress(OSError):
        if shutil.disk_usage(out).free < 64 * 1024:
            return f"no space left on {out}"
    return None


def _failures(sc: Scenario, options: LaunchOptions, out: Path, outcome: LaunchOutcome, done: m.DoneMsg | None,
              lost_at: dict[int, float], ended: set[str]) -> list[tuple[str, str]]:
    """(role, root cause) of each way the run did not complete as asked (empty: it did)."""
    codes, reasons = outcome.returncodes, []
    rec_rc, world_rc = codes.get("recorder"), codes.get("world")
    if rec_rc != 0:
        full = _no_space(out, _log_tail(out, m.RECORDER))
        cause = f": {full}" if full else ""
        reasons.append((m.RECORDER, f"the recorder failed ({_exit_text(rec_rc)}){cause}"))
    if world_rc != 0 and not outcome.interrupted:
        reasons.append((m.WORLD, f"the world process failed ({_exit_text(world_rc)})"))
    if outcome.interrupted or world_rc != 0 or done is None:
        return reasons
    killed = set(options.faults.kill)
    members = set(done.counts.get("members_at_end") or [])
    for r in range(1, sc.n_robots + 1):
        role = m.agent_role(r)
        if r in killed or r in members:
            continue
        rc = codes.get(role)
        where = "remote " if r in options.remote else ""
        if r in lost_at:
            reasons.append((role, f"robot {r}'s {where}agent was lost at t = {lost_at[r]:g} s"
                            + (f" ({_exit_text(rc)})" if role in codes and role not in ended else "")))
        else:
            reasons.append((role, f"robot {r}'s {where}agent never took part"
                            + (f" ({_exit_text(rc)})" if role in codes and role not in ended
                               else f" (not up within the start-up timeout, {options.startup_timeout:g} s)")))
    per_robot = done.counts.get("commands_per_robot")
    if isinstance(per_robot, list) and done.samples > 1:
        for r in sorted(members - killed):  # took part, yet not one command of it reached its robot
            if 0 < r <= len(per_robot) and per_robot[r - 1] == 0 and r not in options.faults.join:
                reasons.append((m.agent_role(r), f"robot {r}'s agent took part but no command of it reached the "
                                "world (its log says why, e.g. poses it dropped as malformed): the robot was held "
                                "by the watchdog"))
    if not reasons and not done.complete:
        reasons.append((m.WORLD, f"the world stopped the run at t = {done.t_end:g} s: "
                        f"{done.counts.get('stop_reason') or 'no reason given'}"))
    return reasons


def _os_failure(exc: OSError, out: Path) -> Exception:
    """An error writing the run's own files: a full disk as "no space left on <path>" (a failed launch),
    any other as it is."""
    if exc.errno == errno.ENOSPC:
        return LaunchFailedError(f"no space left on {exc.filename or out}: the launch could not write its files",
                            out, [f"no space left on {exc.filename or out}"])
    return exc


def _unique(path: Path) -> Path:
    k = 1
    candidate = path
    while candidate.exists():
        k += 1
        candidate = path.with_name(f"{path.name}-{k}")
    return candidate


def _open_tree(root: Path) -> None:
    """Ordinary permissions for a kept tree (a command line's temporary directory is private)."""
    mask = umask()
    with contextlib.suppress(OSError):
        os.chmod(root, 0o777 & ~mask)
        for dirpath, dirnames, filenames in os.walk(root):
            for d in dirnames:
                os.chmod(os.path.join(dirpath, d), 0o777 & ~mask)
            for f in filenames:
                if not os.path.islink(os.path.join(dirpath, f)):
                    os.chmod(os.path.join(dirpath, f), 0o666 & ~mask)


def _keep_failed(out: Path, failed_out: str | Path | None, reasons: list[tuple[str, str]],
                 outcome: LaunchOutcome) -> LaunchFailedError:
    """Mark what was recorded ``complete: false`` (runtime.json, with the reasons), move it to where a
    failed run is kept, and make the error that names the root causes with their last log lines."""
    lines = [r for _, r in reasons]
    path = out / "runtime.json"
    try:
        doc = json.loads(path.read_text(encoding="utf-8")) if path.is_file() else {"info": {}}
    except (OSError, ValueError):
        doc = {"info": {}}
    info = doc.setdefault("info", {})
    info.update(complete=False, failure=lines, returncodes=outcome.returncodes)
    with contextlib.suppress(OSError), atomic_path(path) as tmp:
        tmp.write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
    home = Path(failed_out) if failed_out is not None else None
    if home is None:
        match = re.fullmatch(r"\.(?P<name>.+)\.[^.]+\.partial", out.name)
        home = out.parent / f"{match['name']}.failed" if match else out
    if home.resolve() != out.resolve():
        home = _unique(home)
        try:
            os.replace(out, home)
        except OSError:
            home = out
    _open_tree(home)
    recorded = info.get("runtime", {}).get("samples_recorded") if isinstance(info.get("runtime"), dict) else None
    text = []
    for role, reason in reasons:
        text.append(reason)
        tail = _log_tail(home, role)
        if tail:
            text.append(f"  last lines of {home / 'logs' / (role + '.log')}:")
            text += [f"    {ln}" for ln in tail]
    kept = (f"{recorded} output samples" if recorded else "no output sample") + " recorded"
    text.append(f"{kept}; kept with the logs in {home}/ (complete: false)")
    return LaunchFailedError("\n".join(text), home, lines)
