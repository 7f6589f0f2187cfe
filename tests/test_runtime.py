"""One process per robot over Zenoh (vsform.runtime): the deployed law against the simulator.

The Zenoh tests run real processes talking over 127.0.0.1 only (the hub on a port chosen free at run
time; every process listens on a loopback port of its own; multicast scouting off). Every process a
test starts is ended by the launcher, and the test checks that none is left.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import triangle

from vsform.build import build_system
from vsform.config.load import load_scenario, scenario_from_dict
from vsform.core.metrics import formation_index_of, integral
from vsform.errors import ScenarioError
from vsform.result import formation_index, load_result
from vsform.runtime import messages as m
from vsform.runtime.agent import RobotLaw
from vsform.runtime.config import Faults
from vsform.runtime.launch import LaunchOptions, check_launchable, launch
from vsform.sim.run import simulate

ROOT = Path(__file__).resolve().parents[1]
EXPERIMENT = ROOT / "scenarios" / "experiment-coupled.yaml"
SHORT = ["duration=3", "sample_period=0.05", "perturbations[1].time=1.0"]


def experiment(*extra: str) -> Any:
    """The Section-5 case (experiment-coupled), shortened: 3 s, h = 0.05 s, robot 2 displaced at t = 1 s."""
    return load_scenario(EXPERIMENT, [*SHORT, *extra])


def pentagon(**extra: Any) -> Any:
    """Five robots on a pentagon, ring graph, starting on their desired poses; robot 1 displaced at 0.5 s."""
    ang = np.pi / 2 + 2 * np.pi * np.arange(5) / 5
    d: dict[str, Any] = {
        "name": "pentagon", "duration": 4.0, "output_step": 0.05, "sample_period": 0.05,
        "reference": {"type": "unicycle", "v": 0.5, "omega": 0.2, "start": [0, 0, 0]},
        "defaults": {"gains": {"c_x": 2, "c_y": 20, "c_theta": 2}},
        "robots": [{"pose": [0, 0, 0], "place": [float(0.4 * np.cos(a)), float(0.4 * np.sin(a))]} for a in ang],
        "graph": {"topology": "ring", "coupling": {"ct_x": 1, "ct_y": 3, "ct_theta": 0.5}},
        "perturbations": [{"time": 0.5, "robot": 1, "displacement": [0.15, -0.1]}],
        "network": {"timeout": 0.3},
    }
    d.update(extra)
    des = build_system(scenario_from_dict(d, "test")).formation.desired(np.array([0.0]))
    for i, r in enumerate(d["robots"]):
        r["pose"] = [float(des.x[0, i]), float(des.y[0, i]), float(des.theta[0, i])]
    return scenario_from_dict(d, "test")


# ------------------------------------------------------------------------------------ no Zenoh needed
def test_messages_round_trip_bit_for_bit_and_reject_what_is_malformed() -> None:
    rng = np.random.default_rng(7)
    err = rng.standard_normal(3) * np.array([1e-300, 1.0, 1e300])
    msg = m.StateMsg(run="r-1", robot=2, k=5, t=0.25, error=tuple(err.tolist()), rate=None, hears={1: 4, 3: -1})
    back = m.decode(msg.encode(), run="r-1", key=m.link_key("r-1", 1, 2, "state"), expect=m.StateMsg)
    assert back == msg and np.array_equal(np.array(back.error), err)
    good = json.loads(msg.encode())
    bad = {
        "not JSON": b"{nope",
        "a list": b"[1, 2]",
        "another version": json.dumps({**good, "v": 2}).encode(),
        "another run": json.dumps({**good, "run": "other"}).encode(),
        "an unknown key": json.dumps({**good, "extra": 1}).encode(),
        "a NaN": msg.encode().replace(b'"error":[', b'"error":[NaN,', 1),
        "a short error": json.dumps({**good, "error": [1.0, 2.0]}).encode(),
        "a negative instant": json.dumps({**good, "k": -1}).encode(),
        "another kind": json.dumps({**good, "kind": "ack"}).encode(),
        # wrong JSON types are malformed, never coerced
        "a robot as text": json.dumps({**good, "robot": "2"}).encode(),
        "a boolean version": json.dumps({**good, "v": True}).encode(),
        "an instant as a float": json.dumps({**good, "k": 4.0}).encode(),
        "an instant as a boolean": json.dumps({**good, "k": True}).encode(),
        "errors as text": json.dumps({**good, "error": ["0.1", "0.2", "0.3"]}).encode(),
        "a boolean robot": json.dumps({**good, "robot": True}).encode(),
    }
    for why, payload in bad.items():
        with pytest.raises(m.MalformedMessageError):
            m.decode(payload, run="r-1", key=m.link_key("r-1", 1, 2, "state"), expect=m.StateMsg)
            pytest.fail(why)
    with pytest.raises(m.MalformedMessageError, match="robot 3's"):  # the key names another sender
        m.decode(msg.encode(), run="r-1", key=m.link_key("r-1", 1, 3, "state"), expect=m.StateMsg)
    assert m.sender_of_key("vsform/x/robot/4/cmd") == 4 and m.sender_of_key("vsform/x/robot/1/state/3") == 3


@pytest.mark.parametrize("law", ["kinematic", "dynamic"])
def test_robot_law_is_the_simulator_law_row_by_row(law: str) -> None:
    """Each robot's RobotLaw, fed its neighbours' errors, gives the commands System.evaluate gives all robots."""
    sc = triangle(law, duration=2.0, sample_period=0.05)
    system = build_system(sc)
    laws = [RobotLaw(sc, i) for i in range(sc.n_robots)]
    rng = np.random.default_rng(3)
    for k in (0, 7, 40):
        t = laws[0].control_t[k]
        state = system.initial_state + rng.standard_normal(system.initial_state.shape) * 0.3
        ev = system.evaluate(np.array([t]), state[None], laws[0].desired.at(k))
        own = [lw.error(k, state[i]) for i, lw in enumerate(laws)]
        for i, lw in enumerate(laws):
            err, rate = own[i]
            np.testing.assert_allclose(err, ev.error[0, i], rtol=0, atol=1e-15)
            errs_j = np.array([own[j][0] for j in lw.senders]).reshape(-1, 3)
            rates_j = np.array([own[j][1] for j in lw.senders]).reshape(-1, 3) if law == "dynamic" else None
            use = np.ones(lw.senders.size, dtype=bool)
            cmd = lw.command(k, state[i], err, rate, use, errs_j, rates_j)
            want = (ev.v_bar[0, i], ev.omega_bar[0, i]) if law == "kinematic" else (ev.force[0, i], ev.torque[0, i])
            np.testing.assert_allclose(cmd.body, want, rtol=1e-13, atol=1e-13)
        assert sorted(laws[1].neighbours) == [0, 2]  # edges {1,2}, {2,3}


def test_a_neighbour_message_claiming_an_impossible_instant_is_malformed_not_a_crash() -> None:
    """``hears`` (what the sender has received from us) names a send instant; one beyond the message's
    own instant (or the run) is malformed: dropped and counted, never a crash of the law later on."""
    from vsform.runtime.agent import Agent
    from vsform.runtime.bus import Item
    from vsform.runtime.config import RuntimeConfig, SecurityConfig

    data = triangle(duration=1.0, sample_period=0.05).to_dict()
    cfg = RuntimeConfig(run="r", scenario=data, digest=m.scenario_digest(data), connect=(),
                        security=SecurityConfig(mode="insecure"))
    agent = Agent(cfg, 1, bus=None)
    for msg in (m.AckMsg(run="r", robot=2, k=3, hears={1: 10**6}),
                m.StateMsg(run="r", robot=2, k=3, t=0.15, error=(0.1, 0.2, 0.3), hears={1: 4})):
        agent.dispatch(Item(msg.kind, m.link_key("r", 1, 2, msg.kind), msg.encode()))
    assert agent.counts["malformed"] == 2 and agent.counts["acks_received"] == agent.counts["states_received"] == 0
    assert not agent.law.in_use(5, agent.latest, agent.their_view).any()  # nothing heard: nothing used
    ok = m.AckMsg(run="r", robot=2, k=3, hears={1: 3})
    agent.dispatch(Item("ack", m.link_key("r", 1, 2, "ack"), ok.encode()))
    assert agent.counts["acks_received"] == 1 and agent.their_view.tolist() == [3]
    # the dynamic law couples error rates too: a state without one is malformed, not a stale rate used
    data = triangle("dynamic", duration=1.0, sample_period=0.05).to_dict()
    cfg = RuntimeConfig(run="r", scenario=data, digest=m.scenario_digest(data), connect=(),
                        security=SecurityConfig(mode="insecure"))
    agent = Agent(cfg, 1, bus=None)
    msg = m.StateMsg(run="r", robot=2, k=0, t=0.0, error=(0.1, 0.2, 0.3), hears={1: -1})
    agent.dispatch(Item("state", m.link_key("r", 1, 2, "state"), msg.encode()))
    assert agent.counts["malformed"] == 1 and not agent.pending[0]
    # poses: a kinematic pose (3 numbers) for the dynamic law, and a pose whose time is not its instant's
    # (a stray one would take the agent to a future step), are malformed and never queued
    key = m.robot_key("r", 1, "pose")
    for pose in (m.PoseMsg(run="r", robot=1, k=2, t=0.1, state=[0.0, 0.0, 0.0]),
                 m.PoseMsg(run="r", robot=1, k=15, t=0.0, state=[0.0, 0.0, 0.0, 1.0, 0.0])):
        agent.dispatch(Item("pose", key, pose.encode()))
    assert agent.counts["malformed"] == 3 and not agent.poses
    agent.dispatch(Item("pose", key, m.PoseMsg(run="r", robot=1, k=2, t=0.1, state=[0.0, 0.0, 0.0, 1.0, 0.0]).encode()))
    assert agent.counts["malformed"] == 3 and len(agent.poses) == 1


def test_launch_refuses_what_it_cannot_run() -> None:
    with pytest.raises(ScenarioError, match="sample_period"):
        check_launchable(load_scenario(EXPERIMENT, ["duration=3", "perturbations=[]"]), LaunchOptions())
    with pytest.raises(ScenarioError, match="--kill"):
        check_launchable(experiment(), LaunchOptions(faults=Faults(kill={4: 1.0})))
    with pytest.raises(ScenarioError, match="--run-id"):
        check_launchable(experiment(), LaunchOptions(run_id="a/b"))
    with pytest.raises(ScenarioError, match="--listen"):
        check_launchable(experiment(), LaunchOptions(remote=(2,)))
    # plain endpoints only by name (--insecure); TLS ones not with it
    plain = r"--listen tcp/0\.0\.0\.0:7447: a plain endpoint.*tls/0\.0\.0\.0.*--insecure"
    with pytest.raises(ScenarioError, match=plain):
        check_launchable(experiment(), LaunchOptions(listen="tcp/0.0.0.0:7447", remote=(2,)))
    with pytest.raises(ScenarioError, match=r"--connect tcp/10\.0\.0\.2:7447: a plain endpoint"):
        check_launchable(experiment(), LaunchOptions(connect=("tcp/10.0.0.2:7447",)))
    with pytest.raises(ScenarioError, match="--insecure runs plain endpoints"):
        check_launchable(experiment(), LaunchOptions(listen="tls/127.0.0.1:7447", insecure=True))
    check_launchable(experiment(), LaunchOptions(listen="tcp/127.0.0.1:7447", insecure=True))
    check_launchable(experiment(), LaunchOptions(listen="tls/0.0.0.0:7447", remote=(2,)))


def test_cli_launch_reports_bad_input_in_one_line(tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from vsform.cli import app

    runner = CliRunner()
    res = runner.invoke(app, ["launch", str(EXPERIMENT), "--out", str(tmp_path / "x"), "--set", "duration=3",
                              "--set", "perturbations=[]"])
    assert res.exit_code == 2 and "sample_period" in res.output and "Traceback" not in res.output
    sets = [a for s in SHORT for a in ("--set", s)]
    res = runner.invoke(app, ["launch", str(EXPERIMENT), "--out", str(tmp_path / "x"), *sets, "--kill", "3"])
    assert res.exit_code == 2 and "ROBOT@TIME" in res.output
    res = runner.invoke(app, ["launch", str(EXPERIMENT), "--clock", "fast"])
    assert res.exit_code == 2 and "lockstep or realtime" in res.output
    assert not (tmp_path / "x").exists()


# ---------------------------------------------------------------------------------------- real Zenoh
zenoh_needed = pytest.mark.skipif(
    __import__("importlib").util.find_spec("zenoh") is None, reason="needs eclipse-zenoh (vsform[runtime])")


def _gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


def run_launch(sc: Any, out: Path, options: LaunchOptions | None = None) -> tuple[Any, Any, dict[str, Any]]:
    """Launch, check that every process it started has ended, and read what the recorder wrote.

    The agents of ``options.remote`` are started here, as another machine would start them: from the
    run's launch.json, connecting to the hub endpoint ``options.listen``."""
    pids: dict[str, int] = {}
    remote: list[subprocess.Popen[bytes]] = []

    def started(p: dict[str, int]) -> None:
        pids.update(p)
        for r in options.remote if options is not None else ():
            assert options is not None and options.listen is not None
            creds = [] if options.insecure else ["--credentials", str(out / "credentials" / f"agent-{r}.json")]
            remote.append(subprocess.Popen(
                [sys.executable, "-m", "vsform.runtime.agent", str(out / "launch.json"), "--robot", str(r),
                 "--connect", options.listen, *creds], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))

    try:
        outcome = launch(sc, out, options, on_start=started)
        for p in remote:  # a remote agent ends by itself when the world says the run is done
            p.wait(30)
            assert p.returncode == 0
    finally:
        for p in remote:
            if p.poll() is None:
                p.kill()
                p.wait()
        for pid in pids.values():  # the launcher ends them all; make sure, and never leave one behind
            if not _gone(pid):
                os.kill(pid, signal.SIGKILL)
                pytest.fail(f"process {pid} outlived its launcher")
    assert pids and all(_gone(p) for p in pids.values())
    result = load_result(out / "result.nc")
    runtime = json.loads((out / "runtime.json").read_text())["info"]["runtime"]
    return outcome, result, runtime


