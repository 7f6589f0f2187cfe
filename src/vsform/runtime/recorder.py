"""The recorder process: the world's true states, the events and the agents' counters, written as the
result of ``vsform run`` (``result.nc``, ``trajectory.csv``, ``index.csv``, ``scenario.yaml``) plus
``runtime.json`` (events and counters), so that every plot and metric works on a deployed run.

The arrays come from :class:`~vsform.runtime.messages.TruthMsg` (true state, actual velocity, input
held) and are packed by :func:`vsform.sim.sampled.pack_result` -- the same function the sampled
loop uses -- so errors (14), desired motion and places are computed as for a simulated run. A run
that was stopped or lost its world is written up to the last output sample received (``info``
says ``complete: false``).
"""

from __future__ import annotations

import argparse
import errno
import json
import signal
import sys
import time
from collections.abc import Callable
from pathlib import Path
from types import FrameType
from typing import Any

import numpy as np

from vsform.build import build_system
from vsform.config.load import scenario_from_dict
from vsform.errors import VsformError
from vsform.io import atomic_path
from vsform.result import Result
from vsform.runtime import messages as m
from vsform.runtime.bus import Bus, Item
from vsform.runtime.config import RuntimeConfig, read_config
from vsform.runtime.security import open_bus, security_summary
from vsform.sim.sampled import pack_result
from vsform.timebase import output_grid

REPORT_GRACE = 3.0
"""Seconds the recorder waits, after the world is done, for the live agents' reports."""


class Recorder:
    """Collects a run's messages; :meth:`result` packs them."""

    def __init__(self, cfg: RuntimeConfig, bus: Bus) -> None:
        self.cfg, self.bus, self.run = cfg, bus, cfg.run
        self.sc = scenario_from_dict(cfg.scenario, "runtime configuration")
        self.system = build_system(self.sc)
        self.truth: dict[int, m.TruthMsg] = {}
        self.events: list[m.EventMsg] = []
        self.reports: dict[int, m.AgentReport] = {}
        self.done: m.DoneMsg | None = None
        self.alive: set[int] = set()
        self.world_seen = False
        self.world_gone = False
        self.launcher_gone = False
        self.malformed = 0
        self.terminate = False  # SIGTERM: stop waiting and write what has arrived
        self.world_alive = False
        self.stop_at: float | None = None  # wall time a stop message arrived

    def start(self) -> None:
        run, b = self.run, self.bus
        b.subscribe(m.world_key(run, "truth"), "truth")
        b.subscribe(m.world_key(run, "event"), "event")
        b.subscribe(m.world_key(run, "done"), "done")
        b.subscribe(m.robots_key(run, "report"), "report")
        b.subscribe(m.stop_key(run), "stop")
        b.watch(f"{m.PREFIX}/{run}/alive/**")
        b.token(m.alive_key(run, "recorder"))
        deadline = time.monotonic() + self.cfg.startup_timeout
        self.pump(lambda: self.world_seen, deadline)
        b.token(m.ready_key(run, "recorder", self.cfg.digest))

    def pump(self, until: Callable[[], bool], deadline: float | None) -> bool:
        return self.bus.pump(until, deadline, lambda: self.terminate, self.dispatch)

    def dispatch(self, item: Item) -> None:
        if item.tag == "token":
            kind, role, robot, _ = m.parse_token(item.key)
            if kind != "alive":
                return
            if role == "robot" and robot is not None:
                (self.alive.add if item.alive else self.alive.discard)(robot)
            elif role == "world":
                self.world_alive = bool(item.alive)
                self.world_seen |= bool(item.alive)
                self.world_gone = self.world_seen and not item.alive
            elif role == "launcher" and not item.alive and self.cfg.watch_launcher:
                self.launcher_gone = True
            return
        if item.tag == "stop":
            self.stop_at = time.monotonic() if self.stop_at is None else self.stop_at
            return
        try:
            msg = m.decode(item.payload, run=self.run, key=item.key, sender=item.sender)
        except m.MalformedMessageError:
            self.malformed += 1
            return
        if isinstance(msg, m.TruthMsg):
            self.truth[msg.index] = msg
        elif isinstance(msg, m.EventMsg):
            self.events.append(msg)
        elif isinstance(msg, m.AgentReport):
            self.reports[msg.robot] = msg
        elif isinstance(msg, m.DoneMsg):
            self.done = msg
        else:
            self.malformed += 1

    def record(self) -> None:
        """Wait for the end of the run (the world's done, or the world/launcher gone), then for the
        missing samples and the live agents' reports (a few seconds at most)."""
        def over() -> bool:
            stopped = self.stop_at is not None and (not self.world_alive or time.monotonic() - self.stop_at > 10.0)
            return self.done is not None or self.world_gone or self.launcher_gone or stopped

        self.pump(over, None)
        deadline = time.monotonic() + REPORT_GRACE
        want = self.done.samples if self.done is not None else None
        self.pump(lambda: (want is None or len(self.truth) >= want) and self.alive <= set(self.reports), deadline)

    def result(self) -> Result:
        """The recorded run as a :class:`~vsform.result.Result` (the contiguous samples from t = 0)."""
        n_ok = 0
        while n_ok in self.truth:
            n_ok += 1
        msgs = [self.truth[k] for k in range(n_ok)]
        n, k = self.system.n_robots, self.system.state_size
        t = np.array([x.t for x in msgs], dtype=float)
        states = np.array([x.state for x in msgs], dtype=float).reshape(n_ok, n, k)
        vel = np.array([x.velocity for x in msgs], dtype=float).reshape(n_ok, n, 2)
        inputs = np.array([x.applied for x in msgs], dtype=float).reshape(n_ok, n, 2)
        world = dict(self.done.counts) if self.done is not None else {}
        info = {
            "loop": "runtime", "clock": self.cfg.clock, "plant": self.sc.plant.type,
            "sample_period": self.sc.sample_period, "run": self.run,
            "complete": bool(self.done is not None and self.done.complete and n_ok == self.system_grid_size()
                             and not self.members_lost()),
            **{key: world.get(key, 0) for key in ("frames", "frames_dropped", "commands", "commands_lost",
                                                  "commands_saturated")},
            "runtime": self.runtime_info(n_ok),
        }
        return pack_result(self.system, t, states, vel, inputs, self.sc.to_dict(), info)

    def members_lost(self) -> list[int]:
        """The robots whose agents did not take part to the end -- lost, or never up -- other than those
        killed on purpose (``--kill``): such a run did not complete as asked."""
        if self.done is None:
            return []
        members = set(self.done.counts.get("members_at_end") or [])
        return sorted(set(range(1, self.system.n_robots + 1)) - members - set(self.cfg.faults.kill))

    def system_grid_size(self) -> int:
        return int(output_grid(self.sc.duration, self.sc.output_step).size)

    def runtime_info(self, n_ok: int) -> dict[str, Any]:
        events = sorted(self.events, key=lambda e: (e.t, e.source))
        return {
            "world": dict(self.done.counts) if self.done is not None else None,
            "world_done": self.done is not None,
            "samples_recorded": n_ok,
            "agents": {str(r): {**rep.counts, "last_step": rep.last_step, "notes": rep.notes}
                       for r, rep in sorted(self.reports.items())},
            "agents_without_report": sorted(set(range(1, self.system.n_robots + 1)) - set(self.reports)),
            "events": [{"t": e.t, "source": e.source, "what": e.what, "robot": e.robot, "detail": e.detail}
                       for e in events],
            "recorder_malformed": self.malformed,
            "members_lost": self.members_lost(),
            "security": self.security(),
        }

    def security(self) -> dict[str, Any]:
        """Each process's message checks: what it accepted and dropped, by reason (docs/security.md)."""
        world = self.done.counts.get("security") if self.done is not None else None
        return {"mode": self.cfg.security.mode, "recorder": security_summary(self.bus), "world": world,
                "agents": {str(r): rep.security for r, rep in sorted(self.reports.items())}}

    def write(self, out: Path) -> Result:
        """Write result.nc, trajectory.csv, index.csv, scenario.yaml and runtime.json into ``out``."""
        res = self.result()
        out.mkdir(parents=True, exist_ok=True)
        if res.t.size:
            res.save(out / "result.nc")
            res.write_csv(out)
        with atomic_path(out / "scenario.yaml") as tmp:
            tmp.write_text(self.sc.to_yaml(), encoding="utf-8")
        with atomic_path(out / "runtime.json") as tmp:
            tmp.write_text(json.dumps(_json_ready({"info": res.info}), indent=1, allow_nan=False) + "\n",
                           encoding="utf-8")
        return res


