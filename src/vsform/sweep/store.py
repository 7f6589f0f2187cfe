"""A sweep's output directory as a store that a restart resumes from: ``sweep.json`` (the sweep as
resolved and its fingerprint) and ``runs/<id>.json`` (one record per finished run, written atomically).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from vsform.errors import ScenarioError
from vsform.io import atomic_path
from vsform.sweep.planning import RunSpec
from vsform.sweep.spec import EngineSpec, Sweep


def _dump(sweep: Sweep) -> dict[str, Any]:
    """The sweep as plain data; without ``engine`` when it is the default (the fingerprints of sweeps
    written before the key existed stay what they were)."""
    return sweep.model_dump(mode="json", exclude={"engine"} if sweep.engine == EngineSpec() else None)


def fingerprint(sweep: Sweep, base: dict[str, Any]) -> str:
    """A hash of the sweep and its base scenario's data."""
    blob = json.dumps({"sweep": _dump(sweep), "base": base}, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()


def read_records(directory: Path, specs: Sequence[RunSpec]) -> dict[str, dict[str, Any]]:
    """The run files already written (only those of this plan), by run id; unreadable ones are left out
    (their runs run again)."""
    want = {s.run_id for s in specs}
    out = {}
    runs = directory / "runs"
    if runs.is_dir():
        for p in runs.glob("*.json"):
            if p.stem in want:
                try:
                    out[p.stem] = json.loads(p.read_text(encoding="utf-8"))
                except (OSError, ValueError):
                    continue  # unreadable: run it again
    return out


def write_record(directory: Path, rec: dict[str, Any]) -> None:
    """Write one run's record to ``runs/<run_id>.json``, atomically."""
    with atomic_path(directory / "runs" / f"{rec['run_id']}.json") as tmp:
        tmp.write_text(json.dumps(rec, indent=1, sort_keys=True), encoding="utf-8")


def prepare(directory: Path, sweep: Sweep, base: dict[str, Any], force: bool) -> None:
    """Make ``directory`` this sweep's store: create it, or check that it holds this sweep's runs, and
    write ``sweep.json``.

    Raises
    ------
    ScenarioError
        If it holds the runs of a different sweep, or is not a sweep's output, and not ``force`` (with
        ``force``, a different sweep's run files are removed).
    """
    directory.mkdir(parents=True, exist_ok=True)
    stamp = directory / "sweep.json"
    fp = fingerprint(sweep, base)
    if stamp.exists():
        try:
            old = json.loads(stamp.read_text(encoding="utf-8")).get("fingerprint")
        except (OSError, ValueError):
            old = None
        if old != fp:
            if not force:
                raise ScenarioError(f"{directory}: holds the runs of a different sweep (the sweep file or its base "
                                    "scenario changed); use another --out, or --force to discard them")
            for p in (directory / "runs").glob("*.json") if (directory / "runs").is_dir() else []:
                p.unlink()
    elif any(directory.iterdir()) and not force:
        raise ScenarioError(f"{directory}: exists and is not a sweep's output; use another --out or --force")
    with atomic_path(stamp) as tmp:
        tmp.write_text(json.dumps({"fingerprint": fp, "sweep": _dump(sweep), "base": base},
                                  indent=1, sort_keys=True, default=str), encoding="utf-8")
