"""Cost of the runtime's authentication, per message (issue 16; docs/security.md).

    python benchmarks/bench_bus_auth.py               # both tables
    python benchmarks/bench_bus_auth.py --n 5000      # more round trips over Zenoh
    python benchmarks/bench_bus_auth.py --json        # one JSON object instead of the tables

Table 1, the message checks alone (one process, no network), per message and payload size: encoding and
decoding the JSON body (what every run pays, secure or not), sealing (:meth:`vsform.runtime.security.Auth.seal`:
an Ed25519 signature over key expression and envelope) and opening (:meth:`~vsform.runtime.security.Auth.open`:
the signature verified, the sender's role checked against the key, the run and the sequence number),
and for comparison an HMAC-SHA256 tag of the same bytes (what a shared-key design would cost; it was not
chosen, as a receiver able to check a MAC can also forge it). The payloads are those of a run: a pose,
a neighbour state, the world's truth for 5 and for 100 robots.

Table 2, over Zenoh (two peer sessions in this process, on 127.0.0.1): the median and 90th percentile
one-way time (half a ping-pong round trip) of a 200-byte message, reliable and blocking as in the
runtime, over plain TCP (``--insecure``), over TLS with mutual authentication and access control
(messages unsigned), and over TLS + access control + sealed messages (the default). Each figure is one
measurement on a shared machine: compare rows of the same run.
"""

from __future__ import annotations

import argparse
import hashlib
import hmac
import json
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable
from typing import Any

from vsform.runtime import messages as m
from vsform.runtime import security as sec
from vsform.runtime.bus import Bus, BusConfig, free_port

RUN = "bench-auth"


def _per_call(fn: Callable[[], object], min_time: float = 0.3) -> float:
    """Seconds per call of ``fn`` (the best of 3 batches, each at least ``min_time`` seconds)."""
    n = 1
    while True:
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        dt = time.perf_counter() - t0
        if dt >= min_time / 10:
            break
        n *= 4
    reps = max(1, int(n * (min_time / 3) / max(dt, 1e-9)))
    best = float("inf")
    for _ in range(3):
        t0 = time.perf_counter()
        for _ in range(reps):
            fn()
        best = min(best, (time.perf_counter() - t0) / reps)
    return best


def payloads() -> dict[str, tuple[str, m.BaseMessage]]:
    """(key expression, message) of each payload measured."""
    def truth(n: int) -> m.TruthMsg:
        return m.TruthMsg(run=RUN, index=12, t=0.6, state=[[0.1 * i, -0.2 * i, 0.3] for i in range(n)],
                          velocity=[(0.5, 0.1)] * n, applied=[(0.5, 0.1)] * n)

    return {
        "pose": (m.robot_key(RUN, 2, "pose"),
                 m.PoseMsg(run=RUN, robot=2, k=12, t=0.6, state=[0.123456789, -1.23456789, 0.7853981], frame_time=0.55,
                           members=[1, 2, 3])),
        "state": (m.link_key(RUN, 1, 2, "state"),
                  m.StateMsg(run=RUN, robot=2, k=12, t=0.6, error=(0.0123456789, -0.0012345678, 0.001234567),
                             hears={1: 11, 3: 12})),
        "truth N=5": (m.world_key(RUN, "truth"), truth(5)),
        "truth N=100": (m.world_key(RUN, "truth"), truth(100)),
    }


def bench_checks() -> list[dict[str, Any]]:
    public, private = sec.issue(RUN, m.roles_of(3), valid_s=3600)
    world = sec.Auth.of(public, RUN, private[m.WORLD])
    agent = sec.Auth.of(public, RUN, private[m.agent_role(2)])
    mac_key = os.urandom(32)
    rows = []
    for name, (key, msg) in payloads().items():
        sender = world if name.startswith("truth") or name == "pose" else agent
        receiver = sec.Auth.of(public, RUN, private[m.RECORDER])
        body = msg.encode()
        kind = type(msg)
        sealed = sender.seal(key, body)

        def open_fresh(receiver: sec.Auth = receiver, key: str = key, sealed: bytes = sealed) -> object:
            receiver._last.clear()  # every call a first message: all the checks, and accepted
            return receiver.open(key, sealed)

        def decode(body: bytes = body, kind: type[m.BaseMessage] = kind) -> object:
            return m.decode(body, run=RUN, expect=kind)

        def seal(key: str = key, body: bytes = body, sender: sec.Auth = sender) -> object:
            return sender.seal(key, body)

        def mac(key: str = key, body: bytes = body) -> object:
            return hmac.new(mac_key, key.encode() + body, hashlib.sha256).digest()

        assert open_fresh() is not None
        rows.append({
            "payload": name, "bytes": len(body), "envelope_bytes": len(sealed),
            "encode_us": 1e6 * _per_call(msg.encode), "decode_us": 1e6 * _per_call(decode),
            "seal_us": 1e6 * _per_call(seal), "open_us": 1e6 * _per_call(open_fresh),
            "hmac_us": 1e6 * _per_call(mac),
        })
    return rows


