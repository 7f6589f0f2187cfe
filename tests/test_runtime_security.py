"""The runtime's security (issue 16, docs/security.md) and what a failed launch leaves (issue 19, item 1).

Everything on 127.0.0.1. The Zenoh tests start real processes through :func:`vsform.runtime.launch.launch`
(or the command line), and outsiders, rogue members and remote agents as a user would.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import shutil
import signal
import stat
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from test_runtime import EXPERIMENT, _gone, experiment, run_launch, zenoh_needed

from vsform.errors import ScenarioError, SimulationError
from vsform.result import load_result
from vsform.runtime import messages as m
from vsform.runtime import security as sec
from vsform.runtime.bus import Bus, BusConfig, free_port
from vsform.runtime.config import read_config
from vsform.runtime.launch import (
    InsecureBusWarning,
    LaunchFailedError,
    LaunchOptions,
    launch,
    remote_instructions,
)
from vsform.sim.run import simulate

RUN = "sec-test"


def assert_equals_simulation(res: Any, sc: Any) -> None:
    """The deployed run is `vsform run`'s, to 1e-12 (issue 16: nothing else changes)."""
    sim = simulate(sc)
    assert res.t.size == sim.t.size
    for name in ("pose", "velocity", "error"):
        np.testing.assert_allclose(getattr(res, name), getattr(sim, name), rtol=0, atol=1e-12, err_msg=name)


# ------------------------------------------------------------------------------------ no Zenoh needed
@pytest.fixture(scope="module")
def keys() -> tuple[Any, dict[str, sec.Credentials]]:
    return sec.issue(RUN, m.roles_of(3), valid_s=3600)


def test_only_a_role_may_publish_on_its_keys() -> None:
    p = f"vsform/{RUN}"
    allowed = {
        "world": [f"{p}/robot/2/pose", f"{p}/world/truth", f"{p}/world/event", f"{p}/world/done"],
        "agent-2": [f"{p}/robot/2/cmd", f"{p}/robot/1/state/2", f"{p}/robot/3/ack/2", f"{p}/robot/2/report",
                    f"{p}/world/event"],
        "launcher": [f"{p}/control/stop"],
        "recorder": [],
    }
    every = sorted({k for ks in allowed.values() for k in ks} | {f"{p}/robot/1/cmd", f"{p}/robot/2/state/1"})
    for role, keys_ in allowed.items():
        for key in every:
            assert m.may_publish(role, key, RUN) == (key in keys_), (role, key)
    # another run, wildcards, look-alike numbers, unknown roles: never
    for role, key in (("agent-2", "vsform/other/robot/2/cmd"), ("agent-2", f"{p}/robot/*/cmd"),
                      ("agent-2", f"{p}/robot/02/cmd"), ("agent-x", f"{p}/world/event"),
                      ("mallory", f"{p}/world/done")):
        assert not m.may_publish(role, key, RUN), (role, key)


