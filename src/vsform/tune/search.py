"""The search: optuna's samplers in ask-and-tell, candidates evaluated in batches, a journal on disk.

:func:`run_tuning` asks the sampler for a batch of candidates, evaluates them together
(:class:`~vsform.tune.objective.Evaluator`: one ensemble for all candidates x cases, in this process or
spread over a Dask cluster), tells the sampler their values and appends the batch to ``journal.jsonl``
(one JSON line, flushed and synced) before asking for the next.

* Batch 0 is the first candidate alone: the base scenario's gains clipped into the bounds (the base gains
  themselves, wherever they lie, are evaluated beside it as the *baseline*). Then batches of
  ``search.batch``; with CMA-ES a batch is one generation (population size = batch).
* What the sampler is told: the objective of a candidate that meets the constraints; for one that does
  not, a penalty W + S (1 + v) above every feasible value seen before its batch (W the worst of them or
  of the baseline, S = max(|W|, |baseline|), v its violation), so the sampler learns to avoid it but it
  is never reported as the best; a candidate rejected by the Theorem check or that diverged is told a
  failure. The best is the feasible candidate of least objective (the earliest on a tie).
* Resume: the optimiser's state is not saved; it is *replayed*. On a restart the sampler is made again
  from its seed and asked the recorded batches in order; each candidate it proposes must equal the one
  recorded (else the journal was written by another optimiser and is refused), and it is told the
  recorded value. A kill at any moment loses at most the batch being evaluated (a torn last line is
  dropped), and the resumed run proposes the same candidates and reaches the same trials as a run that
  was never interrupted. A journal of a different tuning (its fingerprint: every key but
  ``search.trials``) is refused unless ``force``. Raising ``search.trials`` continues a finished run.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import time
import warnings
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vsform.cluster import dask_client
from vsform.errors import ScenarioError
from vsform.tune.objective import Evaluator, Outcome, evaluate_chunk
from vsform.tune.spec import Problem
from vsform.version import __version__

JOURNAL = "journal.jsonl"
FORMAT = 1


@dataclass(frozen=True)
class TrialRecord:
    """One evaluated candidate: its number (from 0), its batch, its gains (in the order of
    ``problem.parameters``), its outcome, and the value the sampler was told (None: a failure)."""

    number: int
    batch: int
    values: np.ndarray
    outcome: Outcome
    told: float | None

    def to_dict(self, names: Sequence[str]) -> dict[str, Any]:
        return {"number": self.number, "batch": self.batch,
                "params": {n: float(v) for n, v in zip(names, self.values, strict=True)},
                "outcome": self.outcome.to_dict(), "told": self.told}

    @classmethod
    def from_dict(cls, d: dict[str, Any], names: Sequence[str]) -> TrialRecord:
        return cls(int(d["number"]), int(d["batch"]), np.array([float(d["params"][n]) for n in names]),
                   Outcome.from_dict(d["outcome"]), None if d["told"] is None else float(d["told"]))


@dataclass(frozen=True)
class TuneProgress:
    """Progress after a batch: trials done of the total, the best feasible objective so far (nan: none
    yet), trials per second evaluated in this session, and whether the batch was replayed from the journal."""

    done: int
    total: int
    best: float
    rate: float
    replayed: bool


@dataclass(frozen=True)
class TuningRun:
    """The search's record.

    Attributes
    ----------
    problem : what was tuned
    baseline : the base scenario's own gains
    trials : every trial, in order
    best : the best feasible trial, or None when none was feasible
    wall_s : seconds spent evaluating, summed over every session that wrote the journal
    evaluated : trials evaluated in this session (the others were replayed)
    sampler : the optimiser, e.g. ``optuna 5.1.0 CmaEsSampler``
    """

    problem: Problem
    baseline: Outcome
    trials: tuple[TrialRecord, ...]
    best: TrialRecord | None
    wall_s: float
    evaluated: int
    sampler: str


# ------------------------------------------------------------------------------------------------ journal
class Journal:
    """``journal.jsonl``: a header line, the baseline, then one line per batch (appended, flushed, synced)."""

    def __init__(self, path: Path, header: dict[str, Any], force: bool) -> None:
        self.path = path
        self.baseline: dict[str, Any] | None = None
        self.batches: list[dict[str, Any]] = []
        lines = self._read()
        if lines and lines[0].get("fingerprint") != header["fingerprint"]:
            if not force:
                raise ScenarioError(
                    f"{path.parent}: holds the journal of another tuning (fingerprint {lines[0].get('fingerprint')}; "
                    f"this file's is {header['fingerprint']}); use --force to discard it, or another --out")
            lines = []
        if not lines:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text("", encoding="utf-8")
            self.append(header)
            return
        for rec in lines[1:]:
            if rec.get("kind") == "baseline":
                self.baseline = rec
            elif rec.get("kind") == "batch":
                self.batches.append(rec)

    def _read(self) -> list[dict[str, Any]]:
        if not self.path.exists():
            return []
        raw = self.path.read_bytes()
        out: list[dict[str, Any]] = []
        good = 0
        for line in raw.splitlines(keepends=True):
            if not line.endswith(b"\n"):
                break  # torn by a kill mid-write
            try:
                out.append(json.loads(line))
            except json.JSONDecodeError:
                break
            good += len(line)
        if good != len(raw):  # drop the torn tail, so that appending starts on a fresh line
            with open(self.path, "r+b") as f:
                f.truncate(good)
        return out

    def append(self, record: dict[str, Any]) -> None:
        line = json.dumps(record, allow_nan=False) + "\n"
        with open(self.path, "a", encoding="utf-8") as f:
            f.write(line)
            f.flush()
            os.fsync(f.fileno())


# ------------------------------------------------------------------------------------------------ sampler
def _study(problem: Problem) -> tuple[Any, dict[str, Any], str]:
    """A fresh in-memory optuna study with the tuning's sampler, its distributions and its description."""
    import optuna  # optional extra [tune]: only `vsform tune` needs the optimiser

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    s = problem.tuning.search
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        if s.sampler == "cmaes":
            sampler: Any = optuna.samplers.CmaEsSampler(seed=s.seed, popsize=s.batch, n_startup_trials=1,
                                                        warn_independent_sampling=False)
        elif s.sampler == "tpe":
            sampler = optuna.samplers.TPESampler(seed=s.seed, multivariate=True, constant_liar=True)
        else:
            sampler = optuna.samplers.RandomSampler(seed=s.seed)
        study = optuna.create_study(direction="minimize", sampler=sampler)
    dists = {p.name: optuna.distributions.FloatDistribution(p.low, p.high, log=p.log) for p in problem.parameters}
    return study, dists, f"optuna {optuna.__version__} {type(sampler).__name__}"


