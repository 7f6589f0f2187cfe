"""A thin layer over a Zenoh session: peer mode, explicit endpoints, reliable blocking publishers, and
one inbox (a thread-safe queue) per process that every subscription and liveliness change feeds.

Defaults: peer mode, listening on ``tcp/127.0.0.1`` (a free port), multicast scouting off (nothing
leaves the machine), gossip scouting on (peers that connect to a common endpoint learn each other's
listening locators over that link and connect directly: a full mesh on loopback), shared memory off.
Publishers use ``CongestionControl.BLOCK`` and reliable delivery: with Zenoh's default drop-when-congested,
bursts of express messages lost up to half of them on this kind of machine (see DEPENDENCIES.md);
the lockstep clock must lose none.

Security (:mod:`vsform.runtime.security`, docs/security.md): a ``BusConfig`` with ``tls`` makes every
link Zenoh TLS with mutual authentication (``tls/`` endpoints only; a plain one is refused) and, with
``acl``, applies Zenoh's access control; a ``Bus`` with a ``Sealer`` signs every payload it sends
(``seal``) and hands on only the payloads whose signature, sender, run and sequence ``open`` accepts
(the others are dropped and counted by the sealer), each :class:`Item` naming its authenticated sender.
"""

from __future__ import annotations

import contextlib
import json
import queue
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

from vsform.errors import CommunicationError

if TYPE_CHECKING:
    from vsform.runtime.messages import BaseMessage

LOOPBACK = "tcp/127.0.0.1:0"
LOOPBACK_TLS = "tls/127.0.0.1:0"


class Sealer(Protocol):
    """Signs what a process sends and checks what it receives (:class:`vsform.runtime.security.Auth`)."""

    def seal(self, key: str, body: bytes) -> bytes: ...

    def open(self, key: str, data: bytes) -> tuple[str, bytes] | None: ...


def import_zenoh() -> Any:
    """The ``zenoh`` module (``pip install 'vsform[runtime]'``), or a clear error."""
    try:
        import zenoh  # the optional extra [runtime], imported only when a session is opened
    except ImportError as exc:  # pragma: no cover - depends on the installation
        raise CommunicationError(
            "vsform launch needs Zenoh: pip install 'vsform[runtime]' (the eclipse-zenoh package)"
        ) from exc
    return zenoh


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port that was free on ``host`` a moment ago (the caller retries if it is taken meanwhile)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


@dataclass(frozen=True)
class BusConfig:
    """Where a process listens and what it connects to (Zenoh endpoints such as ``tcp/127.0.0.1:7447``)."""

    listen: tuple[str, ...] = (LOOPBACK,)
    connect: tuple[str, ...] = ()
    listen_must_succeed: bool = False
    tls: dict[str, Any] | None = field(default=None, repr=False)
    """Zenoh's ``transport.link.tls`` section (certificates and keys inline, base64): TLS links only."""
    acl: dict[str, Any] | None = field(default=None, repr=False)
    """Zenoh's ``access_control`` section (by certificate common name); needs ``tls``."""

    def zenoh_config(self) -> Any:
        """The Zenoh configuration: peer mode, these endpoints, no multicast scouting, no shared memory;
        with ``tls``, TLS links only (mutual authentication) and the access control ``acl``."""
        zenoh = import_zenoh()
        transport: dict[str, Any] = {"shared_memory": {"enabled": False}}
        data: dict[str, Any] = {
            "mode": "peer",
            "listen": {"endpoints": list(self.listen), "exit_on_failure": self.listen_must_succeed},
            "connect": {"endpoints": list(self.connect)},
            "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": True}},
            "transport": transport,
        }
        if self.tls is not None:
            plain = [e for e in (*self.listen, *self.connect) if not e.startswith("tls/")]
            if plain:
                raise CommunicationError(f"{', '.join(plain)}: not a TLS endpoint; an authenticated run uses "
                                         "tls/HOST:PORT endpoints only (plain ones need --insecure)")
            transport["link"] = {"protocols": ["tls"], "tls": self.tls}
            if self.acl is not None:
                data["access_control"] = self.acl
        return zenoh.Config.from_json5(json.dumps(data))


@dataclass(frozen=True)
class Item:
    """One thing in an inbox: a sample (``tag`` names the subscription) or a liveliness change
    (``tag`` 'token', ``alive`` True/False)."""

    tag: str
    key: str
    payload: bytes = b""
    alive: bool | None = None
    sender: str | None = None
    """The authenticated role that sent it (None in an insecure run)."""