def test_a_sealed_message_is_opened_once_and_every_forgery_is_dropped_and_counted(keys: Any) -> None:
    public, private = keys
    agent2 = sec.Auth.of(public, RUN, private["agent-2"])
    world = sec.Auth.of(public, RUN, private["world"])
    key = m.robot_key(RUN, 2, "cmd")
    body = m.CommandMsg(run=RUN, robot=2, k=4, t=0.2, body=(0.1, 0.2), wheels=(1.0, 2.0)).encode()
    first, second = agent2.seal(key, body), agent2.seal(key, body)
    assert world.open(key, first) == ("agent-2", body) and world.open(key, second) == ("agent-2", body)
    # a replay of either, or the first again after the second (a reordering): dropped
    assert world.open(key, first) is None and world.open(key, second) is None
    # one byte changed anywhere and it is dropped: in the magic (no envelope), the sender's name (unknown),
    # the sequence number, the body or the signature (it does not verify)
    for at in (2, 30, 5, len(first) - 80, len(first) - 1):
        forged = bytearray(agent2.seal(key, body))
        forged[at] ^= 0x01
        assert world.open(key, bytes(forged)) is None
    # the same bytes on another key: the key expression is signed too
    assert world.open(m.robot_key(RUN, 3, "cmd"), agent2.seal(key, body)) is None
    # agent 2 for robot 1 -- signed by itself: not its key to publish on
    assert world.open(m.robot_key(RUN, 1, "cmd"), agent2.seal(m.robot_key(RUN, 1, "cmd"), body)) is None
    # agent 2 impersonating agent 1 (its own key, the envelope naming agent-1): the signature fails
    fake = sec.Auth(RUN, "agent-1", private["agent-2"].signing_key, {})
    assert world.open(m.robot_key(RUN, 1, "cmd"), fake.seal(m.robot_key(RUN, 1, "cmd"), body)) is None
    # another run's envelope, even signed with this run's key
    other = sec.Auth("other-run", "agent-2", private["agent-2"].signing_key, {})
    assert world.open(key, other.seal(key, body)) is None
    # an unknown sender; plain JSON (an outsider's, or an insecure process's)
    stranger = sec.Auth(RUN, "agent-9", private["agent-2"].signing_key, {})
    assert world.open(key, stranger.seal(key, body)) is None
    assert world.open(key, body) is None and world.open(key, b"") is None
    c = world.counts
    assert c["accepted"] == 2 and c["replayed"] == 2 and c["bad_signature"] == 5 and c["unauthorised"] == 1
    assert c["other_run"] == 1 and c["unknown_sender"] == 2 and c["unsigned"] == 3 and world.rejected() == 14
    notes = world.summary()["notes"]
    assert notes["unauthorised"] == [f"{m.robot_key(RUN, 1, 'cmd')}: agent-2 may not publish there"]
    assert "sequence" in notes["replayed"][0] and "other-run" in notes["other_run"][0]
    # a restarted sender (a later epoch) is heard again; an earlier epoch is not
    restarted = sec.Auth.of(public, RUN, private["agent-2"])
    restarted.epoch = agent2.epoch + 1
    assert world.open(key, restarted.seal(key, body)) is not None
    older = sec.Auth.of(public, RUN, private["agent-2"])
    older.epoch = agent2.epoch - 1
    assert world.open(key, older.seal(key, body)) is None
    # the recorder only listens: it cannot seal
    with pytest.raises(Exception, match="may not publish"):
        sec.Auth.of(public, RUN, None).seal(key, body)


def test_an_event_must_name_its_sender() -> None:
    ev = m.EventMsg(run=RUN, t=0.0, source="world", what="watchdog_stop", robot=2)
    assert m.decode(ev.encode(), run=RUN, sender="world") == ev
    with pytest.raises(m.MalformedMessageError, match="sent by agent-2 says it comes from 'world'"):
        m.decode(ev.encode(), run=RUN, sender="agent-2")
    mine = m.EventMsg(run=RUN, t=0.0, source="agent 2", what="coupling_dropped", robot=2)
    assert m.decode(mine.encode(), run=RUN, sender="agent-2") == mine
    with pytest.raises(m.MalformedMessageError):
        m.decode(mine.encode(), run=RUN, sender="agent-3")


def test_credentials_are_private_files_of_their_role_and_run(tmp_path: Path, keys: Any) -> None:
    public, private = keys
    paths = sec.write_credentials(tmp_path, private)
    folder = tmp_path / "credentials"
    assert stat.S_IMODE(folder.stat().st_mode) == 0o700
    assert all(stat.S_IMODE(p.stat().st_mode) == 0o600 for p in paths.values())
    cred = sec.read_credentials(paths["agent-2"], "agent-2", RUN)
    assert cred.signing_key == private["agent-2"].signing_key and "signing_key" not in repr(cred)
    with pytest.raises(ScenarioError, match="credentials of agent-2; this process is agent-3"):
        sec.read_credentials(paths["agent-2"], "agent-3", RUN)
    with pytest.raises(ScenarioError, match="credentials of run"):
        sec.read_credentials(paths["agent-2"], "agent-2", "another")
    os.chmod(paths["agent-2"], 0o644)
    with pytest.raises(ScenarioError, match="chmod 600"):
        sec.read_credentials(paths["agent-2"], "agent-2", RUN)
    with pytest.raises(ScenarioError, match="no such credentials file"):
        sec.read_credentials(tmp_path / "nope.json", "agent-2", RUN)
    # the CA's private key is nowhere: only its certificate is public
    assert "PRIVATE" not in public.ca and "PRIVATE" not in json.dumps(public.model_dump())
    sec.remove_credentials(tmp_path)
    assert not folder.exists()


