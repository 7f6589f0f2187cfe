"""Who may join a run, who may say what, and that nothing said is replayed (docs/security.md).

Each launch makes its own credentials (:func:`issue`): a certificate authority that exists only in the
launcher's memory (its private key is never written), and for every process of the run -- the world,
the recorder, the launcher, ``agent-<i>`` for each robot i -- a TLS key and a certificate whose common
name is that role, and an Ed25519 signing key. Each process gets its private part in a file of its own
(``credentials/<role>.json``, mode 0600, in the run's directory, removed when the run ends); the CA
certificate and the public signing keys are public (``launch.json``, :class:`SecurityConfig`).

Three layers, all on by default (``--insecure`` turns all three off, by name, with a warning):

1. **The links.** Zenoh TLS with mutual authentication (``tls/`` endpoints, ``enable_mtls``): a peer
   without a certificate of this run's CA gets no link, so an outsider cannot publish, subscribe or
   declare anything. Host names are not checked (``verify_name_on_connect`` off: a remote agent's
   address is not known when the certificates are made); the CA is.
2. **Zenoh's access control** (:func:`zenoh_acl`), on every process's links: a peer is known by its
   certificate's common name, and may publish only on the keys of its role
   (:func:`vsform.runtime.messages.may_publish`) and declare only its own liveliness tokens (Zenoh
   drops the rest at the receiving end, uncounted).
3. **The messages** (:class:`Auth`): every payload is sealed in an envelope ``MAGIC | epoch | counter
   | run | sender | body | signature``, the Ed25519 signature over the key expression and everything
   before it. A receiver drops -- and counts, by reason -- a payload that is not an envelope
   (``unsigned``), from a sender it has no key for (``unknown_sender``), whose signature fails
   (``bad_signature``: tampered, or signed by another run's key), of another run (``other_run``),
   whose sender may not publish on that key (``unauthorised``), or whose (epoch, counter) is not above
   the last one accepted from that sender on that key (``replayed``: a replay, or a reordering). The
   body (JSON with the run id and the instant numbers) is then validated as before
   (:func:`vsform.runtime.messages.decode`). A signature, not a shared or per-sender MAC: every
   receiver can check a sender, and none can sign for it -- a compromised agent j cannot impersonate
   agent i, the world, or the launcher.

``cryptography`` is part of the extra ``[runtime]``; this module imports without it (and then refuses
to make or read credentials).
"""

from __future__ import annotations

import base64
import contextlib
import datetime
import importlib.util
import json
import os
import shutil
import stat
import struct
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from vsform.errors import CommunicationError, ScenarioError
from vsform.runtime import messages as m
from vsform.runtime.bus import Bus, BusConfig
from vsform.runtime.config import RuntimeConfig, SecurityConfig

if importlib.util.find_spec("cryptography") is not None:  # the optional extra [runtime]
    from cryptography import x509
    from cryptography.exceptions import InvalidSignature
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey, Ed25519PublicKey
    from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

    HAVE_CRYPTOGRAPHY = True
else:  # pragma: no cover - depends on the installation
    HAVE_CRYPTOGRAPHY = False

MAGIC = b"VSA1"
"""The first bytes of a sealed message (version 1 of the envelope)."""
SIGNATURE = 64
_HEAD = struct.Struct(">QQ")
REJECTIONS = ("unsigned", "unknown_sender", "bad_signature", "other_run", "unauthorised", "replayed")
"""The reasons a sealed message is dropped, in the order they are checked."""
MAX_NOTES = 3
"""Dropped messages whose reason is kept, per reason."""
CREDENTIALS_DIR = "credentials"
CREDENTIALS_FORMAT = 1


def _need_cryptography() -> None:
    if not HAVE_CRYPTOGRAPHY:  # pragma: no cover - depends on the installation
        raise CommunicationError("an authenticated run needs the cryptography package: pip install "
                                 "'vsform[runtime]' (or launch with --insecure)")


