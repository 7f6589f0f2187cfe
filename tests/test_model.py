import numpy as np
from scipy.integrate import solve_ivp

from vsform.core.reference import UnicycleReference
from vsform.core.unicycle import dynamic_unicycle, kinematic_unicycle, unicycle_closed_form


def test_constant_inputs_give_circle_of_radius_v_over_omega():
    pose0 = np.array([0.7, -1.2, 0.4])
    v, w = 1.7, 0.45
    t = np.linspace(0, 20, 41)
    sol = solve_ivp(lambda _, z: kinematic_unicycle(z[None], np.array([v]), np.array([w]))[0], (0, 20), pose0,
                    t_eval=t, rtol=1e-12, atol=1e-12, method="DOP853")
    exact = unicycle_closed_form(pose0, v, w, t)
    np.testing.assert_allclose(sol.y.T, exact, atol=1e-9)
    centre = pose0[:2] + (v / w) * np.array([-np.sin(pose0[2]), np.cos(pose0[2])])
    np.testing.assert_allclose(np.linalg.norm(exact[:, :2] - centre, axis=1), v / w, rtol=1e-12)


def test_dynamic_model_accelerations():
    state = np.array([[0.0, 0.0, 0.3, 1.2, -0.4]])
    d = dynamic_unicycle(state, np.array([2.0]), np.array([0.3]), np.array([2.5]), np.array([0.6]))
    np.testing.assert_allclose(d[0], [1.2 * np.cos(0.3), 1.2 * np.sin(0.3), -0.4, 2.0 / 2.5, 0.3 / 0.6])


def test_unicycle_reference_constant_inputs_matches_closed_form():
    ref = UnicycleReference(2.3, 0.3, (1.0, -2.0, 0.7))
    t = np.linspace(0, 30, 61)
    s = ref.sample(t)
    exact = unicycle_closed_form(np.array([1.0, -2.0, 0.7]), 2.3, 0.3, t)
    np.testing.assert_allclose(s.pos[0], exact[:, :2], atol=1e-9)
    np.testing.assert_allclose(s.theta[0], exact[:, 2], atol=1e-12)