# ---------------------------------------------------------------------------------------- real Zenoh
def _tls_bus(public: Any, cred: sec.Credentials, listen: tuple[str, ...], connect: tuple[str, ...],
             acl: bool = True) -> Bus:
    return Bus(BusConfig(listen=listen, connect=connect, tls=sec.zenoh_tls(public.ca, cred),
                         acl=sec.zenoh_acl(RUN, [1, 2, 3]) if acl else None))


@zenoh_needed
def test_zenoh_access_control_admits_each_member_to_its_own_keys_only(keys: Any) -> None:
    """The links' access control (by certificate common name), on its own (raw payloads, no seals):
    agent 2's puts on robot 1's key and its liveliness token for robot 1 never reach the world."""
    public, private = keys
    hub = f"tls/127.0.0.1:{free_port()}"
    world = _tls_bus(public, private["world"], (hub,), ())
    agent2 = _tls_bus(public, private["agent-2"], ("tls/127.0.0.1:0",), (hub,))
    try:
        world.subscribe(m.robots_key(RUN, "cmd"), "cmd")
        world.watch(f"vsform/{RUN}/alive/**")
        assert agent2.wait_for_peer(20)
        agent2.token(m.alive_key(RUN, "robot", 1))  # impersonation: denied
        agent2.token(m.alive_key(RUN, "robot", 2))
        got: list[tuple[str, str]] = []
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and ("cmd", m.robot_key(RUN, 2, "cmd")) not in got:
            agent2.put(m.robot_key(RUN, 1, "cmd"), b"for robot 1")
            agent2.put(m.robot_key(RUN, 2, "cmd"), b"for robot 2")
            while (item := world.get(0.1)) is not None:
                got.append((item.tag, item.key))
        time.sleep(0.5)
        while (item := world.get(0.1)) is not None:
            got.append((item.tag, item.key))
        assert ("cmd", m.robot_key(RUN, 2, "cmd")) in got and ("token", m.alive_key(RUN, "robot", 2)) in got
        assert ("cmd", m.robot_key(RUN, 1, "cmd")) not in got and ("token", m.alive_key(RUN, "robot", 1)) not in got
    finally:
        agent2.close()
        world.close()


class Outsider(threading.Thread):
    """The forging outsider of issue 16: a session to the launch's endpoint, without the run's
    credentials (plain TCP, or TLS with a CA of its own), that answers each command it hears for robot 1
    at instant k with a forged one for k + 1 (wheels 6, -6 rad/s), and forges poses besides."""

    def __init__(self, hub: str, run: str, tls: bool) -> None:
        super().__init__(daemon=True)
        port = hub.rsplit(":", 1)[1]
        if tls:
            public, private = sec.issue(run, ["agent-1"], valid_s=3600)  # the right name, the wrong CA
            config = BusConfig(listen=("tls/127.0.0.1:0",), connect=(f"tls/127.0.0.1:{port}",),
                               tls=sec.zenoh_tls(public.ca, private["agent-1"]))
        else:
            config = BusConfig(connect=(f"tcp/127.0.0.1:{port}",))
        self.bus = Bus(config)
        self.run_id = run
        self.heard = 0
        self.peers_seen = 0
        self.halt = threading.Event()

    def run(self) -> None:
        r = self.run_id
        self.bus.subscribe("vsform/*/robot/1/cmd", "cmd", remote_only=True)  # not its own forgeries
        while not self.halt.is_set():
            self.peers_seen = max(self.peers_seen, self.bus.peers())
            item = self.bus.get(0.02)
            if item is not None:
                self.heard += 1
                with_k = re.search(rb'"k":(\d+)', item.payload)
                k = int(with_k[1]) + 1 if with_k else 1
                forged = m.CommandMsg(run=r, robot=1, k=k, t=0.05 * k, body=(0.0, 4.64), wheels=(6.0, -6.0))
                self.bus.put(m.robot_key(r, 1, "cmd"), forged.encode())
            self.bus.put(m.robot_key(r, 1, "cmd"), m.CommandMsg(run=r, robot=1, k=3, t=0.15, body=(0.0, 4.64),
                                                                wheels=(6.0, -6.0)).encode())
            self.bus.put(m.robot_key(r, 2, "pose"), m.PoseMsg(run=r, robot=2, k=3, t=0.15,
                                                              state=[5.0, 5.0, 0.0]).encode())
        self.bus.close()