# ---------------------------------------------------------------------------------------- credentials
@dataclass(frozen=True, repr=False)
class Credentials:
    """One process's private credentials: its role, its run, its Ed25519 signing key (raw, 32 bytes),
    its TLS key and certificate (PEM). ``repr`` shows no key."""

    run: str
    role: str
    signing_key: bytes
    tls_key: str
    tls_cert: str

    def __repr__(self) -> str:
        return f"Credentials(run={self.run!r}, role={self.role!r})"

    def to_json(self) -> str:
        return json.dumps({"vsform_credentials": CREDENTIALS_FORMAT, "run": self.run, "role": self.role,
                           "signing_key": self.signing_key.hex(), "tls_key": self.tls_key,
                           "tls_cert": self.tls_cert}, indent=1) + "\n"


def issue(run: str, roles: list[str], valid_s: float) -> tuple[SecurityConfig, dict[str, Credentials]]:
    """A run's credentials: a fresh CA (its private key is dropped on return), and for each role a TLS
    certificate (common name = the role; ECDSA P-256, valid ``valid_s`` seconds plus a day either side
    for clock skew) and an Ed25519 signing key. Returns the public half and the private parts by role."""
    _need_cryptography()
    now = datetime.datetime.now(datetime.UTC)
    before, after = now - datetime.timedelta(days=1), now + datetime.timedelta(days=1, seconds=valid_s)
    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca_name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, f"vsform run {run} CA")])
    ca = (x509.CertificateBuilder().subject_name(ca_name).issuer_name(ca_name).public_key(ca_key.public_key())
          .serial_number(x509.random_serial_number()).not_valid_before(before).not_valid_after(after)
          .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
          .add_extension(x509.KeyUsage(digital_signature=True, key_cert_sign=True, crl_sign=True,
                                       content_commitment=False, key_encipherment=False, data_encipherment=False,
                                       key_agreement=False, encipher_only=False, decipher_only=False), critical=True)
          .sign(ca_key, hashes.SHA256()))
    private: dict[str, Credentials] = {}
    keys: dict[str, str] = {}
    for role in roles:
        if not m.ROLE.match(role):
            raise ValueError(f"not a role: {role!r}")
        tls_key = ec.generate_private_key(ec.SECP256R1())
        cert = (x509.CertificateBuilder()
                .subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, role)]))
                .issuer_name(ca_name).public_key(tls_key.public_key()).serial_number(x509.random_serial_number())
                .not_valid_before(before).not_valid_after(after)
                .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
                .add_extension(x509.SubjectAlternativeName([x509.DNSName(role)]), critical=False)
                .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH,
                                                      ExtendedKeyUsageOID.CLIENT_AUTH]), critical=False)
                .sign(ca_key, hashes.SHA256()))
        sign = Ed25519PrivateKey.generate()
        private[role] = Credentials(
            run=run, role=role,
            signing_key=sign.private_bytes(serialization.Encoding.Raw, serialization.PrivateFormat.Raw,
                                           serialization.NoEncryption()),
            tls_key=tls_key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                                          serialization.NoEncryption()).decode(),
            tls_cert=cert.public_bytes(serialization.Encoding.PEM).decode())
        keys[role] = sign.public_key().public_bytes(serialization.Encoding.Raw, serialization.PublicFormat.Raw).hex()
    public = SecurityConfig(mode="tls", ca=ca.public_bytes(serialization.Encoding.PEM).decode(), keys=keys)
    return public, private


def credentials_path(out: Path, role: str) -> Path:
    """Where the launcher puts a role's credentials: ``<out>/credentials/<role>.json``."""
    return Path(out) / CREDENTIALS_DIR / f"{role}.json"


def write_credentials(out: Path, private: dict[str, Credentials]) -> dict[str, Path]:
    """Write each role's credentials into ``<out>/credentials/`` (the folder 0700, each file 0600, created
    so: never readable by another user, not even for a moment)."""
    folder = Path(out) / CREDENTIALS_DIR
    folder.mkdir(mode=0o700, parents=True, exist_ok=True)
    os.chmod(folder, 0o700)
    paths = {}
    for role, cred in private.items():
        path = credentials_path(out, role)
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(cred.to_json())
        paths[role] = path
    return paths