class Injector(threading.Thread):
    """A stray peer on the bus that keeps publishing malformed messages and messages from non-neighbours."""

    def __init__(self, hub: str, run: str) -> None:
        super().__init__(daemon=True)
        from vsform.runtime.bus import Bus, BusConfig

        self.bus = Bus(BusConfig(connect=(hub,)))
        self.run_id = run
        self.halt = threading.Event()

    def run(self) -> None:
        r = self.run_id
        stray = m.StateMsg(run=r, robot=3, k=0, t=0.0, error=(0.5, -0.5, 0.1), hears={1: 0}).encode()
        wrong_sender = m.AckMsg(run=r, robot=3, k=0, hears={2: 0}).encode()
        wrong_version = json.dumps({**json.loads(stray), "v": 2}).encode()
        wrong_run = m.PoseMsg(run="another-run", robot=2, k=0, t=0.0, state=[0.0, 0.0, 0.0]).encode()
        while not self.halt.is_set():
            self.bus.put(m.link_key(r, 1, 3, "state"), stray)  # robot 3 is not robot 1's neighbour (path 1-2-3)
            self.bus.put(m.link_key(r, 1, 2, "state"), b"{not json")  # on the key of a neighbour: malformed
            self.bus.put(m.link_key(r, 2, 1, "ack"), wrong_sender)  # key says robot 1, payload robot 3
            self.bus.put(m.link_key(r, 3, 2, "state"), wrong_version)
            self.bus.put(m.robot_key(r, 2, "pose"), wrong_run)
            self.bus.put(m.robot_key(r, 1, "cmd"), b"\xff\xfe")
            time.sleep(0.02)
        self.bus.close()