@zenoh_needed
def test_the_forging_outsider_cannot_connect_and_the_run_is_vsform_run(tmp_path: Path) -> None:
    sc = experiment()
    hub = f"tls/127.0.0.1:{free_port()}"
    outsiders = [Outsider(hub, RUN, tls=False), Outsider(hub, RUN, tls=True)]
    options = LaunchOptions(listen=hub, run_id=RUN)
    for o in outsiders:
        o.start()
    try:
        outcome, res, rt = run_launch(sc, tmp_path / "outsider", options)
    finally:
        for o in outsiders:
            o.halt.set()
            o.join(10)
    assert outcome.complete and outcome.secure
    assert_equals_simulation(res, sc)
    assert all(o.heard == 0 and o.peers_seen == 0 for o in outsiders)  # no link: it heard and said nothing
    world = rt["world"]
    assert world["late_commands"] == world["missing_commands"] == world["malformed"] == 0
    assert rt["security"]["mode"] == "tls" and world["security"]["rejected"] == 0
    assert all(a["malformed"] == 0 for a in rt["agents"].values())
    assert all(a["rejected"] == 0 for a in rt["security"]["agents"].values()) and len(rt["security"]["agents"]) == 3
    assert not (tmp_path / "outsider" / "credentials").exists()  # gone with the run


class Rogue(threading.Thread):
    """A compromised member: agent 2's own credentials (its TLS identity and its signing key), that
    captures agent 2's genuine commands and sends, again and again, a command for robot 1, a command
    signed as agent 1, a pose for robot 1 and a state from robot 3 (all on keys agent 2 may not
    publish on), one of agent 2's commands with one byte changed, an old one replayed, and one of
    another run."""

    def __init__(self, out: Path, hub: str) -> None:
        super().__init__(daemon=True)
        cfg = read_config(out / "launch.json")
        self.cred = sec.read_credentials(out / "credentials" / "agent-2.json", "agent-2", cfg.run)
        self.cfg = cfg
        self.bus = Bus(BusConfig(listen=("tls/127.0.0.1:0",), connect=(hub,),
                                 tls=sec.zenoh_tls(cfg.security.ca, self.cred)))  # raw: it seals by hand
        self.sent = 0
        self.halt = threading.Event()

    def run(self) -> None:
        r, cred = self.cfg.run, self.cred
        mine = sec.Auth.of(self.cfg.security, r, cred)
        as_agent1 = sec.Auth(r, "agent-1", cred.signing_key, {})
        other_run = sec.Auth("other-run", "agent-2", cred.signing_key, {})
        own = m.robot_key(r, 2, "cmd")
        self.bus.subscribe(own, "cmd")
        captured: list[bytes] = []
        while not self.halt.is_set():
            item = self.bus.get(0.01)
            if item is None:
                continue
            captured.append(item.payload)
            if len(captured) < 2:
                continue
            k = len(captured) + 1
            forged = m.CommandMsg(run=r, robot=1, k=k, t=0.05 * k, body=(0.0, 4.64), wheels=(6.0, -6.0)).encode()
            one = m.robot_key(r, 1, "cmd")
            self.bus.put(one, mine.seal(one, forged))  # for another robot: unauthorised
            self.bus.put(one, as_agent1.seal(one, forged))  # as agent 1: bad signature
            pose = m.robot_key(r, 1, "pose")
            self.bus.put(pose, mine.seal(pose, m.PoseMsg(run=r, robot=1, k=k, t=0.05 * k, state=[5.0, 5.0, 0.0],
                                                         frame_time=0.0, members=[1, 2, 3]).encode()))
            state = m.link_key(r, 1, 3, "state")
            self.bus.put(state, mine.seal(state, m.StateMsg(run=r, robot=3, k=k, t=0.05 * k, error=(1.0, 1.0, 1.0),
                                                            hears={}).encode()))
            tampered = bytearray(captured[-1])
            at = tampered.rfind(b'"k":') + 4  # one digit of the instant number
            tampered[at] = ord("9") if tampered[at] != ord("9") else ord("8")
            self.bus.put(own, bytes(tampered))  # bad signature
            self.bus.put(own, captured[0])  # a replay of its first command
            again = m.CommandMsg(run="other-run", robot=2, k=k, t=0.05 * k, body=(0.0, 4.64), wheels=(6.0, -6.0))
            self.bus.put(own, other_run.seal(own, again.encode()))  # another run's
            self.sent += 1
        self.bus.close()