def remove_credentials(out: Path) -> None:
    """Remove a run's credentials folder (at the end of the run: nothing in it is of use any more)."""
    with contextlib.suppress(FileNotFoundError):
        shutil.rmtree(Path(out) / CREDENTIALS_DIR)


def read_credentials(path: str | Path, role: str, run: str) -> Credentials:
    """Read a process's credentials file.

    Raises
    ------
    ScenarioError
        If it is missing, readable by others than its owner (``chmod 600`` it), not a credentials file,
        or made for another role or run.
    """
    p = Path(path)
    try:
        mode = p.stat().st_mode
    except FileNotFoundError:
        raise ScenarioError(f"{p}: no such credentials file (the launcher writes credentials/{role}.json in "
                            "the run's directory; copy it here for a remote agent)") from None
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise ScenarioError(f"{p}: the credentials file is readable by others (mode {stat.S_IMODE(mode):o}); "
                            f"chmod 600 {p}")
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
        if data.get("vsform_credentials") != CREDENTIALS_FORMAT:
            raise ValueError("not a vsform credentials file")
        cred = Credentials(run=str(data["run"]), role=str(data["role"]), signing_key=bytes.fromhex(data["signing_key"]),
                           tls_key=str(data["tls_key"]), tls_cert=str(data["tls_cert"]))
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
        raise ScenarioError(f"{p}: not a vsform credentials file ({exc})") from None
    if cred.role != role:
        raise ScenarioError(f"{p}: these are the credentials of {cred.role}; this process is {role}")
    if cred.run != run:
        raise ScenarioError(f"{p}: these are the credentials of run {cred.run!r}; this is run {run!r}")
    return cred


# ------------------------------------------------------------------------------------------ zenoh
def _b64(text: str) -> str:
    return base64.b64encode(text.encode()).decode()


def zenoh_tls(ca: str, cred: Credentials) -> dict[str, Any]:
    """Zenoh's ``transport.link.tls`` section for one process: mutual authentication against the run's
    CA, the process's certificate both when it listens and when it connects (inline, base64)."""
    return {
        "root_ca_certificate_base64": _b64(ca),
        "listen_private_key_base64": _b64(cred.tls_key), "listen_certificate_base64": _b64(cred.tls_cert),
        "connect_private_key_base64": _b64(cred.tls_key), "connect_certificate_base64": _b64(cred.tls_cert),
        "enable_mtls": True, "verify_name_on_connect": False,
    }


def robots_of(security: SecurityConfig) -> list[int]:
    """The robots (1-based) whose agents have keys in a run."""
    return sorted(int(r[6:]) for r in security.keys if r.startswith("agent-"))


def zenoh_acl(run: str, robots: list[int]) -> dict[str, Any]:
    """Zenoh's ``access_control`` section of a run: deny by default; every member (a certificate of the
    run's CA, known by its common name) may declare subscribers and liveliness subscribers on the run's
    keys and send anything out; what a member may *publish* into a process -- puts and liveliness tokens
    -- is what its role may (:func:`vsform.runtime.messages.may_publish`)."""
    p = f"{m.PREFIX}/{run}"
    roles = [m.WORLD, m.RECORDER, m.LAUNCHER, *(m.agent_role(r) for r in robots)]
    rules: list[dict[str, Any]] = [
        {"id": "listen", "messages": ["declare_subscriber", "declare_liveliness_subscriber", "liveliness_query"],
         "flows": ["ingress", "egress"], "permission": "allow", "key_exprs": [f"{p}/**"]},
        {"id": "send", "messages": ["put", "liveliness_token"], "flows": ["egress"], "permission": "allow",
         "key_exprs": [f"{p}/**"]},
    ]
    subjects: list[dict[str, Any]] = [{"id": "members", "cert_common_names": roles}]
    policies: list[dict[str, Any]] = [{"rules": ["listen", "send"], "subjects": ["members"]}]

    def grant(role: str, puts: list[str], tokens: list[str]) -> None:
        rid = []
        if puts:
            rules.append({"id": f"put-{role}", "messages": ["put"], "flows": ["ingress"], "permission": "allow",
                          "key_exprs": puts})
            rid.append(f"put-{role}")
        rules.append({"id": f"token-{role}", "messages": ["liveliness_token"], "flows": ["ingress"],
                      "permission": "allow", "key_exprs": tokens})
        rid.append(f"token-{role}")
        subjects.append({"id": role, "cert_common_names": [role]})
        policies.append({"rules": rid, "subjects": [role]})

    grant(m.WORLD, [f"{p}/robot/*/pose", f"{p}/world/truth", f"{p}/world/event", f"{p}/world/done"],
          [m.alive_key(run, "world")])
    grant(m.RECORDER, [], [m.alive_key(run, "recorder"), f"{p}/ready/recorder/*"])
    grant(m.LAUNCHER, [m.stop_key(run)], [m.alive_key(run, "launcher")])
    for r in robots:
        grant(m.agent_role(r), [m.robot_key(run, r, "cmd"), m.robot_key(run, r, "report"), f"{p}/robot/*/state/{r}",
                                f"{p}/robot/*/ack/{r}", m.world_key(run, "event")],
              [m.alive_key(run, "robot", r), f"{p}/ready/robot/{r}/*"])
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects,
            "policies": policies}


