"""The conditions of Theorems 3.1 / 3.2 for a scenario: :func:`check`, behind :func:`vsform.check`."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np

from vsform.build import build_system
from vsform.config.scenario import Scenario
from vsform.core.conditions import DECAY_NAME, CheckReport, Condition, check_system
from vsform.errors import SimulationError
from vsform.timebase import output_grid


def check(scenario: Scenario, n_samples: int | None = None, *, exact_eigenvalues: bool | None = None,
          progress: Callable[[int, int], None] | None = None) -> CheckReport:
    """Check the conditions of Theorem 3.1 (kinematic) or 3.2 (dynamic) for a scenario.

    The time-dependent conditions (v_di nonzero and bounded, omega_d persistently exciting) are
    evaluated on the desired motion over [0, duration] on the output grid (or ``n_samples`` points),
    sampled in blocks (memory O(N + n_t) however many robots). ``exact_eigenvalues`` and ``progress``:
    see :func:`vsform.core.conditions.check_system` (by default the smallest eigenvalues of (18)-(20)
    are exact up to :data:`~vsform.core.conditions.EXACT_EIGENVALUE_MAX_N` robots, certified bounds
    beyond).
    """
    try:
        system = build_system(scenario)
    except SimulationError as exc:  # e.g. a centre that stands still: no heading, no desired motion (13)
        cond = Condition("v_di(t) nonzero and bounded", False,
                         f"{exc} (the other conditions were not evaluated: the desired motion cannot be built)",
                         {"time": exc.time, "robot": exc.robot})
        return CheckReport("3.2" if scenario.law == "dynamic" else "3.1", scenario.law, (cond,))
    notes: list[Condition] = []
    if n_samples is None:
        t = output_grid(scenario.duration, scenario.output_step)
    else:
        t = np.linspace(0.0, scenario.duration, n_samples)
    if scenario.leader_follower is not None:
        notes.append(Condition(
            "law actually run", True,
            "this scenario runs the leader-follower baseline (vsform.sim.baselines), not law (16): the conditions "
            "above are those of the coupled law and do not apply to it", {"leader_follower": True},
            informational=True))
    if scenario.network is not None:
        notes.append(Condition(
            "communication", True,
            "the theorems assume neighbours' errors are exchanged instantly; with delayed or lost messages "
            "(network:) the closed loop is a delay system they do not cover (docs/network.md)",
            {"network": True}, informational=True))
    report = check_system(system, t, notes, exact_eigenvalues=exact_eigenvalues, progress=progress)
    if not system.is_paper:  # the theorems are about (16)/(36) on (10)/(29), nothing else
        what = " and ".join(system.custom_parts())
        eq = "(16) on the unicycle (10)" if scenario.law == "kinematic" else "(36) on the unicycle (29)"
        kept = tuple(c for c in report.conditions if c.name != DECAY_NAME)  # an estimate for (16)/(36)
        why = f"{what}: the theorem is about the paper's law {eq}; the conditions below are for information, none "
        report = replace(report, conditions=kept, not_applicable=why + "is a verdict")
    return report