@zenoh_needed
def test_a_compromised_agent_cannot_speak_for_another_nor_tamper_replay_or_cross_runs(tmp_path: Path) -> None:
    """Zenoh's access control off (``acl=False``), so that every forgery reaches the message checks
    (with it on, those on keys agent 2 may not publish on are dropped by Zenoh first: the test above):
    each kind is dropped and counted by its receiver, and the run is `vsform run`'s."""
    sc = experiment()
    hub = f"tls/127.0.0.1:{free_port()}"
    out = tmp_path / "rogue"
    rogues: list[Rogue] = []
    options = LaunchOptions(listen=hub, run_id=RUN, acl=False)

    def started(pids: dict[str, int]) -> None:
        rogues.append(Rogue(out, hub))
        rogues[0].start()

    try:
        outcome = launch(sc, out, options, on_start=started)
    finally:
        for r in rogues:
            r.halt.set()
            r.join(10)
    assert outcome.complete and rogues and rogues[0].sent >= 3
    res = load_result(out / "result.nc")
    rt = json.loads((out / "runtime.json").read_text())["info"]["runtime"]
    assert_equals_simulation(res, sc)
    world = rt["security"]["world"]
    assert world["unauthorised"] >= 1 and world["bad_signature"] >= 2 and world["replayed"] >= 1
    assert world["other_run"] >= 1 and world["unsigned"] == 0
    notes = world["notes"]
    assert "agent-2 may not publish there" in notes["unauthorised"][0]
    assert "signature does not verify" in notes["bad_signature"][0]
    assert rt["world"]["late_commands"] == 0 and rt["world"]["missing_commands"] == 0
    agent1 = rt["security"]["agents"]["1"]
    assert agent1["unauthorised"] >= 2  # the pose and robot 3's state, both from agent 2
    assert rt["agents"]["1"]["malformed"] == 0 and rt["agents"]["1"]["non_neighbour"] == 0


@zenoh_needed
def test_insecure_is_asked_for_by_name_warns_and_works(tmp_path: Path) -> None:
    sc = experiment("duration=1")
    with pytest.warns(InsecureBusWarning, match="anyone who can reach its endpoints can read the bus, drive"):
        outcome, res, rt = run_launch(sc, tmp_path / "insecure", LaunchOptions(insecure=True))
    assert outcome.complete and not outcome.secure and outcome.hub.startswith("tcp/")
    assert_equals_simulation(res, sc)
    assert rt["security"]["mode"] == "insecure" and rt["security"]["world"] is None
    assert "insecure run" in (tmp_path / "insecure" / "logs" / "world.log").read_text()
    assert read_config(tmp_path / "insecure" / "launch.json").security.mode == "insecure"