# --------------------------------------------------------------------------------------- messages
class Auth:
    """Seals what one process sends and opens what it receives (the module docstring's third layer).

    Parameters
    ----------
    run : the run id
    role : this process's role, or None for one that only listens (it cannot seal)
    signing_key : its Ed25519 private key (raw, 32 bytes), or None
    public_keys : role -> Ed25519 public key (raw, 32 bytes) of every process it may hear

    ``counts`` (the number of messages dropped, by reason of :data:`REJECTIONS`, and ``accepted``) and
    ``notes`` (reason -> the first few of those messages, with their key) say what it has dropped;
    :meth:`summary` both.
    Thread-safe: Zenoh calls :meth:`open` from its own threads.
    """

    def __init__(self, run: str, role: str | None, signing_key: bytes | None, public_keys: dict[str, bytes]) -> None:
        _need_cryptography()
        self.run, self.role = run, role
        self._signer = Ed25519PrivateKey.from_private_bytes(signing_key) if signing_key is not None else None
        self._keys = {r: Ed25519PublicKey.from_public_bytes(k) for r, k in public_keys.items()}
        self._head = b""
        if role is not None:
            r, s = run.encode(), role.encode()
            self._head = bytes([len(r)]) + r + bytes([len(s)]) + s
        self.epoch = time.time_ns()  # a restarted process starts above every sequence number it sent before
        self.counter = 0
        self._last: dict[tuple[str, str], tuple[int, int]] = {}
        self._lock = threading.Lock()
        self.counts: dict[str, int] = {k: 0 for k in ("accepted", *REJECTIONS)}
        self.notes: dict[str, list[str]] = {}

    @classmethod
    def of(cls, security: SecurityConfig, run: str, cred: Credentials | None) -> Auth:
        """The Auth of a process of a run: its credentials (None: it only listens) and the run's public keys."""
        return cls(run, cred.role if cred is not None else None, cred.signing_key if cred is not None else None,
                   {r: bytes.fromhex(k) for r, k in security.keys.items()})

    def seal(self, key: str, body: bytes) -> bytes:
        """The envelope of ``body`` published on ``key``: a fresh sequence number, and the signature."""
        if self._signer is None:
            raise CommunicationError(f"{self.role or 'this process'} has no signing key: it may not publish")
        self.counter += 1  # Bus.put holds its lock: one sequence at a time
        env = MAGIC + _HEAD.pack(self.epoch, self.counter) + self._head + body
        return env + self._signer.sign(key.encode() + b"\0" + env)

    def open(self, key: str, data: bytes) -> tuple[str, bytes] | None:
        """(sender, body) of an envelope received on ``key``, or None when it is dropped (counted)."""
        try:
            if len(data) < len(MAGIC) + _HEAD.size + 2 + SIGNATURE or not data.startswith(MAGIC):
                return self._drop("unsigned", key, "not a signed envelope")
            epoch, counter = _HEAD.unpack_from(data, len(MAGIC))
            at = len(MAGIC) + _HEAD.size
            n_run = data[at]
            run = data[at + 1:at + 1 + n_run].decode()
            at += 1 + n_run
            n_role = data[at]
            sender = data[at + 1:at + 1 + n_role].decode()
            at += 1 + n_role
            if at > len(data) - SIGNATURE:
                return self._drop("unsigned", key, "a truncated envelope")
        except (IndexError, UnicodeDecodeError, struct.error):
            return self._drop("unsigned", key, "not a signed envelope")
        public = self._keys.get(sender)
        if public is None:
            return self._drop("unknown_sender", key, f"from {sender!r}, who has no key in this run")
        try:
            public.verify(data[-SIGNATURE:], key.encode() + b"\0" + data[:-SIGNATURE])
        except InvalidSignature:
            return self._drop("bad_signature", key, f"signed as {sender}, but the signature does not verify")
        if run != self.run:
            return self._drop("other_run", key, f"from {sender} of run {run!r}")
        if not m.may_publish(sender, key, self.run):
            return self._drop("unauthorised", key, f"{sender} may not publish there")
        seq = (epoch, counter)
        with self._lock:
            last = self._last.get((sender, key))
            if last is not None and seq <= last:
                return self._drop("replayed", key, f"from {sender}: sequence {seq} not above {last}", locked=True)
            self._last[(sender, key)] = seq
            self.counts["accepted"] += 1
        return sender, data[at:-SIGNATURE]

    def _drop(self, reason: str, key: str, detail: str, locked: bool = False) -> tuple[str, bytes] | None:
        with contextlib.nullcontext() if locked else self._lock:
            self.counts[reason] += 1
            notes = self.notes.setdefault(reason, [])
            if len(notes) < MAX_NOTES:
                notes.append(f"{key}: {detail}")
        return None

    def rejected(self) -> int:
        """How many messages it has dropped."""
        return sum(self.counts[k] for k in REJECTIONS)

    def summary(self) -> dict[str, Any]:
        """Its counters and first notes (for the run's runtime.json)."""
        with self._lock:
            return {**self.counts, "rejected": sum(self.counts[k] for k in REJECTIONS),
                    "notes": {k: list(v) for k, v in self.notes.items()}}