@zenoh_needed
def test_lockstep_launch_equals_the_sampled_simulation_and_ignores_strays(tmp_path: Path) -> None:
    """Lockstep over Zenoh = simulate() with the same sample_period, to 1e-9, while a stray peer floods
    the bus with malformed and non-neighbour messages (dropped and counted, so the run is unchanged).

    An insecure run (plain TCP, unsigned messages), so that the stray can reach the message decoding at
    all: in an authenticated run it gets no link (tests/test_runtime_security.py)."""
    from vsform.runtime.bus import free_port
    from vsform.runtime.launch import InsecureBusWarning

    sc = experiment()
    hub = f"tcp/127.0.0.1:{free_port()}"
    inj = Injector(hub, "inject-test")
    options = LaunchOptions(listen=hub, run_id="inject-test", insecure=True)
    inj.start()
    try:
        with pytest.warns(InsecureBusWarning, match="unauthenticated"):
            outcome, res, rt = run_launch(sc, tmp_path / "lockstep", options)
    finally:
        inj.halt.set()
        inj.join(10)
    sim = simulate(sc)
    assert outcome.complete and res.info["complete"] and res.t.size == sim.t.size
    np.testing.assert_array_equal(res.t, sim.t)
    for name in ("pose", "velocity", "error", "desired", "place"):
        np.testing.assert_allclose(getattr(res, name), getattr(sim, name), rtol=0, atol=1e-9, err_msg=name)
    np.testing.assert_allclose(formation_index(res), formation_index(sim), rtol=0, atol=1e-9)
    agents, world = rt["agents"], rt["world"]
    assert agents["1"]["non_neighbour"] >= 1 and agents["1"]["malformed"] >= 1
    assert agents["2"]["malformed"] >= 2 and agents["3"]["malformed"] >= 1  # wrong sender and wrong run; version
    assert agents["2"]["non_neighbour"] == agents["3"]["non_neighbour"] == 0
    assert world["malformed"] >= 1
    assert all(a["steps"] == 61 and a["commands_sent"] == 61 and a["wait_timeouts"] == 0 for a in agents.values())
    assert world["commands"] == 3 * 61 and world["missing_commands"] == 0
    notes = agents["1"]["notes"]
    assert "not a neighbour" in notes["non_neighbour"][0] and "not JSON" in notes["malformed"][0]
    assert any("robot 1's; the message says robot 3" in n for n in agents["2"]["notes"]["malformed"])
    assert any("another-run" in n for n in agents["2"]["notes"]["malformed"])
    assert any("schema version 2" in n for n in agents["3"]["notes"]["malformed"])
    assert any("robot/1/cmd: not JSON" in n for n in world["malformed_notes"])
    # the recorder wrote what `vsform run` writes
    for f in ("result.nc", "trajectory.csv", "index.csv", "scenario.yaml", "runtime.json", "launch.json"):
        assert (tmp_path / "lockstep" / f).is_file()


