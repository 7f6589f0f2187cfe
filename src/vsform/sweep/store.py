"""A sweep's output directory as a store that a restart resumes from: ``sweep.json`` (the sweep as
resolved and its fingerprint) and ``runs/<id>.json`` (one record per finished run, written atomically).

Every file checks itself, so that damage (a truncated or bit-flipped file) is told apart from a different
sweep:

- ``sweep.json`` holds ``fingerprint``, the hash of its own ``sweep`` and ``base``: a file that does not
  parse, lacks a key or whose content no longer hashes to its fingerprint is *damaged*; an intact one
  with another fingerprint is *a different sweep* (refused without ``--force``, as before).
- each run file holds its run's spec (``run_id``, ``overrides``, ``seed``, ``run``, ``case``, ``values``,
  ``repeat``), ``sweep_fingerprint`` (the sweep it was run for) and ``checksum`` (the hash of the rest of
  the record). It is *intact* when it parses, its checksum holds, its ``run_id`` is its file name and the
  hash of its own overrides (:func:`vsform.sweep.planning.plan` names runs so), and its spec is that of the
  run of the plan with that id. Records written before the last two keys existed are checked on the rest.

A damaged ``sweep.json`` (or a lost one beside intact run files) is rebuilt: the sweep is written again and
the intact run files of this plan are kept -- those whose ``sweep_fingerprint`` is this sweep's, and the
older records without one on their spec alone -- and the rest run again; :func:`prepare` says what it did
(:class:`Repair`), ``--force`` is not needed. Damaged run files are run again, and said so.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from vsform.errors import ScenarioError
from vsform.io import atomic_path
from vsform.sweep.planning import RunSpec
from vsform.sweep.spec import EngineSpec, Sweep

STAMP = "sweep.json"
SPEC_KEYS = ("run", "run_id", "case", "values", "repeat", "seed", "overrides")
"""The keys of a run record that are its run's spec (:class:`~vsform.sweep.planning.RunSpec`)."""
RECORD_KEYS = frozenset((*SPEC_KEYS, "status", "error", "metrics", "info", "wall_s", "engine"))
"""Every key a run record may have besides ``sweep_fingerprint`` and ``checksum`` (older ones lack some)."""


def _dump(sweep: Sweep) -> dict[str, Any]:
    """The sweep as plain data; without ``engine`` when it is the default (the fingerprints of sweeps
    written before the key existed stay what they were)."""
    return sweep.model_dump(mode="json", exclude={"engine"} if sweep.engine == EngineSpec() else None)


def _hash_of(sweep_data: Any, base: Any) -> str:
    blob = json.dumps({"sweep": sweep_data, "base": base}, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()


def fingerprint(sweep: Sweep, base: dict[str, Any]) -> str:
    """A hash of the sweep and its base scenario's data."""
    return _hash_of(_dump(sweep), base)


def record_checksum(rec: dict[str, Any]) -> str:
    """The hash of a run record without its ``checksum`` (JSON, sorted keys: what reading it back gives)."""
    body = {k: v for k, v in rec.items() if k != "checksum"}
    return hashlib.sha256(json.dumps(body, sort_keys=True).encode()).hexdigest()


def _spec_data(spec: RunSpec) -> dict[str, Any]:
    """A plan's spec as a record holds it, read back from JSON."""
    return json.loads(json.dumps({"run": spec.index, "run_id": spec.run_id, "case": spec.case,
                                  "values": [list(v) for v in spec.values], "repeat": spec.repeat,
                                  "seed": spec.seed, "overrides": list(spec.overrides)}))


def _run_id_of(overrides: Any) -> str:
    return hashlib.sha256(json.dumps({"overrides": overrides}, sort_keys=True).encode()).hexdigest()[:16]


@dataclass
class Scan:
    """The run files found in a store, against a plan: ``done`` (intact, this plan's, by run id), ``damaged``
    (files that do not check: run again), ``foreign`` (intact records of another sweep or not in this plan:
    left as they are, not used)."""

    done: dict[str, dict[str, Any]] = field(default_factory=dict)
    damaged: list[Path] = field(default_factory=list)
    foreign: list[Path] = field(default_factory=list)
    unstamped: int = 0  # records in done written before records carried their sweep's fingerprint
    replaced: int = 0  # foreign records whose run id is a run of this plan (that run runs again, over it)

    def problems(self) -> list[str]:
        """The damaged and foreign run files, in words (empty when there are none)."""
        out = []
        if self.damaged:
            names = ", ".join(p.name for p in self.damaged[:3]) + (", ..." if len(self.damaged) > 3 else "")
            out.append(f"{len(self.damaged)} damaged run file(s) (truncated or altered: {names}): their runs run again")
        if self.foreign:
            out.append(f"{len(self.foreign)} run file(s) of another sweep not used"
                       + (f" ({self.replaced} of them for runs of this plan: run again, over them)" if self.replaced
                          else " (left as they are)"))
        return out


def _check_record(path: Path, specs: dict[str, dict[str, Any]]) -> tuple[str, dict[str, Any] | None]:
    """('ok' | 'damaged' | 'foreign', the record) of one run file."""
    try:
        rec = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):  # unreadable, not UTF-8, not JSON (truncated, flipped)
        return "damaged", None
    if not isinstance(rec, dict) or not all(k in rec for k in (*SPEC_KEYS, "status", "metrics")):
        return "damaged", None
    if not set(rec) <= RECORD_KEYS | {"sweep_fingerprint", "checksum"}:
        return "damaged", None  # a key that no version writes (a flipped name)
    stamped = "checksum" in rec or "sweep_fingerprint" in rec  # written since records check themselves: both
    if stamped and rec.get("checksum") != record_checksum(rec):
        return "damaged", None
    if rec["run_id"] != path.stem or rec["run_id"] != _run_id_of(rec["overrides"]):
        return "damaged", None
    want = specs.get(rec["run_id"])
    if want is None or any(rec[k] != want[k] for k in SPEC_KEYS):
        return "foreign", rec  # intact, but not a run of this plan
    return "ok", rec


