"""Each law written once (issue 11, item 4): the desired motion (12)-(13), the errors (14), their rates
(15)/(33), the kinematic law (16) and the dynamic law (30)-(36) are the functions of
:mod:`vsform.core.arith`; numpy evaluates them on arrays and the engine's kernels are those same
functions compiled by numba.

Checked here: the compiled kernels give *bit for bit* the numbers numpy gives with the same functions
(random signals, places, states, graphs and gains, hypothesis); the compiled closed loop equals the
core's numpy closed loop (:meth:`System.evaluate`) to rounding (they differ by the trigonometry only:
:mod:`vsform.engine.fastmath` against libm); the one named exception, the exact Jacobian of the
adaptive path, is pinned to the numpy closed loop by central differences; and no second copy of the
formulas is left in the engine or in the core's array functions.
"""

from __future__ import annotations

import ast
import inspect
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import triangle_dict
from hypothesis import given, settings
from hypothesis import strategies as st

from vsform.build import build_system
from vsform.config.load import scenario_from_dict
from vsform.core import arith
from vsform.engine import HAVE_NUMBA, fastmath, kernels
from vsform.engine.adaptive import FusedClosedLoop

needs_numba = pytest.mark.skipif(not HAVE_NUMBA, reason="the compiled path needs the extra [fast] (numba)")
SRC = Path(arith.__file__).resolve().parents[1]
STALE = ("the compiled kernels do not compute what vsform.core.arith computes now; after editing "
         "core/arith.py or engine/fastmath.py, delete src/vsform/engine/__pycache__/*.nb[ic] (numba checks a "
         "cached kernel against its own file only)")


# ---------------------------------------------------------------------------------------------------
# The single source, as code: what arith may import, that the engine registers all of it, calls it,
# and holds no second copy.


def test_arith_imports_only_numpy():
    """The pointwise arithmetic depends on nothing (every layer may use it; numba may compile it)."""
    tree = ast.parse(Path(arith.__file__).read_text())
    modules = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            modules |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            modules.add((node.module or "").split(".")[0])
    assert modules <= {"__future__", "typing", "numpy"}, modules


def test_every_arith_function_is_registered_with_the_compiler():
    defined = {f for _, f in inspect.getmembers(arith, inspect.isfunction) if f.__module__ == arith.__name__}
    assert set(arith.FUNCTIONS) == defined
    # jitable hands back the function itself: the kernels hold the core's objects, not wrappers.
    assert all(a is b for a, b in zip(kernels.CORE_ARITHMETIC, arith.FUNCTIONS, strict=True))