def _ping_pong(mode: str, n: int) -> dict[str, Any]:
    """Median / p90 one-way time of ``n`` ping-pongs between two sessions in ``mode``."""
    port = free_port()
    public, private = sec.issue(RUN, m.roles_of(2), valid_s=3600)
    acl = sec.zenoh_acl(RUN, [1, 2])

    def config(role: str, listen: tuple[str, ...], connect: tuple[str, ...]) -> tuple[BusConfig, sec.Auth | None]:
        if mode == "tcp":
            return BusConfig(listen=listen, connect=connect), None
        tls = sec.zenoh_tls(public.ca, private[role])
        auth = sec.Auth.of(public, RUN, private[role]) if mode == "tls+acl+signed" else None
        return BusConfig(listen=listen, connect=connect, tls=tls, acl=acl), auth

    proto = "tcp" if mode == "tcp" else "tls"
    a_cfg, a_auth = config(m.agent_role(1), (f"{proto}/127.0.0.1:{port}",), ())
    b_cfg, b_auth = config(m.agent_role(2), (f"{proto}/127.0.0.1:0",), (f"{proto}/127.0.0.1:{port}",))
    a, b = Bus(a_cfg, auth=a_auth), Bus(b_cfg, auth=b_auth)
    try:
        ping, pong = m.link_key(RUN, 2, 1, "state"), m.link_key(RUN, 1, 2, "state")
        a.subscribe(pong, "pong")
        b.subscribe(ping, "ping")
        if not b.wait_for_peer(20):
            raise RuntimeError(f"{mode}: the two sessions did not connect")
        body = b"x" * 200
        deadline = time.monotonic() + 20
        while True:  # until each side's subscription has reached the other: a put before that goes nowhere
            a.put(ping, body)
            item = b.get(0.2)
            if item is not None:
                b.put(pong, item.payload)
                if a.get(0.5) is not None:
                    break
            if time.monotonic() > deadline:
                raise RuntimeError(f"{mode}: no message got through")
        while b.get(0.2) is not None or a.get(0.2) is not None:
            pass
        times = []
        for k in range(n + 50):
            t0 = time.perf_counter()
            a.put(ping, body)
            while True:  # b answers from its inbox, as a process of the runtime would
                item = b.get(5.0)
                if item is None:
                    raise RuntimeError(f"{mode}: a ping was lost")
                b.put(pong, item.payload)
                break
            if a.get(5.0) is None:
                raise RuntimeError(f"{mode}: a pong was lost")
            if k >= 50:  # after the warm-up
                times.append((time.perf_counter() - t0) / 2)
        assert a_auth is None or a_auth.rejected() == 0
        q = statistics.quantiles(times, n=10)
        return {"transport": mode, "n": n, "median_us": 1e6 * statistics.median(times), "p90_us": 1e6 * q[-1]}
    finally:
        b.close()
        a.close()


def bench_zenoh(n: int) -> list[dict[str, Any]]:
    return [_ping_pong(mode, n) for mode in ("tcp", "tls+acl", "tls+acl+signed")]


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--n", type=int, default=2000, help="ping-pongs per transport (default 2000)")
    p.add_argument("--json", action="store_true", help="one JSON object instead of the tables")
    a = p.parse_args()
    checks = bench_checks()
    zen = bench_zenoh(a.n)
    meta = {"python": sys.version.split()[0], "machine": platform.machine(), "cpus": os.cpu_count(),
            "load_average": os.getloadavg()[0]}
    if a.json:
        print(json.dumps({"meta": meta, "checks": checks, "zenoh": zen}, indent=1))
        return 0
    print(f"# message checks, per message (python {meta['python']}, {meta['cpus']} cores, "
          f"load {meta['load_average']:.1f})")
    print(f"{'payload':<12} {'bytes':>6} {'sealed':>7} {'encode':>8} {'decode':>8} {'seal':>8} {'open':>8} "
          f"{'hmac':>8}   [us]")
    for r in checks:
        print(f"{r['payload']:<12} {r['bytes']:>6} {r['envelope_bytes']:>7} {r['encode_us']:>8.1f} "
              f"{r['decode_us']:>8.1f} {r['seal_us']:>8.1f} {r['open_us']:>8.1f} {r['hmac_us']:>8.2f}")
    print()
    print("# over Zenoh, one-way time of a 200-byte message (half a ping-pong), two sessions on 127.0.0.1")
    print(f"{'transport':<16} {'n':>6} {'median':>9} {'p90':>9} {'+median':>9}   [us]")
    base = zen[0]["median_us"]
    for r in zen:
        print(f"{r['transport']:<16} {r['n']:>6} {r['median_us']:>9.1f} {r['p90_us']:>9.1f} "
              f"{r['median_us'] - base:>+9.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