@zenoh_needed
def test_lockstep_e_puck_case_with_a_remote_agent_equals_the_simulation(tmp_path: Path) -> None:
    """The Section-5 e-puck case (camera noise, latency and dropped frames; wheel limits, stepper
    quantisation, command latency and loss), robot 3's agent started apart from the launcher (as on
    another machine): the same numbers as the sampled loop, and the same counts of drops and losses."""
    from vsform.runtime.bus import free_port

    sc = load_scenario(ROOT / "scenarios" / "epuck-lab.yaml", ["duration=3", "perturbations[1].time=1.0"])
    options = LaunchOptions(listen=f"tls/127.0.0.1:{free_port()}", remote=(3,))
    outcome, res, rt = run_launch(sc, tmp_path / "epuck", options)
    sim = simulate(sc)
    assert outcome.complete and "agent-3" not in outcome.returncodes and rt["agents"]["3"]["steps"] == 76
    for name in ("pose", "velocity", "error"):
        np.testing.assert_allclose(getattr(res, name), getattr(sim, name), rtol=0, atol=1e-9, err_msg=name)
    for key in ("frames", "frames_dropped", "commands", "commands_lost", "commands_saturated"):
        assert res.info[key] == sim.info[key], key
    assert sim.info["frames_dropped"] > 0 and sim.info["commands_saturated"] > 0