# ------------------------------------------------------------------------------------- a process's bus
def open_bus(cfg: RuntimeConfig, role: str, credentials: str | Path | None, connect: tuple[str, ...] = (),
             listen: tuple[str, ...] = (), wait: bool = True) -> Bus:
    """The bus of one process of a run: with the run's TLS, access control and message seals (unless the
    run is insecure, when it is plain TCP as before); ``wait``: until a peer of the run has accepted
    this process (at most ``cfg.startup_timeout``).

    Raises
    ------
    ScenarioError
        If an authenticated run's process has no (valid) credentials file of its role and run.
    CommunicationError
        If the session cannot be opened, or no peer of the run accepts it in time.
    """
    bus_cfg = cfg.bus(connect, listen)
    auth = None
    if cfg.secure:
        if credentials is None:
            raise ScenarioError(f"this run is authenticated: {role} needs its credentials file (--credentials "
                                f"FILE; the launcher writes {CREDENTIALS_DIR}/{role}.json in the run's directory)")
        cred = read_credentials(credentials, role, cfg.run)
        bus_cfg = BusConfig(listen=bus_cfg.listen, connect=bus_cfg.connect, tls=zenoh_tls(cfg.security.ca, cred),
                            acl=zenoh_acl(cfg.run, robots_of(cfg.security)) if cfg.security.acl else None)
        auth = Auth.of(cfg.security, cfg.run, cred)
    bus = Bus(bus_cfg, auth=auth)
    if wait and bus_cfg.connect and not bus.wait_for_peer(cfg.startup_timeout):
        bus.close()
        raise CommunicationError(
            f"{role}: no peer of run {cfg.run} accepted this process at {', '.join(bus_cfg.connect)} within "
            f"{cfg.startup_timeout:g} s" + (" (the endpoint, or credentials of another run?)" if cfg.secure else ""))
    return bus


def security_summary(bus: Bus) -> dict[str, Any] | None:
    """A bus's message-check counters (None for an insecure run)."""
    auth = bus.auth
    return auth.summary() if isinstance(auth, Auth) else None
