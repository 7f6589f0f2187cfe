"""Shared fixtures: small scenarios with parameters that are not 1, so that a missing factor shows."""

from __future__ import annotations

import os

os.environ.setdefault("MPLBACKEND", "Agg")

import numpy as np
import pytest

from vsform.config.load import scenario_from_dict
from vsform.config.scenario import Scenario


def small_yaml(name: str, duration: float, *, perturbed: bool = True, right: str = "right") -> str:
    """The command-line tests' three robots on a path graph, as scenario text (one place for all of them):
    non-unit gains, a turning centre and, when ``perturbed``, a push on the middle robot at t = 2 s."""
    text = f"""\
name: {name}
duration: {duration:g}
output_step: 0.1
reference: {{type: unicycle, v: 1.1, omega: "0.3*sin(0.5*t) + 0.1"}}
defaults:
  gains: {{c_x: 1.7, c_y: 9, c_theta: 1.3}}
robots:
  - {{name: left, pose: [0.2, 0.9, 0.1], place: [0, 1]}}
  - {{name: mid, pose: [0.1, -0.1, 0.0], place: [0, 0]}}
  - {{name: {right}, pose: [-0.2, -1.1, 0.2], place: [0, -1]}}
graph:
  topology: path
  coupling: {{ct_x: 0.6, ct_y: 4, ct_theta: 0.35}}
"""
    return text + ("perturbations:\n  - {time: 2, robot: mid, displacement: [0.3, 0.1]}\n" if perturbed else "")


def triangle_dict(law: str = "kinematic", duration: float = 20.0, coupled: bool = True, **extra) -> dict:
    """Section-4-like triangle with non-unit gains and a turning unicycle virtual centre."""
    robots = [
        {"pose": [2.3, -1.7, 0.6], "place": [-1.5, -0.8], "gains": {"c_x": 1.7, "c_y": 2.3, "c_theta": 0.9}},
        {"pose": [-0.4, 1.1, -0.5], "place": [1.4, -0.9], "gains": {"c_x": 2.1, "c_y": 1.3, "c_theta": 1.3}},
        {"pose": [0.8, 2.9, 1.1], "place": [0.1, 1.7], "gains": {"c_x": 1.2, "c_y": 3.1, "c_theta": 0.7}},
    ]
    if law == "dynamic":
        for r, (a, b, c) in zip(robots, [(4.0, 5.0, 6.0), (3.5, 4.5, 5.5), (5.0, 3.0, 4.0)], strict=True):
            r["gains"].update({"c_vx": a, "c_vv": b, "c_omega": c})
    edges = [
        {"between": [1, 2], "ct_x": 2.5, "ct_y": 1.5, "ct_theta": 0.7},
        {"between": [2, 3], "ct_x": 1.8, "ct_y": 2.2, "ct_theta": 0.4},
    ]
    d = {
        "name": "triangle",
        "duration": duration,
        "output_step": 0.05,
        "law": law,
        "reference": {"type": "unicycle", "v": "1.3 + 0.2*cos(0.5*t)", "omega": "0.35*sin(0.7*t) + 0.1",
                      "start": [0.4, -0.3, 0.25]},
        "robots": robots,
        "graph": {"edges": edges if coupled else []},
        "integrator": {"method": "DOP853", "rtol": 1e-10, "atol": 1e-10},
    }
    d.update(extra)
    return d


def triangle(law: str = "kinematic", duration: float = 20.0, coupled: bool = True, **extra) -> Scenario:
    return scenario_from_dict(triangle_dict(law, duration, coupled, **extra), "test")


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


# The compiled kernels run directly (tests of the engine's threads and stencil rows).
def ensemble_of(base, b: int, seed: int):
    """B members of one structure with seeded gains and initial poses."""
    from dataclasses import replace

    rng = np.random.default_rng(seed)
    z0 = np.repeat(base.initial_state, b, axis=0)
    z0[..., :2] += rng.uniform(-1.0, 1.0, size=z0[..., :2].shape)
    z0[..., 2] += rng.uniform(-0.3, 0.3, size=z0[..., 2].shape)
    return replace(base, form_of=np.zeros(b, dtype=np.int64),
                   coupling=base.coupling * rng.uniform(0.5, 2.0, size=(b, 3, 1)),
                   dynamic_gains=np.repeat(base.dynamic_gains, b, axis=0) * rng.uniform(0.8, 1.2, size=(b, 3, 1)),
                   mass=np.repeat(base.mass, b, axis=0), inertia=np.repeat(base.inertia, b, axis=0),
                   initial_state=z0, systems=None)


def kernel_run(ens, kernel: str, parts: int, hold: bool, n_steps: int = 30, every: int = 4, rows: str = "csr"):
    """Run the compiled one-member kernels directly (``kernel`` 'serial', 'robots' or 'members', on
    ``parts`` parts). States after n_steps, the decimated output, phi, status and its (time, robot);
    ``rows`` 'csr' (every row through the CSR loop) or 'stencil' (:func:`vsform.engine.stencil.row_runs`)."""
    from vsform.engine import kernels, stencil
    from vsform.engine.fixed import initial_phase, place_signals, vc_signals

    h = 0.01
    t = np.arange(2 * n_steps + 1) * (0.5 * h)
    sig = np.ascontiguousarray(vc_signals(ens, t))
    place, varies = place_signals(ens, t)
    B, N, K = ens.initial_state.shape
    z = ens.initial_state.copy()
    phi = initial_phase(ens)
    out = np.full((n_steps // every, B, N, K), np.nan)
    status, info = np.zeros(B, dtype=np.int64), np.zeros((B, 2))
    args = (n_steps, 0, h, every, 1, sig, place, varies, ens.form_of, ens.indptr, ens.indices, ens.coupling,
            ens.dynamic_gains, ens.mass, ens.inertia, ens.law == "dynamic", hold, ens.min_speed,
            z, phi, out, status, info,
            kernels.csr_rows(B, N) if rows == "csr" else stencil.row_runs(ens.indptr, ens.indices, ens.coupling))
    if kernel == "serial":
        kernels.rk4_block(*args)
    else:
        getattr(kernels, f"rk4_block_{kernel}")(parts, *args)
    return z, out, phi, status, info


def same(a: tuple, b: tuple) -> None:
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