@zenoh_needed
def test_lockstep_equals_the_simulation_when_a_first_frame_is_dropped(tmp_path: Path) -> None:
    """The sampled loop holds every robot at rest until a frame of each has arrived; so must the agents
    (the world publishes no pose before that), else the robots already seen start early."""
    seed, drop = 0, 0.3
    first = np.random.default_rng(np.random.SeedSequence(seed).spawn(3)[1]).random(3) >= drop  # the drop stream
    assert first.any() and not first.all()  # the first frame is dropped for some robots only
    sc = load_scenario(EXPERIMENT, ["duration=1", "sample_period=0.05", "perturbations=[]",
                                    f"sensing.drop={drop}", f"seed={seed}"])
    outcome, res, _ = run_launch(sc, tmp_path / "drop")
    sim = simulate(sc)
    assert outcome.complete
    for name in ("pose", "velocity"):
        np.testing.assert_allclose(getattr(res, name), getattr(sim, name), rtol=0, atol=1e-9, err_msg=name)


@zenoh_needed
def test_dynamic_law_lockstep_equals_the_simulation(tmp_path: Path) -> None:
    """The dynamic law (36) per agent, against a plant whose m, J differ from the law's (29)."""
    sc = load_scenario(ROOT / "scenarios" / "dynamic-mismatch.yaml",
                       ["duration=2", "perturbations=[]", "sample_period=0.02"])
    outcome, res, _ = run_launch(sc, tmp_path / "dynamic")
    sim = simulate(sc)
    assert outcome.complete and res.law == "dynamic" and res.force is not None
    for name in ("pose", "velocity", "force", "velocity_error"):
        np.testing.assert_allclose(getattr(res, name), getattr(sim, name), rtol=0, atol=1e-9, err_msg=name)


