"""Finite-difference checks of the analytic derivatives of references, shapes and the desired motion."""

import numpy as np
import pytest

from vsform.core.formation import Formation, Shape
from vsform.core.reference import PathReference, UnicycleReference

H = 1e-4


def central(f, t, h=H):
    return (f(t + h) - f(t - h)) / (2 * h)


@pytest.mark.parametrize(
    "ref",
    [
        PathReference("0.05*t - 1.2", "0.1*cos(0.3*t) + 0.025*t - 0.7"),
        PathReference("3*cos(0.4*t)", "2*sin(0.8*t)"),
        UnicycleReference(5, "0.2*sin(t)", (0.0, 0.0, 0.0)),
        UnicycleReference("1.3 + 0.2*cos(0.5*t)", "0.35*sin(0.7*t) + 0.1", (0.4, -0.3, 0.25)),
    ],
)
def test_reference_derivatives_by_finite_differences(ref):
    t = np.linspace(0.5, 12.0, 9)
    s = ref.sample(t)
    for k in range(3):
        fd = central(lambda tt, k=k: ref.sample(tt).pos[k], t)
        np.testing.assert_allclose(s.pos[k + 1], fd, atol=2e-6 * max(1.0, np.abs(s.pos[k + 1]).max()))
        fd = central(lambda tt, k=k: ref.sample(tt).theta[k], t)
        np.testing.assert_allclose(s.theta[k + 1], fd, atol=2e-6 * max(1.0, np.abs(s.theta[k + 1]).max()))


def test_path_heading_is_continuous_beyond_pi():
    ref = PathReference("2*cos(0.5*t)", "2*sin(0.5*t)")  # circle: heading 0.5 t + pi/2
    t = np.linspace(0, 40, 801)
    th = ref.sample(t).theta[0]
    np.testing.assert_allclose(th, 0.5 * t + np.pi / 2, atol=1e-12)


def formation_cases():
    shapes = [
        Shape([(-1.5, -0.8), (1.4, -0.9), (0.1, 1.7)]),
        Shape([("1.5*cos(0.2*t)", "0.4*sin(0.3*t)"), ("-1 - 0.1*t", "0.7"), (0, "1.2 + 0.3*sin(t)")]),
    ]
    refs = [UnicycleReference("1.3 + 0.2*cos(0.5*t)", "0.35*sin(0.7*t) + 0.1", (0.4, -0.3, 0.25)),
            PathReference("0.5*t", "0.6*sin(0.3*t)")]
    return [(r, s) for r in refs for s in shapes]


@pytest.mark.parametrize(("ref", "shape"), formation_cases())
def test_desired_motion_derivatives_by_finite_differences(ref, shape):
    f = Formation(ref, shape)
    t = np.linspace(0.5, 9.0, 7)
    d = f.desired(t)
    scale = max(1.0, np.abs(d.pos).max())
    for k in range(3):
        fd = central(lambda tt, k=k: f.desired(tt).pos[k], t)
        np.testing.assert_allclose(d.pos[k + 1], fd, atol=3e-6 * scale)
    np.testing.assert_allclose(d.omega, central(lambda tt: f.desired(tt).theta, t), atol=1e-6)
    np.testing.assert_allclose(d.dv, central(lambda tt: f.desired(tt).v, t), atol=1e-6)
    np.testing.assert_allclose(d.domega, central(lambda tt: f.desired(tt).omega, t), atol=1e-6)


@pytest.mark.parametrize(("ref", "shape"), formation_cases())
def test_desired_motion_is_eq_12_13(ref, shape):
    f = Formation(ref, shape)
    t = np.linspace(0.0, 9.0, 5)
    d = f.desired(t)
    s = ref.sample(t)
    p = shape(t)[0]
    c, sn = np.cos(s.theta[0])[:, None], np.sin(s.theta[0])[:, None]
    np.testing.assert_allclose(d.x, s.pos[0][:, 0:1] + p[..., 0] * c - p[..., 1] * sn, atol=1e-12)
    np.testing.assert_allclose(d.y, s.pos[0][:, 1:2] + p[..., 0] * sn + p[..., 1] * c, atol=1e-12)
    dx, dy = d.pos[1, ..., 0], d.pos[1, ..., 1]
    np.testing.assert_allclose(d.v, np.hypot(dx, dy), rtol=1e-13)
    wrapped = np.angle(np.exp(1j * (d.theta - np.arctan2(dy, dx))))
    np.testing.assert_allclose(wrapped, 0.0, atol=1e-12)


