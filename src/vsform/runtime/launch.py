"""``vsform launch``: one agent process per robot, the world and the recorder, over Zenoh.

The launcher opens the hub: a Zenoh peer listening on ``tcp/127.0.0.1:<a free port>`` (or
``LaunchOptions.listen``). Every other process is a peer that listens on its own loopback port and
connects to the hub (and to ``LaunchOptions.connect``); gossip over those links makes a full mesh, with
multicast scouting off, so nothing leaves the machine unless an endpoint says so. To run some agents on
other machines, listen on a reachable address (``--listen tcp/0.0.0.0:7447``), name them ``--remote``,
and start each there with ``python -m vsform.runtime.agent launch.json --robot I --connect
tcp/<this host>:7447 --listen tcp/<that host>:0`` (``launch.json`` is written in the output directory).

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
import os
import re
import secrets
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

from vsform.config.scenario import Scenario
from vsform.errors import CommunicationError, ScenarioError
from vsform.runtime import messages as m
from vsform.runtime.bus import LOOPBACK, Bus, BusConfig, free_port
from vsform.runtime.config import Clock, Faults, RuntimeConfig

EXIT_GRACE = 5.0
"""Seconds the launcher gives its processes to end on their own before SIGTERM (then as long before SIGKILL)."""
STOP_REPEAT = 0.5
"""Seconds between two publications of the stop message (for the processes that subscribe late)."""
STOP_WAIT = 20.0
"""Seconds after a stop the launcher waits for the run to wind down before it ends what is left."""
WILDCARD_HOSTS = ("0.0.0.0", "[::]", "::")


@dataclass(frozen=True)
class LaunchOptions:
    """How to launch a run (see the module docstring)."""

    clock: Clock = "lockstep"
    listen: str | None = None
    """The hub's endpoint (default ``tcp/127.0.0.1:<free port>``)."""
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
                            "tcp/0.0.0.0:7447), the hub the remote agents connect to")
    if set(options.remote) & set(options.faults.join):
        raise ScenarioError("--join: a remote agent joins when it is started there; do not name it in --join")


def default_run_id(sc: Scenario) -> str:
    base = re.sub(r"[^A-Za-z0-9_-]+", "-", sc.name).strip("-")[:40] or "run"
    return f"{base}-{secrets.token_hex(4)}"


class _Children:
    """The processes the launcher started, by role; ends them on request, SIGKILL as the last resort."""

    def __init__(self, logs: Path) -> None:
        self.logs = logs
        self.procs: dict[str, subprocess.Popen[bytes]] = {}
        self._files: list[IO[bytes]] = []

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
                with contextlib.suppress(ProcessLookupError):
                    self.procs[r].send_signal(sig)
            self.wait(alive, grace if sig == signal.SIGTERM else 10.0)

    def close(self) -> None:
        for p in self.procs.values():
            if p.poll() is None:
                p.kill()
                p.wait(10)
        for f in self._files:
            f.close()


def open_hub(options: LaunchOptions, tries: int = 5) -> tuple[Bus, str]:
    """The launcher's session, listening on the hub endpoint (a free loopback port unless given)."""
    last: Exception | None = None
    for _ in range(tries if options.listen is None else 1):
        endpoint = options.listen or f"tcp/127.0.0.1:{free_port()}"
        try:
            return Bus(BusConfig(listen=(endpoint,), connect=options.connect, listen_must_succeed=True)), endpoint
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
) -> LaunchOutcome:
    """Run a scenario as one process per robot, a world and a recorder; write the results into ``out``.

    Parameters
    ----------
    scenario : with a ``sample_period`` (the law runs every sample_period seconds)
    out : directory for result.nc, trajectory.csv, index.csv, scenario.yaml, runtime.json, launch.json, logs/
    options : clock, endpoints, timeouts, faults (:class:`LaunchOptions`)
    progress : called with (t, duration) as the recorder's samples go by
    on_start : called once with the process ids by role ('world', 'recorder', 'agent-3', ...)

    Returns
    -------
    LaunchOutcome

    Raises
    ------
    ScenarioError
        If the scenario or the options cannot be launched.
    CommunicationError
        If the hub cannot be opened, or the world or the recorder fails.
    KeyboardInterrupt
        On a second Ctrl-C (every process is killed; the caller discards ``out``).
    """
    options = options if options is not None else LaunchOptions()
    check_launchable(scenario, options)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    run = options.run_id or default_run_id(scenario)
    data = scenario.to_dict()
    hub, endpoint = open_hub(options)
    t_start = time.monotonic()
    children = _Children(out / "logs")
    interrupted = False
    try:
        cfg = RuntimeConfig(
            run=run, scenario=data, digest=m.scenario_digest(data), clock=options.clock,
            connect=(_connectable(endpoint), *options.connect), listen=_peer_listen(endpoint),
            command_timeout=options.command_timeout,
            step_timeout=options.step_timeout, startup_timeout=options.startup_timeout, gather=options.gather,
            faults=options.faults, remote=tuple(options.remote), out=str(out),
        )
        cfg_path = cfg.write(out / "launch.json")
        hub.subscribe(m.world_key(run, "event"), "event")
        hub.subscribe(m.world_key(run, "done"), "done")
        hub.subscribe(m.world_key(run, "truth"), "truth")
        hub.token(m.alive_key(run, "launcher"))
        py = [options.python, "-m"]
        stop = _Stop(hub, run)

        def start_agent(r: int) -> None:
            if f"agent-{r}" not in children.procs:
                children.start(f"agent-{r}", [*py, "vsform.runtime.agent", str(cfg_path), "--robot", str(r)])

        late = dict(options.faults.join)
        try:
            with _signals_held():
                children.start("world", [*py, "vsform.runtime.world", str(cfg_path)])
                children.start("recorder", [*py, "vsform.runtime.recorder", str(cfg_path), "--out", str(out)])
                for r in range(1, scenario.n_robots + 1):
                    if r not in options.remote and r not in late:
                        start_agent(r)
            if on_start is not None:
                on_start(children.pids())
        except KeyboardInterrupt:
            interrupted = True
            stop.ask("interrupted (Ctrl-C)")
        t_run0: float | None = None
        done: m.DoneMsg | None = None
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
                        ev = m.decode(item.payload, run=run, expect=m.EventMsg)
                    except m.MalformedMessageError:
                        continue
                    if ev.what == "started" and ev.source == "world":
                        t_run0 = time.monotonic()
                    elif (ev.what == "join_due" and ev.robot is not None and ev.robot in late
                          and stop.reason is None):
                        start_agent(ev.robot)
                        del late[ev.robot]
                elif item.tag == "done":
                    with contextlib.suppress(m.MalformedMessageError):
                        done = m.decode(item.payload, run=run, expect=m.DoneMsg)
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
        hub.close()
    world_rc, rec_rc = codes.get("world"), codes.get("recorder")
    if rec_rc != 0:
        raise CommunicationError(f"the recorder failed (exit {rec_rc}); see {out / 'logs' / 'recorder.log'}")
    if world_rc != 0 and not interrupted:
        raise CommunicationError(f"the world process failed (exit {world_rc}); see {out / 'logs' / 'world.log'}; "
                                 f"the results up to its last sample are in {out}")
    return LaunchOutcome(out=out, run=run, complete=bool(done is not None and done.complete), interrupted=interrupted,
                         t_end=None if done is None else done.t_end, returncodes=codes, hub=endpoint,
                         wall_s=time.monotonic() - t_start)