@zenoh_needed
@pytest.mark.parametrize("policy", ["drop_both", "drop_one"])
def test_message_loss_degrades_the_index_without_a_crash(tmp_path: Path, policy: str) -> None:
    """20 % Bernoulli loss on every link (a short timeout, so couplings drop and come back): the run
    completes, equals the simulator's realisation of the same channels and timeout policy (drop_both:
    by the agents' handshake), and the index is worse."""
    lossy = experiment("network.loss=0.2", "network.timeout=0.11", f"network.on_timeout={policy}")
    outcome, res, rt = run_launch(lossy, tmp_path / "loss")
    sim = simulate(lossy)
    assert outcome.complete
    np.testing.assert_allclose(res.pose, sim.pose, rtol=0, atol=1e-9)
    lost = sum(a["lost_in_channel"] for a in rt["agents"].values())
    assert lost == sim.info["network"]["messages_lost"] and 0.1 < lost / sim.info["network"]["messages_sent"] < 0.3
    assert sum(a["couplings_dropped"] for a in rt["agents"].values()) >= 1
    ideal = simulate(experiment())
    i_loss, i_ideal = formation_index(res), formation_index(ideal)
    assert i_loss.max() > i_ideal.max()
    assert integral(res.t, i_loss, 1.0) > integral(ideal.t, i_ideal, 1.0)


@zenoh_needed
def test_killing_one_of_five_agents_stops_its_robot_and_the_others_keep_formation(tmp_path: Path) -> None:
    sc = pentagon()
    t_kill, h = 1.0, 0.05
    outcome, res, rt = run_launch(sc, tmp_path / "kill", LaunchOptions(faults=Faults(kill={3: t_kill})))
    assert outcome.complete and outcome.returncodes["agent-3"] == -signal.SIGKILL
    assert rt["agents_without_report"] == [3] and sorted(rt["agents"]) == ["1", "2", "4", "5"]
    # before the kill, the deployed run is the simulated one
    sim = simulate(sc)
    before = res.t <= t_kill + 1e-9
    np.testing.assert_allclose(res.pose[before], sim.pose[before], rtol=0, atol=1e-9)
    # the world's watchdog stops robot 3 at the first instant its last command (of t_kill - h) is more
    # than command_timeout old
    timeout = rt["world"]["command_timeout"]
    t_stop = t_kill + timeout
    stopped = res.t >= t_stop - 1e-9
    assert np.array_equal(res.pose[stopped, 2], np.broadcast_to(res.pose[stopped][0, 2], res.pose[stopped, 2].shape))
    assert np.linalg.norm(res.pose[stopped][0, 2, :2] - res.pose[res.t >= t_kill - 1e-9][0, 2, :2]) > 0  # it held
    events = [(e["what"], e["robot"], e["t"]) for e in rt["events"]]
    assert ("agent_lost", 3, t_kill) in events
    assert any(w == "watchdog_stop" and r == 3 and abs(t - t_stop) < 1e-9 for w, r, t in events)
    # its neighbours drop the coupling once its last message is older than network.timeout
    drops = {r: t for w, r, t in events if w == "coupling_dropped"}
    assert set(drops) == {2, 4} and all(t_kill - h + 0.3 < t <= t_kill + 0.3 + 1e-9 for t in drops.values())
    # the four survivors stay in formation: their index (43) decays; the dead robot is left behind
    survivors = [0, 1, 3, 4]
    i_surv = formation_index_of(res.pose[:, survivors, :2], res.place[:, survivors])
    at_kill = i_surv[np.argmin(abs(res.t - t_kill))]
    assert i_surv[-1] < 0.35 * at_kill and i_surv[-1] < 0.02
    assert np.all(np.diff(i_surv[res.t >= 2.0]) < 0)
    assert formation_index(res)[-1] > 100 * i_surv[-1]


@zenoh_needed
def test_an_agent_that_joins_late_takes_its_place(tmp_path: Path) -> None:
    """Robot 3's agent starts at t = 1 s: its robot waits at rest, then the agent steers it into its place."""
    sc = pentagon(perturbations=[])
    t_join = 1.0
    outcome, res, rt = run_launch(sc, tmp_path / "join", LaunchOptions(faults=Faults(join={3: t_join})))
    assert outcome.complete and sorted(rt["agents"]) == ["1", "2", "3", "4", "5"]
    before, after = res.t <= t_join + 1e-9, res.t > t_join + 1e-9
    assert np.array_equal(res.pose[before, 2], np.broadcast_to(res.pose[0, 2], res.pose[before, 2].shape))  # at rest
    assert np.all(np.abs(res.velocity[after][:, 2, 0]) > 0)
    events = [(e["what"], e["robot"], e["t"]) for e in rt["events"]]
    assert ("join_due", 3, t_join) in events and ("agent_up", 3, t_join) in events
    # the handshake couples it and its two neighbours at its first instant, on both ends at once
    assert {r for w, r, t in events if w == "coupling_started" and t == t_join} == {2, 3, 4}
    assert rt["agents"]["3"]["steps"] == 81 - round(t_join / 0.05)
    err3 = np.linalg.norm(res.error[:, 2, :2], axis=-1)
    index = formation_index(res)
    k = int(np.argmin(abs(res.t - t_join)))
    assert err3[-1] < 0.05 * err3[k] and index[-1] < 0.01 * index[k]