@dataclass
class Bus:
    """One process's Zenoh session and inbox."""

    config: BusConfig
    inbox: queue.Queue[Item] = field(default_factory=queue.Queue)
    auth: Sealer | None = None
    """Signs every payload sent and checks every payload received (None: an insecure run)."""

    def __post_init__(self) -> None:
        zenoh = import_zenoh()
        self._zenoh = zenoh
        try:
            self.session = zenoh.open(self.config.zenoh_config())
        except Exception as exc:  # zenoh.ZError: e.g. the listening port is taken
            raise CommunicationError(f"could not open a Zenoh session ({self.config}): {exc}") from None
        self._publishers: dict[str, Any] = {}
        self._keep: list[Any] = []
        self._lock = threading.Lock()
        self._closed = False

    # ---------------------------------------------------------------------------------- sending
    def put(self, key: str, message: BaseMessage | bytes) -> None:
        """Publish a message (a :mod:`vsform.runtime.messages` model, or raw bytes) on ``key``."""
        payload = message if isinstance(message, bytes) else message.encode()
        with self._lock:
            if self._closed:
                return
            if self.auth is not None:  # under the lock: the sequence numbers go out in order
                payload = self.auth.seal(key, payload)
            pub = self._publishers.get(key)
            if pub is None:
                pub = self.session.declare_publisher(
                    key, congestion_control=self._zenoh.CongestionControl.BLOCK,
                    reliability=self._zenoh.Reliability.RELIABLE,
                )
                self._publishers[key] = pub
            pub.put(payload)

    # ---------------------------------------------------------------------------------- receiving
    def subscribe(self, key: str, tag: str, remote_only: bool = False) -> None:
        """Deliver every sample on ``key`` (wildcards allowed) to the inbox as ``Item(tag, key, payload)``;
        ``remote_only``: not the samples this session publishes itself."""
        inbox, auth = self.inbox, self.auth

        def cb(sample: Any) -> None:
            key = str(sample.key_expr)
            if auth is None:
                inbox.put(Item(tag, key, sample.payload.to_bytes()))
                return
            opened = auth.open(key, sample.payload.to_bytes())  # None: dropped (and counted by auth)
            if opened is not None:
                inbox.put(Item(tag, key, opened[1], sender=opened[0]))

        if remote_only:
            self._keep.append(self.session.declare_subscriber(key, cb, allowed_origin=self._zenoh.Locality.REMOTE))
        else:
            self._keep.append(self.session.declare_subscriber(key, cb))

    def watch(self, key: str) -> None:
        """Deliver liveliness changes under ``key`` (with history: tokens already present) to the inbox."""
        inbox = self.inbox
        put_kind = self._zenoh.SampleKind.PUT

        def cb(sample: Any) -> None:
            inbox.put(Item("token", str(sample.key_expr), alive=sample.kind == put_kind))

        self._keep.append(self.session.liveliness().declare_subscriber(key, cb, history=True))

    def token(self, key: str) -> Any:
        """Declare a liveliness token (withdrawn when this process's session ends, however it ends)."""
        tok = self.session.liveliness().declare_token(key)
        self._keep.append(tok)
        return tok

    def pump(self, until: Callable[[], bool], deadline: float | None, stopped: Callable[[], bool],
             dispatch: Callable[[Item], None]) -> bool:
        """Hand inbox items to ``dispatch`` until ``until()`` holds (True), or ``stopped()`` holds or the
        wall-clock ``deadline`` (time.monotonic) passes (False); ``stopped`` is polled at least every 0.5 s."""
        while not until():
            if stopped():
                return False
            wait = None if deadline is None else deadline - time.monotonic()
            if wait is not None and wait <= 0:
                return False
            item = self.get(0.5 if wait is None else min(wait, 0.5))
            if item is not None:
                dispatch(item)
        return True

    def peers(self) -> int:
        """How many Zenoh peers this session has a link with now (authenticated ones only, with TLS)."""
        return len(list(self.session.info.peers_zid()))

    def wait_for_peer(self, timeout: float) -> bool:
        """Wait until this session has a link with at least one peer (True), or ``timeout`` seconds (False)."""
        deadline = time.monotonic() + timeout
        while self.peers() == 0:
            if time.monotonic() >= deadline:
                return False
            time.sleep(0.05)
        return True

    def get(self, timeout: float | None) -> Item | None:
        """The next inbox item, or None after ``timeout`` seconds (None: wait for ever)."""
        try:
            return self.inbox.get(timeout=timeout) if timeout is None or timeout > 0 else self.inbox.get_nowait()
        except queue.Empty:
            return None

    def close(self) -> None:
        """Undeclare everything and close the session (idempotent)."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
        for obj in [*self._publishers.values(), *reversed(self._keep)]:
            with contextlib.suppress(Exception):  # already gone with a dead peer: nothing to undo
                obj.undeclare()
        with contextlib.suppress(Exception):
            self.session.close()