@zenoh_needed
def test_a_remote_agent_joins_with_the_printed_command_and_credentials_and_none_without(tmp_path: Path) -> None:
    """Robot 3's agent started as the operator is told (remote_instructions: what `vsform launch
    --remote 3` prints), in a folder of its own with the files it names copied there, joins; one
    without credentials is refused at once, one with credentials of its own CA gets no link."""
    sc = experiment()
    hub = f"tls/127.0.0.1:{free_port()}"
    out = tmp_path / "run"
    options = LaunchOptions(listen=hub, remote=(3,), startup_timeout=25.0)
    procs: dict[str, subprocess.Popen[str]] = {}
    told: list[str] = []

    def started(pids: dict[str, int]) -> None:
        text = remote_instructions(out, options, host="127.0.0.1")
        told.append(text)
        files = [Path(f) for f in re.findall(r"copy (\S+) and (\S+) \(", text)[0]]
        command = re.search(r"^\s+(python -m vsform\.runtime\.agent .*)$", text, re.M)[1]  # type: ignore[index]
        assert stat.S_IMODE((out / "credentials").stat().st_mode) == 0o700
        assert all(stat.S_IMODE(f.stat().st_mode) == 0o600 for f in (out / "credentials").iterdir())
        argv = [sys.executable if a == "python" else a.replace("<its-address>", "127.0.0.1")
                for a in shlex.split(command)]
        for name in ("good", "none", "foreign"):
            (tmp_path / name).mkdir()
            shutil.copy2(files[0], tmp_path / name / "launch.json")
        shutil.copy2(files[1], tmp_path / "good" / files[1].name)
        _, private = sec.issue(read_config(files[0]).run, ["agent-3"], valid_s=3600)  # the wrong CA
        sec.write_credentials(tmp_path / "foreign", private)
        shutil.move(tmp_path / "foreign" / "credentials" / "agent-3.json", tmp_path / "foreign" / "agent-3.json")
        without = [a for i, a in enumerate(argv) if a != "--credentials" and argv[i - 1] != "--credentials"]
        for name, args in (("none", without), ("foreign", argv), ("good", argv)):
            procs[name] = subprocess.Popen(args, cwd=tmp_path / name, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                           text=True)

    try:
        outcome = launch(sc, out, options, on_start=started)
        logs = {name: p.communicate(timeout=60)[0] for name, p in procs.items()}
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
                p.wait()
    assert "--credentials agent-3.json" in told[0] and f"--connect {hub}" in told[0]
    assert "--listen tls/<its-address>:0" in told[0] and "mode 600" in told[0]
    assert outcome.complete and procs["good"].returncode == 0
    res = load_result(out / "result.nc")
    rt = json.loads((out / "runtime.json").read_text())["info"]["runtime"]
    assert rt["agents"]["3"]["steps"] == 61 and rt["world"]["security"]["rejected"] == 0
    assert_equals_simulation(res, sc)
    assert procs["none"].returncode == 2 and "needs its credentials file" in logs["none"]
    assert procs["foreign"].returncode == 2 and "no peer of run" in logs["foreign"]


# ------------------------------------------------------------------------ issue 19: a failed launch
@zenoh_needed
def test_an_agent_lost_midway_fails_the_launch_and_keeps_what_was_recorded(tmp_path: Path) -> None:
    """An agent SIGKILLed from outside (not by --kill): the run goes on to its end (the watchdog stops
    the robot), and the launch says it did not complete as asked, naming the agent and its exit."""
    sc = experiment()
    out = tmp_path / "lost"
    pids: dict[str, int] = {}
    killed: list[float] = []

    def progress(t: float, duration: float) -> None:
        if t >= 1.0 and not killed:
            killed.append(t)
            os.kill(pids["agent-2"], signal.SIGKILL)

    with pytest.raises(LaunchFailedError) as caught:
        launch(sc, out, LaunchOptions(clock="realtime"), progress=progress, on_start=pids.update)
    err = caught.value
    assert isinstance(err, SimulationError)  # the command line's exit 1, never 2
    text = str(err)
    assert re.search(r"robot 2's agent was lost at t = [\d.]+ s \(exit -9: killed by SIGKILL\)", text), text
    assert err.out == out and f"kept with the logs in {out}/ (complete: false)" in text
    info = json.loads((out / "runtime.json").read_text())["info"]
    assert info["complete"] is False and info["runtime"]["members_lost"] == [2] and "robot 2" in info["failure"][0]
    res = load_result(out / "result.nc")
    assert res.t[-1] == pytest.approx(sc.duration) and not res.info["complete"]
    assert (out / "logs" / "agent-2.log").is_file() and not (out / "credentials").exists()
    assert all(_gone(p) for p in pids.values())


