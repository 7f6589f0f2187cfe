"""Parameter studies: a base scenario, a grid and/or random samples of overrides, repeats, one row per run.

A sweep file (YAML or TOML)::

    name: robustness
    base: ../../scenarios/kinematic-connected.yaml   # a scenario file (relative to this file) or a mapping
    set: {duration: 30, sample_period: 0.01}          # overrides of every run
    cases:                                            # named alternatives, crossed with the grid
      coupled: {}
      tracking_only: {tracking_only: true}
      leader_follower: {leader_follower: {offset: 0.5}}
    grid:                                             # the Cartesian product of these values
      network.delay: [0, 0.05, 0.1]
      network.loss: [0, 0.2]
    samples:                                          # random samples, crossed with the grid
      n: 4
      keys: {network.jitter: {uniform: [0, 0.05]}}
    repeats: 3                                        # each point under 3 derived seeds
    seed: 7
    metrics: {after: 5, recovery_fraction: 0.05}
    engine: {kind: auto, step: 0.005}                 # optional: batch what the fixed-step engine supports

The table's parameter columns are ``case`` and the grid's and samples' keys, its metric columns
:data:`METRICS` (:func:`table_roles`; the sweep report reads them from ``sweep.json``). Grid values and
``choice`` values that YAML 1.1 leaves as text but are numbers (``1.0e5``) are read as numbers
(:func:`coerce_number`). ``metrics.after`` must lie within every run's duration (checked before any run).

Keys are the scenario's key paths, exactly as ``vsform run --set`` takes them
(:func:`vsform.config.overrides.apply_overrides`: ``robots[2].gains.c_x``, ``graph.edges[1].ct_x``...).

Seeds: the seed of repeat r (numbered from 1, as in the table) = ``SeedSequence(seed, spawn_key=(SEED_STREAM,
r - 1))``'s first word (:func:`derived_seed`), the same for every
point of the grid (common random numbers: two points differ by their parameters, not by their draws);
random samples come from ``SeedSequence(seed, spawn_key=(SAMPLE_STREAM,))``.

Output directory::

    sweep.json        the sweep as resolved (its fingerprint guards a restart against a changed sweep)
    runs/<id>.json    one per finished run: its row, its overrides and seed, the run's info, wall time,
                      the sweep's fingerprint and the record's own checksum
    table.csv         one row per finished run, in plan order (floats with round-trip precision); ``run``
                      and ``repeat`` numbered from 1 (the run files keep 0-based plan positions)
    table.parquet     the same table (pyarrow, optional extra ``[sweep]``)

Each run's file is written atomically the moment the run (or the batch it is in) ends, so an
interrupted sweep, restarted with the same command, skips the runs already done and loses nothing; the
table is rebuilt from the run files, so it is the same as an uninterrupted sweep's. SIGINT and SIGTERM
stop a sweep alike: the table of what finished is written and :class:`SweepInterrupted` says how much;
the pool's workers die with the sweep, even when it is SIGKILLed. Every file of the store checks itself:
a damaged ``sweep.json`` is rebuilt from the intact run files (a note says so; ``--force`` is not needed),
damaged run files run again (:mod:`vsform.sweep.store`). Runs go to a local
process pool by default, ``dask=ADDRESS`` to a dask.distributed scheduler, ``dask="local"`` to a
LocalCluster on 127.0.0.1 (optional extra ``[cluster]``); the unit of work sent is a batch.

Engines (the ``engine`` key, :class:`EngineSpec`): which simulator runs each run.

- ``adaptive``: every run by :func:`vsform.sim.run.simulate` (the scenario's own ``integrator``), one
  run per unit of work. Never batched.
- ``ensemble``: every run by the fixed-step engine :mod:`vsform.engine` (RK4 of step ``engine.step``),
  runs of one structure -- the same number of robots, law, graph edges, duration and output step --
  advanced together in batches (:class:`vsform.engine.Ensemble`). Refused (ScenarioError naming the run
  and the key) if a run uses a key the engine does not implement
  (:func:`vsform.engine.ensemble.unsupported_features`: ``sample_period``, ``network``,
  ``leader_follower``...) or a time that is not a multiple of the step.
- ``auto`` (the default): without ``engine.step`` exactly ``adaptive``. With a step, every run whose
  scenario the engine implements goes to the engine, batched with the runs of its structure, and every
  other run to ``simulate``. The choice is made per run from its own scenario only (never from which
  other runs the sweep holds), so a run's row does not depend on the rest of the plan.

The fixed-step results differ from the adaptive ones by the integration error of RK4 at that step
(order 4; see docs/performance.md), which is why a sweep switches to it only when a step is given. With
a step (and kind auto or ensemble), the table has an ``engine`` column (``fixed`` or ``adaptive``) saying
which simulator made each row. A batch's runs equal the same runs done one by one through
:func:`vsform.engine.run` exactly (the members of an ensemble do not interact), and their rows come from
the same :func:`run_metrics`.

The package's modules, by job: :mod:`~vsform.sweep.spec` (the sweep file's schema and
:func:`load_sweep`), :mod:`~vsform.sweep.planning` (the runs, their seeds, routes and batches),
:mod:`~vsform.sweep.execute` (workers, the process pool, Dask, :func:`run_sweep`), :mod:`~vsform.sweep.table`
(the metrics of a run and the table's columns, rows and files) and :mod:`~vsform.sweep.store` (the output
directory a restart resumes from). Every public name is importable from :mod:`vsform.sweep` itself.
"""