def _fail_state() -> Any:
    import optuna  # optional extra [tune]

    return optuna.trial.TrialState.FAIL


# ------------------------------------------------------------------------------------------------ workers
@contextlib.contextmanager
def _dispatch(evaluator: Evaluator, dask: str | None, workers: int | None) -> Iterator[Callable[[np.ndarray],
                                                                                               list[Outcome]]]:
    """A function that evaluates a batch: in this process, or split over the workers of a Dask cluster."""
    if dask is None:
        yield evaluator.evaluate
        return
    with dask_client(dask, workers) as client:
        shared = client.scatter(evaluator, broadcast=True)
        n_workers = max(1, len(client.scheduler_info().get("workers", {})))

        def run(rows: np.ndarray) -> list[Outcome]:
            chunks = [c for c in np.array_split(np.asarray(rows), min(n_workers, len(rows))) if len(c)]
            futures = [client.submit(evaluate_chunk, shared, c, pure=False) for c in chunks]
            return [o for part in client.gather(futures) for o in part]

        yield run


# ------------------------------------------------------------------------------------------------ search
def _penalty(previous: Sequence[TrialRecord], baseline: Outcome, batch: Sequence[Outcome]) -> tuple[float, float]:
    """(W, S) of the penalty told for an infeasible candidate (see the module's notes)."""
    feasible = [r.outcome.objective for r in previous if r.outcome.state == "complete" and r.outcome.feasible]
    ref = baseline.objective if baseline.state == "complete" else math.nan
    pool = feasible + ([ref] if math.isfinite(ref) else [])
    if not pool:
        pool = [o.objective for o in batch if o.state == "complete"]
    w = max(pool) if pool else 0.0
    s = max(abs(w), abs(ref) if math.isfinite(ref) else 0.0, 1e-12)
    return w, s


def told_value(outcome: Outcome, w: float, s: float) -> float | None:
    """What the sampler is told for an outcome (None: a failure)."""
    if outcome.state != "complete":
        return None
    if outcome.feasible:
        return outcome.objective
    return max(outcome.objective, w) + s * (1.0 + outcome.violation)


def best_trial(trials: Sequence[TrialRecord]) -> TrialRecord | None:
    """The feasible trial of least objective (the earliest on a tie), or None."""
    ok = [r for r in trials if r.outcome.state == "complete" and r.outcome.feasible]
    return min(ok, key=lambda r: (r.outcome.objective, r.number)) if ok else None