def _json_ready(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _json_ready(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_json_ready(v) for v in x]
    if isinstance(x, float) and not np.isfinite(x):
        return None
    if isinstance(x, np.generic):
        return _json_ready(x.item())
    return x


def main(argv: list[str] | None = None) -> int:
    """``python -m vsform.runtime.recorder CONFIG [--out DIR] [--credentials FILE] [--connect EP]... [--listen EP]...``
    """
    p = argparse.ArgumentParser(prog="python -m vsform.runtime.recorder", description="records a run")
    p.add_argument("config")
    p.add_argument("--out", default=None)
    p.add_argument("--credentials", default=None, help="the recorder's credentials file (an authenticated run)")
    p.add_argument("--connect", action="append", default=[])
    p.add_argument("--listen", action="append", default=[])
    a = p.parse_args(argv)

    cfg = read_config(a.config)
    out = Path(a.out if a.out is not None else (cfg.out or "."))
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the run ends by the world's done message
    try:
        bus = open_bus(cfg, m.RECORDER, a.credentials, tuple(a.connect), tuple(a.listen))
    except VsformError as exc:
        print(f"error: {exc}", flush=True)
        return 2
    rec = Recorder(cfg, bus)

    def on_term(signum: int, frame: FrameType | None) -> None:
        rec.terminate = True

    signal.signal(signal.SIGTERM, on_term)
    try:
        rec.start()
        rec.record()
    finally:
        bus.close()
    try:
        rec.write(out)
    except OSError as exc:  # the launcher quotes this line as the root cause
        where = exc.filename or out
        if exc.errno == errno.ENOSPC:
            print(f"error: could not write the results: no space left on {where}", flush=True)
        else:
            print(f"error: could not write the results into {out}: {exc}", flush=True)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