SITECUSTOMIZE = '''
import errno, os
_target = os.environ.get("VSFORM_TEST_ENOSPC")
if _target:  # a full disk under the run's directory, for every file but the launcher's logs
    _os_open = os.open

    def _full(path, flags, mode=0o777, *, dir_fd=None):
        p = os.fsdecode(path)
        if flags & (os.O_WRONLY | os.O_RDWR | os.O_CREAT) and p.startswith(_target) and "/logs/" not in p:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), p)
        return _os_open(path, flags, mode, dir_fd=dir_fd)

    os.open = _full
'''


@zenoh_needed
def test_a_full_disk_names_no_space_left_and_keeps_the_logs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """ENOSPC injected into the run's processes (every file they create under the run's directory):
    the recorder cannot write the results; the launch fails naming "no space left on <path>"."""
    inject = tmp_path / "inject"
    inject.mkdir()
    (inject / "sitecustomize.py").write_text(SITECUSTOMIZE)
    out = tmp_path / "full"
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(inject), *filter(None, [os.environ.get("PYTHONPATH")])]))
    monkeypatch.setenv("VSFORM_TEST_ENOSPC", str(out))
    with pytest.raises(LaunchFailedError) as caught:
        launch(experiment("duration=1"), out, LaunchOptions())
    text = str(caught.value)
    assert re.search(rf"the recorder failed \(exit 1\): no space left on {re.escape(str(out))}/\S+", text), text
    assert "last lines of" in text and "recorder.log" in text
    info = json.loads((out / "runtime.json").read_text())["info"]  # written by the launcher, not the recorder
    assert info["complete"] is False and "no space left on" in info["failure"][0]
    assert (out / "logs" / "world.log").is_file() and not (out / "result.nc").exists()


@zenoh_needed
@pytest.mark.slow
def test_cli_world_sigkilled_exits_1_and_keeps_the_run_in_a_failed_folder(tmp_path: Path) -> None:
    """`vsform launch` whose world is SIGKILLed midway: exit 1 (not 2), the message names the world and
    the signal, and what was recorded is in OUT.failed/ with the logs, marked complete: false."""
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "vsform.cli", "launch", str(EXPERIMENT), "--out", str(out), "--no-figures",
           "--set", "sample_period=0.05", "--set", "duration=30", "--clock", "realtime"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "COLUMNS": "200"})
    try:
        deadline = time.monotonic() + 120
        log = None
        while time.monotonic() < deadline and log is None:  # the world's log says when the run has started
            log = next((p for p in tmp_path.glob(".killed.*.partial/logs/world.log")
                        if "started:" in p.read_text(errors="replace")), None)
            time.sleep(0.2)
        assert log is not None
        time.sleep(2.0)
        config = str(log.parent.parent / "launch.json")
        ps = subprocess.run(["ps", "-ww", "-eo", "pid=,args="], capture_output=True, text=True).stdout
        world = [int(line.split()[0]) for line in ps.splitlines() if "vsform.runtime.world" in line and config in line]
        assert len(world) == 1
        os.kill(world[0], signal.SIGKILL)
        _, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 1, stderr
    failed = tmp_path / "killed.failed"
    assert "the world process failed (exit -9: killed by SIGKILL)" in stderr and str(failed) in stderr
    assert not out.exists() and failed.is_dir()
    info = json.loads((failed / "runtime.json").read_text())["info"]
    assert info["complete"] is False and "world" in info["failure"][0]
    res = load_result(failed / "result.nc")
    assert 0 < res.t[-1] < 30
    assert (failed / "logs" / "world.log").is_file() and not (failed / "credentials").exists()
    ps = subprocess.run(["ps", "-ww", "-eo", "args"], capture_output=True, text=True).stdout
    assert str(tmp_path) not in ps  # no process of this run is left