def run_tuning(
    problem: Problem,
    out: str | Path,
    *,
    trials: int | None = None,
    dask: str | None = None,
    workers: int | None = None,
    force: bool = False,
    progress: Callable[[TuneProgress], None] | None = None,
) -> TuningRun:
    """Search the problem's gains; the journal in ``out`` makes it resumable (see the module's notes).

    Parameters
    ----------
    problem : from :func:`vsform.tune.spec.load_tuning`
    out : the output directory (holds ``journal.jsonl``; a restart into it resumes)
    trials : the number of trials (default ``search.trials``)
    dask : a dask.distributed scheduler address, or ``"local"`` for a LocalCluster on 127.0.0.1
    workers : the LocalCluster's processes (default: the CPU count)
    force : discard the journal of a different tuning found in ``out``
    progress : called after every batch (replayed ones too)

    Raises
    ------
    ScenarioError
        If ``out`` holds another tuning's journal (without ``force``), or the journal was written by an
        optimiser that proposes other candidates (another optuna version).
    """
    out = Path(out)
    total = int(trials if trials is not None else problem.tuning.search.trials)
    names = [p.name for p in problem.parameters]
    study, dists, sampler_name = _study(problem)
    header = {"kind": "header", "format": FORMAT, "fingerprint": problem.fingerprint, "vsform": __version__,
              "sampler": sampler_name, "parameters": names}
    journal = Journal(out / JOURNAL, header, force)
    evaluator = Evaluator(problem)
    fail = _fail_state()
    batch_size = problem.tuning.search.batch
    records: list[TrialRecord] = []
    wall = 0.0
    evaluated = 0
    t_session = time.perf_counter()
    with _dispatch(evaluator, dask, workers) as evaluate:
        if journal.baseline is None:
            t0 = time.perf_counter()
            base = evaluator.baseline()
            journal.append({"kind": "baseline", "outcome": base.to_dict(), "wall_s": time.perf_counter() - t0})
            wall += time.perf_counter() - t0
        else:
            base = Outcome.from_dict(journal.baseline["outcome"])
            wall += float(journal.baseline.get("wall_s", 0.0))
        study.enqueue_trial(dict(zip(names, problem.start().tolist(), strict=True)))
        recorded = list(journal.batches)
        b = 0
        while len(records) < total:
            replay = recorded[b] if b < len(recorded) else None
            if replay is not None:
                size = len(replay["trials"])
            else:
                size = min(1 if b == 0 else batch_size, total - len(records))
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", category=UserWarning)  # optuna: a fixed (enqueued) parameter
                asked = [study.ask(dists) for _ in range(size)]
            rows = np.array([[t.params[n] for n in names] for t in asked])
            if replay is not None:
                batch = [TrialRecord.from_dict(d, names) for d in replay["trials"]]
                for rec, row in zip(batch, rows, strict=True):
                    if not np.array_equal(rec.values, row):
                        asked_now = dict(zip(names, row.tolist(), strict=True))
                        written = dict(zip(names, rec.values.tolist(), strict=True))
                        raise ScenarioError(
                            f"{journal.path}: on resume the optimiser proposed {asked_now} for trial {rec.number}, but "
                            f"the journal records {written}: "
                            f"it was written by another optimiser ({journal_sampler(journal)}; this is "
                            f"{sampler_name}); use --force to start again, or another --out")
                wall += float(replay.get("wall_s", 0.0))
            else:
                t0 = time.perf_counter()
                outcomes = evaluate(rows)
                w, s = _penalty(records, base, outcomes)
                batch = [TrialRecord(asked[k].number, b, rows[k], o, told_value(o, w, s))
                         for k, o in enumerate(outcomes)]
                dt = time.perf_counter() - t0
                wall += dt
                evaluated += len(batch)
                journal.append({"kind": "batch", "index": b, "wall_s": dt,
                                "trials": [r.to_dict(names) for r in batch]})
            for trial, rec in zip(asked, batch, strict=True):
                if rec.told is None:
                    study.tell(trial, state=fail)
                else:
                    study.tell(trial, rec.told)
            records += batch
            b += 1
            if progress is not None:
                best = best_trial(records)
                elapsed = time.perf_counter() - t_session
                progress(TuneProgress(len(records), total, best.outcome.objective if best else math.nan,
                                      evaluated / elapsed if evaluated and elapsed > 0 else 0.0, replay is not None))
    records = records[:total]  # a journal of more trials than asked for: the first `total` of them
    return TuningRun(problem, base, tuple(records), best_trial(records), wall, evaluated, sampler_name)


def journal_sampler(journal: Journal) -> str:
    """The optimiser that wrote a journal (from its header)."""
    lines = journal.path.read_text(encoding="utf-8").splitlines()
    try:
        return str(json.loads(lines[0]).get("sampler", "unknown"))
    except (IndexError, json.JSONDecodeError):
        return "unknown"