@zenoh_needed
def test_realtime_keeps_its_rate_and_stays_in_formation(tmp_path: Path) -> None:
    sc = experiment()
    outcome, res, rt = run_launch(sc, tmp_path / "rt", LaunchOptions(clock="realtime"))
    world = rt["world"]
    assert outcome.complete and world["clock"] == "realtime"
    assert 0.97 * sc.duration <= world["wall_s"] <= 1.1 * sc.duration
    assert world["mean_lateness_s"] < 0.1 * sc.sample_period and world["max_lateness_s"] < sc.sample_period
    assert world["instants"] == 61 and world["commands"] >= 0.9 * 3 * 61
    for a in rt["agents"].values():
        assert a["steps"] >= 55 and a["missed_poses"] <= 6
    sim = simulate(sc)
    i_rt, i_sim = formation_index(res), formation_index(sim)
    assert i_rt.max() < 1.5 * i_sim.max() and i_rt[-1] < 1.5 * i_sim[-1]


@zenoh_needed
@pytest.mark.slow
def test_ctrl_c_ends_every_process_and_writes_the_results(tmp_path: Path) -> None:
    out = tmp_path / "cli"
    cmd = [sys.executable, "-m", "vsform.cli", "launch", str(EXPERIMENT), "--out", str(out), "--no-figures",
           "--set", "sample_period=0.05", "--set", "duration=40", "--clock", "realtime"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "COLUMNS": "200"})
    try:
        deadline = time.monotonic() + 90
        started = False
        while time.monotonic() < deadline and not started:  # wait for the run to have started
            started = any("started:" in p.read_text(errors="replace")
                          for p in tmp_path.glob(".cli.*.partial/logs/world.log"))
            time.sleep(0.2)
        assert started
        time.sleep(3.0)
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, stderr
    res = load_result(out / "result.nc")
    rt = json.loads((out / "runtime.json").read_text())["info"]
    assert not rt["complete"] and rt["runtime"]["world"]["stop_reason"] == "interrupted (Ctrl-C)"
    assert 0 < res.t[-1] < 40 and rt["runtime"]["agents_without_report"] == []
    summary = json.loads((out / "summary.json").read_text())
    assert summary["runtime"]["interrupted"] and all(c is not None for c in summary["runtime"]["returncodes"].values())
    ps = subprocess.run(["ps", "-eo", "args"], capture_output=True, text=True).stdout
    assert str(tmp_path) not in ps  # no process of this run is left
    assert "stopped at t =" in stdout


@zenoh_needed
@pytest.mark.slow
@pytest.mark.parametrize(("sig", "clock"), [(signal.SIGINT, "realtime"), (signal.SIGTERM, "lockstep")],
                         ids=["ctrl-c-realtime", "sigterm-lockstep"])