def test_shape_derivatives_by_finite_differences():
    shape = Shape([("1.5*cos(0.2*t)", "0.4*sin(0.3*t)*exp(-0.1*t)"), ("-1 - 0.1*t**2", 0.7)])
    t = np.linspace(0.3, 5.0, 6)
    p = shape(t)
    for k in range(3):
        np.testing.assert_allclose(p[k + 1], central(lambda tt, k=k: shape(tt)[k], t), atol=1e-7)


def test_vanishing_desired_speed_is_reported_with_time_and_robot():
    from vsform.errors import SimulationError

    f = Formation(UnicycleReference("2 - t", 0.0, (0, 0, 0)), Shape([(0.0, 0.0), (0.0, 1.0)]))
    with pytest.raises(SimulationError) as exc:
        f.desired(np.linspace(0, 3, 31))
    assert exc.value.time == pytest.approx(2.0)
    assert exc.value.robot == 1


def test_unicycle_heading_whose_integral_is_a_special_function():
    """omega = exp(-t^2) integrates to erf, which numpy cannot evaluate: the reference must fall back to
    the ODE and still give theta_vc = integral of omega (it raised TypeError before)."""
    from scipy.integrate import quad

    ref = UnicycleReference(1.0, "exp(-t**2)", (0.0, 0.0, 0.3))
    t = np.linspace(0.0, 5.0, 6)
    want = 0.3 + np.array([quad(lambda s: np.exp(-s * s), 0.0, x, epsabs=1e-14)[0] for x in t])
    np.testing.assert_allclose(ref.sample(t).theta[0], want, atol=1e-10)


def test_heading_through_a_vanishing_velocity_is_reported_not_tabulated_forever():
    """x = 3 sin(0.2 t), y = 0 stops and reverses at t = 2.5 pi: atan2 jumps by pi there."""
    from vsform.errors import SimulationError

    ref = PathReference("3*sin(0.2*t)", 0)
    with pytest.raises(SimulationError) as exc:
        ref.sample(np.linspace(0, 20, 201))
    assert exc.value.time == pytest.approx(2.5 * np.pi, abs=1e-3)
    f = Formation(UnicycleReference(0, "0.1 + 0.3*sin(0.4*t)", (0, 0, 0)), Shape([(0.0, 1.0), (1.0, 0.0)]))
    with pytest.raises(SimulationError) as exc:
        f.desired(np.linspace(0, 20, 201))
    assert exc.value.robot in (1, 2) and exc.value.time is not None


def test_angle_table_stops_at_a_blow_up():
    """An angle that is NaN from t = 2 on: a table asked for up to 1.9 s ends before 2 (its margin would
    reach past it); one asked for 3 s names t = 2; and the desired motion reports a blown-up centre."""
    from vsform.angle import AngleContinuation
    from vsform.errors import SimulationError

    cont = AngleContinuation(lambda t: np.where(t < 2.0, 0.3 * t, np.nan), step=0.01, label="the test angle")
    grid, table = cont.table(1.9)
    assert grid[-1] >= 1.9 and grid[-1] < 2.0 and np.all(np.isfinite(table))
    with pytest.raises(SimulationError, match="the test angle is not finite at t = 2 s") as exc:
        cont.table(3.0)
    assert exc.value.time == pytest.approx(2.0)

    form = Formation(PathReference("t", "1/(3 - t)"), Shape([(0, 0), (1, 0)]))
    with pytest.raises(SimulationError, match="not finite at t = 3 s") as exc:
        form.desired(np.array([1.0, 3.0]))
    assert exc.value.time == 3.0 and exc.value.robot == 1