from vsform.core.metrics import recovery_time
from vsform.sweep.execute import (
    BatchTask,
    RunTask,
    SweepInterrupted,
    SweepOutcome,
    SweepWarning,
    die_with_parent,
    engine_options,
    ensemble_recorded,
    report_runs,
    run_batch,
    run_one,
    run_sweep,
    stop_signals,
)
from vsform.sweep.planning import (
    BATCH_BYTES,
    SAMPLE_STREAM,
    SEED_STREAM,
    SHIP_BYTES,
    Route,
    RunSpec,
    batches,
    check_metrics,
    derived_seed,
    describe_plan,
    describe_run,
    plan,
    route,
    scenario_of,
)
from vsform.sweep.spec import (
    DEFAULT_BATCH,
    Distribution,
    EngineSpec,
    MetricOptions,
    Samples,
    Sweep,
    coerce_number,
    load_sweep,
)
from vsform.sweep.store import (
    Repair,
    Scan,
    fingerprint,
    prepare,
    read_records,
    record_checksum,
    scan_records,
    write_record,
)
from vsform.sweep.table import (
    METRICS,
    Recorded,
    read_table_roles,
    run_metrics,
    table_columns,
    table_roles,
    table_rows,
    write_tables,
)

__all__ = [
    "BATCH_BYTES",
    "DEFAULT_BATCH",
    "METRICS",
    "SAMPLE_STREAM",
    "SEED_STREAM",
    "SHIP_BYTES",
    "BatchTask",
    "Distribution",
    "EngineSpec",
    "MetricOptions",
    "Recorded",
    "Repair",
    "Route",
    "RunSpec",
    "RunTask",
    "Samples",
    "Scan",
    "Sweep",
    "SweepInterrupted",
    "SweepOutcome",
    "SweepWarning",
    "batches",
    "check_metrics",
    "coerce_number",
    "derived_seed",
    "describe_plan",
    "describe_run",
    "die_with_parent",
    "engine_options",
    "ensemble_recorded",
    "fingerprint",
    "load_sweep",
    "plan",
    "prepare",
    "read_records",
    "read_table_roles",
    "record_checksum",
    "recovery_time",
    "report_runs",
    "route",
    "run_batch",
    "run_metrics",
    "run_one",
    "run_sweep",
    "scan_records",
    "scenario_of",
    "stop_signals",
    "table_columns",
    "table_roles",
    "table_rows",
    "write_record",
    "write_tables",
]