def scan_records(directory: Path, specs: Sequence[RunSpec], fp: str | None = None) -> Scan:
    """Check every run file of the store against the plan (see the module's docstring). ``fp``: this
    sweep's fingerprint; a record stamped with another is foreign (None: not checked)."""
    out = Scan()
    runs = directory / "runs"
    if not runs.is_dir():
        return out
    want = {s.run_id: _spec_data(s) for s in specs}
    for p in sorted(runs.glob("*.json")):
        state, rec = _check_record(p, want)
        if state == "ok" and rec is not None and fp is not None and rec.get("sweep_fingerprint", fp) != fp:
            state = "foreign"
        if state == "ok" and rec is not None:
            out.done[p.stem] = rec
            out.unstamped += "sweep_fingerprint" not in rec
        elif state == "damaged":
            out.damaged.append(p)
        else:
            out.foreign.append(p)
            out.replaced += p.stem in want
    return out


def read_records(directory: Path, specs: Sequence[RunSpec], fp: str | None = None) -> dict[str, dict[str, Any]]:
    """The intact run files of this plan already written, by run id (:func:`scan_records`); damaged ones
    are left out (their runs run again)."""
    return scan_records(directory, specs, fp).done


def write_record(directory: Path, rec: dict[str, Any], fp: str | None = None) -> None:
    """Write one run's record to ``runs/<run_id>.json``, atomically, stamped with the sweep's fingerprint
    ``fp`` (when given) and its own checksum."""
    body = {k: v for k, v in rec.items() if k != "checksum"}
    if fp is not None:
        body["sweep_fingerprint"] = fp
    body["checksum"] = record_checksum(body)
    with atomic_path(directory / "runs" / f"{rec['run_id']}.json") as tmp:
        tmp.write_text(json.dumps(body, indent=1, sort_keys=True), encoding="utf-8")


@dataclass(frozen=True)
class Repair:
    """What :func:`prepare` found wrong with the store and did about it: ``reason`` (why ``sweep.json`` was
    rebuilt: it did not parse, lacked a key, no longer matched its fingerprint, or was missing)."""

    reason: str
    path: Path

    def message(self, scan: Scan, total: int) -> str:
        """The note for the user, once the run files are scanned (``total``: the runs of the plan)."""
        kept = len(scan.done)
        text = (f"{self.path}: {self.reason}; rebuilt it from the run files: {kept} of {total} runs intact "
                f"(kept), {total - kept} to run")
        if scan.unstamped:
            text += (f" ({scan.unstamped} kept on their own overrides and seed alone: written before run files "
                     "recorded their sweep)")
        return "; ".join([text, *scan.problems()])


def _stamp_state(stamp: Path, fp: str) -> str | None:
    """None if ``sweep.json`` is this sweep's; 'different' if it is another (intact) sweep's; else the
    reason it is damaged."""
    try:
        data = json.loads(stamp.read_text(encoding="utf-8"))
    except UnicodeDecodeError:
        return "damaged (not UTF-8 text)"
    except ValueError as exc:
        return f"damaged (not JSON: {exc})"
    if not isinstance(data, dict) or not all(k in data for k in ("fingerprint", "sweep", "base")):
        return "damaged (a key is missing)"
    if _hash_of(data["sweep"], data["base"]) != data["fingerprint"]:
        return "damaged (its content does not match its fingerprint)"
    return None if data["fingerprint"] == fp else "different"


def prepare(directory: Path, sweep: Sweep, base: dict[str, Any], force: bool) -> Repair | None:
    """Make ``directory`` this sweep's store: create it, or check that it holds this sweep's runs, and
    write ``sweep.json``. Returns a :class:`Repair` when ``sweep.json`` was damaged (or lost beside run
    files) and is rebuilt; the caller then keeps the intact run files of its plan (:func:`scan_records`).

    Raises
    ------
    ScenarioError
        If it holds the runs of a different sweep (an intact ``sweep.json`` with another fingerprint), or is
        not a sweep's output, and not ``force`` (with ``force``, a different sweep's run files are removed).
    """
    directory.mkdir(parents=True, exist_ok=True)
    stamp = directory / STAMP
    fp = fingerprint(sweep, base)
    repair = None
    runs = directory / "runs"
    if stamp.exists():
        state = _stamp_state(stamp, fp)
        if state == "different":
            if not force:
                raise ScenarioError(f"{directory}: holds the runs of a different sweep (the sweep file or its base "
                                    "scenario changed); use another --out, or --force to discard them")
            for p in runs.glob("*.json") if runs.is_dir() else []:
                p.unlink()
        elif state is not None:
            repair = Repair(f"{STAMP} is {state}", stamp)
    elif runs.is_dir() and any(runs.glob("*.json")):
        repair = Repair(f"{STAMP} is missing beside {sum(1 for _ in runs.glob('*.json'))} run file(s)", stamp)
    elif any(directory.iterdir()) and not force:
        raise ScenarioError(f"{directory}: exists and is not a sweep's output; use another --out or --force")
    with atomic_path(stamp) as tmp:
        tmp.write_text(json.dumps({"fingerprint": fp, "sweep": _dump(sweep), "base": base},
                                  indent=1, sort_keys=True, default=str), encoding="utf-8")
    return repair