def _arith_calls(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    return {n.attr for n in ast.walk(tree)
            if isinstance(n, ast.Attribute) and isinstance(n.value, ast.Name) and n.value.id == "arith"}


@pytest.mark.parametrize("module", ["engine/kernels.py", "engine/numpy_path.py", "engine/member_blocks.py",
                                    "core/law.py", "core/formation.py"])
def test_the_engine_and_the_core_call_the_single_source(module):
    want = {
        "engine/member_blocks.py": {"body_error", "error_rate", "formation_velocities", "dynamic_formation_law"},
        "engine/kernels.py": {"desired_motion", "desired_velocity", "body_error", "error_rate",
                              "formation_velocities", "dynamic_formation_law"},
        "engine/numpy_path.py": {"desired_motion", "desired_velocity", "body_error", "error_rate",
                                 "formation_velocities", "dynamic_formation_law"},
        "core/law.py": {"formation_velocities", "formation_velocity_rates", "formation_forces",
                        "dynamic_formation_law"},
        "core/formation.py": {"desired_motion", "desired_velocity", "rotated_place_rates", "heading_vector",
                              "body_frame"},
    }[module]
    assert want <= _arith_calls(SRC / module)


def _fingerprints(tree: ast.AST) -> list[str]:
    """Shapes of the formulas of (13), (16) and (36), wherever they are written out."""
    found = []
    for n in ast.walk(tree):
        if isinstance(n, ast.BinOp) and isinstance(n.op, ast.Div) and "speed2" in ast.unparse(n.right):
            found.append(f"(13): {ast.unparse(n)}")  # omega_d, domega_d
        if isinstance(n, ast.Call) and ast.unparse(n.func) in ("np.sqrt", "math.sqrt") and n.args \
                and "speed2" in ast.unparse(n.args[0]):
            found.append(f"(13): {ast.unparse(n)}")  # v_d
        if isinstance(n, ast.BinOp) and isinstance(n.op, ast.Sub) and isinstance(n.right, ast.BinOp) \
                and isinstance(n.right.op, ast.Mult) and isinstance(n.left, ast.BinOp) \
                and isinstance(n.left.op, ast.Add) \
                and not any(isinstance(x, ast.BinOp) for x in (n.left.left, n.left.right, n.right.left, n.right.right)):
            found.append(f"(16)/(30): {ast.unparse(n)}")  # v_d + s_x - omega_d * s_y, plain operands
        if isinstance(n, ast.BinOp) and isinstance(n.op, ast.Mult) and isinstance(n.right, ast.BinOp) \
                and isinstance(n.right.op, ast.Sub) and "_bar" in ast.unparse(n.right):
            found.append(f"(36): {ast.unparse(n)}")  # c_vv * (v - v_bar)
    return found


@pytest.mark.parametrize("module", ["engine/kernels.py", "engine/numpy_path.py", "engine/adaptive.py",
                                    "engine/fixed.py", "engine/fastmath.py", "engine/member_blocks.py",
                                    "engine/order.py", "core/law.py", "core/formation.py", "core/extension.py",
                                    "core/tracking.py", "core/closed_loop.py"])
def test_no_second_copy_of_the_law(module):
    assert _fingerprints(ast.parse((SRC / module).read_text())) == []


def test_the_fingerprints_find_the_law_where_it_is_written():
    """The check above would see a copy: it finds each formula in arith itself."""
    found = " ".join(_fingerprints(ast.parse(Path(arith.__file__).read_text())))
    for tag in ("(13)", "(16)/(30)"):
        assert tag in found
    copy = "def f(v_d, w_d, S, v, v_bar, c_vv):\n    return v_d + S[0] - w_d * S[1], c_vv * (v - v_bar)\n"
    assert len(_fingerprints(ast.parse(copy))) == 2


# ---------------------------------------------------------------------------------------------------
# Compiled kernels against numpy, same functions: bit for bit.


def _signals(r: np.random.Generator) -> np.ndarray:
    """A virtual-centre signal row (kernels.SIGNALS) of random, consistent values."""
    sig = np.empty(16)
    sig[0:2] = r.normal(0.0, 20.0, 2)
    sig[2:8] = r.normal(0.0, 3.0, 6)
    sig[8] = r.uniform(-30.0, 30.0)
    sig[9:12] = r.normal(0.0, 0.7, 3)
    sig[12], sig[13] = np.cos(sig[8]), np.sin(sig[8])
    sig[14], sig[15] = arith.body_frame(sig[2], sig[3], sig[12], sig[13])
    return sig


def _csr(r: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A random symmetric pattern with the diagonal, and random entries of C^x, C^y, C^theta on it."""
    adj = np.triu(r.random((n, n)) < 0.4, 1)
    adj = adj | adj.T | np.eye(n, dtype=bool)
    indptr = np.concatenate([[0], np.cumsum(adj.sum(axis=1))]).astype(np.int64)
    indices = np.concatenate([np.flatnonzero(row) for row in adj]).astype(np.int64)
    C = r.uniform(-5.0, 8.0, (3, indices.size))
    return indptr, indices, C


def _eq(got: np.ndarray, want: np.ndarray, what: str) -> None:
    np.testing.assert_array_equal(got, np.broadcast_to(want, got.shape), err_msg=f"{what}: {STALE}")


@needs_numba
@settings(max_examples=40, deadline=None)
@given(n=st.integers(1, 12), seed=st.integers(0, 2**32 - 1), dynamic=st.booleans(), const_place=st.booleans())
def test_compiled_kernels_compute_the_core_arithmetic_bit_for_bit(n, seed, dynamic, const_place):
    r = np.random.default_rng(seed)
    k_state = 5 if dynamic else 3
    sig = _signals(r)
    P = r.normal(0.0, 2.0, (8, n))
    if const_place:
        P[2:] = 0.0
    Z = np.empty((k_state, n))
    Z[0:2] = r.normal(0.0, 20.0, (2, n))
    Z[2] = r.uniform(-40.0, 40.0, n)
    if dynamic:
        Z[3:5] = r.normal(1.0, 1.0, (2, n))
    phi_ref = r.uniform(-20.0, 20.0, n)
    phi, DES, TRIG, E, R = np.empty(n), np.empty((4, n)), np.empty((2, n)), np.empty((3, n)), np.zeros((3, n))
    kernels.errors_stage(sig, P, const_place, Z, dynamic, phi_ref, phi, DES, TRIG, E, R)

    # Desired motion (12)-(13): no trigonometry of the kernel's own in it, so equal bits.
    x_d, y_d, dx, dy, ddx, ddy, dddx, dddy, hx, hy = arith.desired_motion(
        *sig[0:8], *sig[9:16], *P, dynamic)
    v_d, w_d, dv_d, dw_d = arith.desired_velocity(dx, dy, ddx, ddy, dddx, dddy, dynamic)
    _eq(DES[0], v_d, "v_d (13)")
    _eq(DES[1], w_d, "omega_d (13)")
    if dynamic:
        _eq(DES[2], dv_d, "dv_d (13)")
        _eq(DES[3], dw_d, "domega_d (13)")
    # The heading: the engine's atan2 (fastmath, within 2 ulp of libm) on arith's heading vector, its branch.
    a = np.arctan2(hy, hx)
    np.testing.assert_allclose(phi, a + 2 * np.pi * np.round((phi_ref - a) / (2 * np.pi)), rtol=0, atol=1e-13)
    # Errors (14) and rates (15)/(33) with the kernel's own sin/cos (TRIG; fastmath for thetae): equal bits.
    s, c = TRIG
    xe, ye, the = arith.body_error(x_d, y_d, sig[8] + phi, Z[0], Z[1], Z[2], c, s)
    _eq(E, np.stack([xe, ye, the]), "errors (14)")
    if dynamic:
        se, ce = np.array([fastmath.sincos(float(x)) for x in the]).T
        _eq(R, np.stack(arith.error_rate(xe, ye, ce, se, Z[3], Z[4], v_d, w_d)), "error rates (15)/(33)")

    # The laws (16) and (30)-(36), on the kernel's coupled sums.
    indptr, indices, C = _csr(r, n)
    S, RS = np.empty((3, n)), np.zeros((3, n))
    kernels.coupled(indptr, indices, C, E, S)
    D, HELD = np.empty((k_state, n)), np.empty((2, n))
    dyn = r.uniform(0.5, 20.0, (3, n))
    mass, inertia = r.uniform(0.2, 5.0, n), r.uniform(0.05, 2.0, n)
    if dynamic:
        kernels.coupled(indptr, indices, C, R, RS)
        kernels.dynamic_law(DES, E, S, RS, TRIG, Z, dyn, mass, inertia, D, HELD)
        _, _, force, torque = arith.dynamic_formation_law(
            DES[0], DES[1], DES[2], DES[3], *S, *RS, E[0], Z[3], Z[4], *dyn, mass, inertia)
        _eq(HELD, np.stack([force, torque]), "F, tau (36)")
        d = np.stack([Z[3] * c, Z[3] * s, Z[4], force / mass, torque / inertia])
    else:
        kernels.kinematic_law(DES, S, TRIG, D, HELD)
        v, w = arith.formation_velocities(DES[0], DES[1], *S)
        _eq(HELD, np.stack([v, w]), "v, omega (16)")
        d = np.stack([v * c, v * s, w])
    _eq(D, d, "the closed loop (16)/(36) with (10)/(29)")

    # The fused pass of the RK4 loop: stage 0 of a step gives Z + h/2 d, with the same law.
    h = 0.01
    Z0 = Z.copy()
    ZS, ACC, HOLD = np.empty_like(Z), np.empty_like(Z), np.empty((2, n))
    kernels.law_and_update(0, True, dynamic, h, indptr, indices, C, E, R, DES, TRIG, dyn, mass, inertia,
                           Z0, ZS, ACC, HOLD)
    _eq(ACC, d, "law_and_update")
    _eq(ZS, Z + 0.5 * h * d, "law_and_update")
    _eq(HOLD, HELD, "law_and_update")


# ---------------------------------------------------------------------------------------------------
# The compiled closed loop against the core's numpy closed loop, and the named exception: the Jacobian.


def _random_scenario(r: np.random.Generator, law: str, n: int):
    d = triangle_dict(law)
    robots = []
    for i in range(n):
        ang = 2 * math.pi * i / n
        rob = {"pose": [float(x) for x in (r.normal(0, 2), r.normal(0, 2), r.uniform(-3, 3))],
               "place": [float(2.5 * math.cos(ang) + r.normal(0, 0.3)), float(2.5 * math.sin(ang))],
               "gains": {k: float(r.uniform(0.2, 6.0)) for k in ("c_x", "c_y", "c_theta")}}
        if law == "dynamic":
            rob["gains"].update({k: float(r.uniform(1.0, 12.0)) for k in ("c_vx", "c_vv", "c_omega")})
            rob["mass"], rob["inertia"] = float(r.uniform(0.3, 4.0)), float(r.uniform(0.05, 1.5))
        robots.append(rob)
    edges = [{"between": [i + 1, j + 1], **{k: float(r.uniform(0.1, 9.0)) for k in ("ct_x", "ct_y", "ct_theta")}}
             for i in range(n) for j in range(i + 1, n) if r.random() < 0.6]
    d.update(robots=robots, graph={"edges": edges}, duration=12.0)
    return scenario_from_dict(d, "test")


def _state_near_desired(system, t: float, r: np.random.Generator) -> np.ndarray:
    dm = system.formation.desired(np.array([t]))
    n = system.n_robots
    z = np.zeros((n, system.state_size))
    z[:, 0] = dm.x[0] + r.normal(0, 1.5, n)
    z[:, 1] = dm.y[0] + r.normal(0, 1.5, n)
    z[:, 2] = dm.theta[0] + r.normal(0, 0.8, n)
    if system.state_size == 5:
        z[:, 3] = dm.v[0] + r.normal(0, 0.5, n)
        z[:, 4] = dm.omega[0] + r.normal(0, 0.5, n)
    return z


@needs_numba
@settings(max_examples=12, deadline=None)
@given(law=st.sampled_from(["kinematic", "dynamic"]), n=st.integers(2, 5), seed=st.integers(0, 2**32 - 1))
def test_compiled_closed_loop_is_the_numpy_closed_loop_and_its_jacobian_its_derivative(law, n, seed):
    """fused_closed_loop (kernels, compiled) = System.evaluate (numpy), both on vsform.core.arith, to
    rounding; the hand-written Jacobian (the named exception) = central differences of System.evaluate."""
    r = np.random.default_rng(seed)
    sc = _random_scenario(r, law, n)
    system = build_system(sc)
    fused = FusedClosedLoop.build(system, sc.duration)
    assert fused is not None and fused.n_vc == 0  # a unicycle centre with a closed-form heading
    t = float(r.uniform(0.5, sc.duration - 0.5))
    z = _state_near_desired(system, t, r)

    def f(state: np.ndarray) -> np.ndarray:
        return system.evaluate(np.array([t]), state.reshape(1, *z.shape)).derivative[0].ravel()

    want = f(z)
    np.testing.assert_allclose(fused.rhs(t, z.ravel()), want, rtol=1e-12, atol=1e-12 * np.abs(want).max())
    jac = fused.jacobian(t, z.ravel())
    y = z.ravel()
    eps = 1e-6 * (1.0 + np.abs(y))
    fd = np.stack([(f(y + e) - f(y - e)) / (2 * e[k]) for k, e in enumerate(np.diag(eps))], axis=1)
    np.testing.assert_allclose(jac, fd, rtol=1e-5, atol=1e-6 * np.abs(fd).max())


def test_the_core_array_functions_are_arith_on_arrays(rng):
    """law.py's array functions (the simulator's, the network's, the agents') are arith's, bit for bit."""
    from vsform.core.law import DynamicGains, formation_law, kinematic_inputs

    n_t, n = 4, 5
    v_d, w_d, dv_d, dw_d, xe, v, w = (rng.normal(size=(n_t, n)) for _ in range(7))
    sums, rates = rng.normal(size=(n_t, n, 3)), rng.normal(size=(n_t, n, 3))
    gains = DynamicGains(*rng.uniform(1, 9, (3, n)))
    mass, inertia = rng.uniform(0.5, 3, n), rng.uniform(0.1, 1, n)
    _eq(np.stack(kinematic_inputs(v_d, w_d, sums)),
        np.stack(arith.formation_velocities(v_d, w_d, *np.moveaxis(sums, -1, 0))), "kinematic_inputs")
    got = formation_law(v_d, w_d, sums, dv_d=dv_d, domega_d=dw_d, rate_sums=rates, xe=xe, v=v, omega=w,
                        gains=gains, mass=mass, inertia=inertia)
    want = arith.dynamic_formation_law(v_d, w_d, dv_d, dw_d, *np.moveaxis(sums, -1, 0), *np.moveaxis(rates, -1, 0),
                                       xe, v, w, gains.c_vx, gains.c_vv, gains.c_omega, mass, inertia)
    _eq(np.stack(got), np.stack(want), "formation_law")