def test_an_interrupt_while_the_processes_start_ends_the_run_promptly(tmp_path: Path, sig: int, clock: str) -> None:
    """Ctrl-C (or SIGTERM) right after the processes are spawned, before any of them has subscribed: the
    stop message must still reach them (it is published again until they are gone), so the run ends at
    once -- not at the end of its 1200 s -- every process ends, and the run is written, interrupted. (A
    lockstep run on a quiet machine simulates tens of seconds per second of wall time, and the stop takes
    a republish period or two to reach agents that subscribe late: one CI run stopped at t = 57 s of a
    120 s run. The bound is a tenth of the run: "at once", against "at its end".)"""
    out = tmp_path / "early"
    duration = 1200.0
    cmd = [sys.executable, "-m", "vsform.cli", "launch", str(EXPERIMENT), "--out", str(out), "--no-figures",
           "--set", "sample_period=0.05", "--set", f"duration={duration:g}", "--clock", clock]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "COLUMNS": "200"})
    try:
        deadline = time.monotonic() + 60
        spawned = False
        while time.monotonic() < deadline and not spawned:  # the last process's log is opened as it starts
            spawned = any(tmp_path.glob(".early.*.partial/logs/agent-3.log"))
            time.sleep(0.02)
        assert spawned
        t_sig = time.monotonic()
        proc.send_signal(sig)
        stdout, stderr = proc.communicate(timeout=90)
        waited = time.monotonic() - t_sig
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, stderr
    assert waited < 45.0  # start-up, the stop, the recorder's write: seconds, far from the 1200 s run
    res = load_result(out / "result.nc")
    rt = json.loads((out / "runtime.json").read_text())["info"]
    assert not rt["complete"] and rt["runtime"]["world"]["stop_reason"] == "interrupted (Ctrl-C)"
    assert rt["runtime"]["world_done"] and res.t[0] == 0.0 and res.t[-1] < 0.1 * duration
    summary = json.loads((out / "summary.json").read_text())
    assert summary["runtime"]["interrupted"] and not summary["runtime"]["complete"]
    assert all(c is not None for c in summary["runtime"]["returncodes"].values())
    ps = subprocess.run(["ps", "-eo", "args"], capture_output=True, text=True).stdout
    assert str(tmp_path) not in ps  # no process of this run is left
    assert "stopped at t =" in stdout


def test_connect_hint_names_a_host_to_connect_to_not_a_wildcard() -> None:
    """`--listen tcp/0.0.0.0:7447` is where the hub listens; a remote agent must connect to this host."""
    import socket

    from vsform.runtime.launch import connect_hint

    assert connect_hint("tcp/0.0.0.0:7447", "lab-pc") == "tcp/lab-pc:7447"
    assert connect_hint("tcp/[::]:7447", "lab-pc") == "tcp/lab-pc:7447"
    assert connect_hint("udp/0.0.0.0:7447", "10.0.0.2") == "udp/10.0.0.2:7447"
    assert connect_hint("tcp/0.0.0.0:7447") == f"tcp/{socket.gethostname() or '<this-host>'}:7447"
    for given in ("tcp/192.168.1.10:7447", "tcp/lab-pc.local:7447", "tcp/[fe80::1]:7447", "tcp/127.0.0.1:7447"):
        assert connect_hint(given, "lab-pc") == given  # an address to connect to already
    assert "0.0.0.0" not in connect_hint("tcp/0.0.0.0:7447")


def test_signals_while_the_processes_start_are_held_then_delivered() -> None:
    """A Ctrl-C/SIGTERM while the launcher starts its processes is delivered only once they are all
    started (a KeyboardInterrupt inside Popen could orphan one), to the handler there was, once each."""
    from vsform.runtime.launch import _signals_held

    got: list[int] = []
    before = {s: signal.signal(s, lambda signum, frame: got.append(signum)) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        with _signals_held():
            for s in (signal.SIGTERM, signal.SIGINT, signal.SIGTERM):
                os.kill(os.getpid(), s)
            time.sleep(0.05)
            assert got == []
        assert got == [signal.SIGTERM, signal.SIGINT]
    finally:
        for s, h in before.items():
            signal.signal(s, h)


def test_an_agent_whose_commands_never_arrive_fails_the_launch(tmp_path):
    """An agent that took part but from which not one command reached the world (it dropped every pose,
    say) left its robot to the watchdog: the launch is not 'complete' for that (runtime/launch._failures)."""
    from vsform.runtime.launch import LaunchOutcome, _failures

    sc = experiment()
    outcome = LaunchOutcome(tmp_path, "run-1", True, False, sc.duration, {"recorder": 0, "world": 0}, "", 1.0)
    counts = {"members_at_end": [1, 2, 3], "commands_per_robot": [40, 0, 40]}
    done = m.DoneMsg(run="run-1", complete=True, t_end=sc.duration, samples=41, counts=counts)
    reasons = _failures(sc, LaunchOptions(), tmp_path, outcome, done, {}, set())
    assert reasons == [(m.agent_role(2), "robot 2's agent took part but no command of it reached the world (its "
                        "log says why, e.g. poses it dropped as malformed): the robot was held by the watchdog")]
    ok = m.DoneMsg(run="run-1", complete=True, t_end=sc.duration, samples=41,
                   counts={**counts, "commands_per_robot": [40, 3, 40]})
    assert _failures(sc, LaunchOptions(), tmp_path, outcome, ok, {}, set()) == []
