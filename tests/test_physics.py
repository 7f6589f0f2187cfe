"""The MuJoCo plant (extra [physics]) against the unicycle's closed form and (29); skipped without mujoco."""

from __future__ import annotations

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from test_realistic import epuck_defaults, experiment, run  # noqa: E402

from vsform.config.profiles import EPUCK, RobotProfile  # noqa: E402
from vsform.config.realistic import Plant  # noqa: E402
from vsform.core.unicycle import unicycle_closed_form  # noqa: E402
from vsform.errors import ScenarioError, SimulationError  # noqa: E402
from vsform.result import formation_index, tracking_error_norm  # noqa: E402
from vsform.sim.drive import body_force, body_velocity  # noqa: E402
from vsform.sim.physics import MujocoPlant, effective_mass_inertia, robot_mjcf  # noqa: E402

ALL = np.ones(3, dtype=bool)


def plant(initial, law="kinematic", prof: RobotProfile = EPUCK) -> MujocoPlant:
    n = len(initial)
    return MujocoPlant([prof] * n, np.asarray(initial, dtype=float), Plant(type="mujoco"), law,
                       np.full(n, prof.mass), np.full(n, prof.inertia))


def test_constant_wheel_speeds_match_the_unicycle_closed_form():
    """Stated tolerance: after the wheels' servo transient (the first second), 4 s of driving at constant
    wheel speeds (arcs of 0.08-0.5 m, a turn in place included) match (10)'s closed form within 0.5 mm
    and 2 mrad (measured: 0.1 mm, 1.2 mrad); from t = 0, with the servo's lag of 2 tau = 20 ms and
    the slip of the start, within 5 mm and omega * 20 ms + 5 mrad (measured: 4.4 mm, 4 mrad going
    straight backwards at 0.12 m/s; 62 mrad turning at 3.1 rad/s)."""
    initial = [[0.1, 0.2, 0.3], [-0.5, 0.4, 2.0], [0.3, -0.2, -1.0]]
    w = np.array([[4.0, 2.0], [5.0, -3.0], [-6.0, -6.0]])  # arc, near turn in place, straight backwards
    pl = plant(initial)
    pl.apply(None, w, ALL)
    pl.advance(0.0, 1.0)
    s1 = pl.state()
    pl.advance(1.0, 5.0)
    s5 = pl.state()
    v, om = body_velocity(w[:, 0], w[:, 1], EPUCK.wheel_radius, EPUCK.axle_length)
    np.testing.assert_allclose(pl.velocity(), np.column_stack([v, om]), rtol=2e-3, atol=1e-4)
    for i in range(3):
        cf = unicycle_closed_form(s1[i], v[i], om[i], np.array(4.0))
        assert np.linalg.norm(s5[i, :2] - cf[:2]) < 5e-4
        assert abs(s5[i, 2] - cf[2]) < 2e-3
        cf0 = unicycle_closed_form(np.array(initial[i]), v[i], om[i], np.array(5.0))
        assert np.linalg.norm(s5[i, :2] - cf0[:2]) < 5e-3
        assert abs(s5[i, 2] - cf0[2]) < abs(om[i]) * 0.02 + 5e-3


def test_constant_wheel_torques_accelerate_as_29_with_the_wheels_inertia():
    """Under wheel torques the robot obeys (29) with m + 2 I_w / r^2 and J + I_w L^2 / (2 r^2)."""
    pl = plant([[0.0, 0.0, 0.4, 0.0, 0.0]], law="dynamic")
    torques = np.array([[2e-3, 1e-3]])
    pl.apply(None, torques, np.ones(1, dtype=bool))
    pl.advance(0.0, 0.05)
    a = pl.velocity()[0]
    pl.advance(0.05, 0.25)  # later the spiral tightens (v omega = 3.7 m/s^2 by 1 s) and the body leans
    b = pl.velocity()[0]
    force, torque = body_force(torques[:, 0], torques[:, 1], EPUCK.wheel_radius, EPUCK.axle_length)
    m_eff, j_eff = effective_mass_inertia(EPUCK, EPUCK.mass, EPUCK.inertia)
    assert m_eff > 1.5 * EPUCK.mass and j_eff > 1.5 * EPUCK.inertia  # the e-puck's geared motors weigh in
    assert (b[0] - a[0]) / 0.2 == pytest.approx(force[0] / m_eff, rel=2e-3)
    assert (b[1] - a[1]) / 0.2 == pytest.approx(torque[0] / j_eff, rel=5e-3)


def test_the_model_has_the_profile_mass_and_inertia():
    pl = plant([[0.0, 0.0, 0.0]])
    M = np.zeros((pl.model.nv, pl.model.nv))
    try:
        mujoco.mj_fullM(pl.model, pl.data, M)
    except TypeError:  # mujoco < 4
        mujoco.mj_fullM(pl.model, M, pl.data.qM)
    assert M[0, 0] == pytest.approx(EPUCK.mass, rel=1e-9)
    assert M[5, 5] == pytest.approx(EPUCK.inertia, rel=1e-6)  # about the vertical through the axle midpoint
    assert pl.model.opt.timestep == 0.001


def test_mjcf_rejects_wheels_heavier_than_the_robot():
    heavy = RobotProfile.model_validate({"base": "epuck", "wheel_mass": 0.1})
    with pytest.raises(ScenarioError, match="heavier"):
        robot_mjcf([heavy], np.zeros((1, 3)), Plant(type="mujoco"), "kinematic", np.array([0.16]), np.array([1e-4]))


def test_closed_loop_on_mujoco_follows_the_ideal_plant_and_keeps_the_limits():
    d = experiment(duration=10.0, sample_period=0.02)
    d["defaults"] = epuck_defaults(d, "epuck")
    ideal, mj = run(d), run(dict(d, plant="mujoco"))
    assert mj.info["plant"] == "mujoco"
    k = np.searchsorted(mj.t, 5.0)  # the jump of robot 2 at t = 5 s moves the body as it moves the ideal one
    np.testing.assert_allclose(mj.pose[k, 1, :2] - mj.pose[k - 1, 1, :2],
                               ideal.pose[k, 1, :2] - ideal.pose[k - 1, 1, :2], atol=3e-3)
    assert np.abs(mj.pose - ideal.pose)[..., :2].max() < 0.03  # [m]: servo lag and wheel slip under saturation
    late = mj.t > 8.0
    assert formation_index(mj)[late].max() < 2 * formation_index(ideal)[late].max() + 1e-4
    assert np.abs(mj.velocity[..., 0]).max() <= EPUCK.max_speed * 1.05


def test_mujoco_runs_are_reproducible_bit_for_bit():
    d = experiment(duration=3.0, sample_period=0.04, plant="mujoco",
                   sensing={"position_std": 0.002, "drop": 0.1}, actuation={"latency": 0.03})
    d["defaults"] = epuck_defaults(d, "epuck")
    a, b = run(d), run(d)
    assert np.array_equal(a.pose, b.pose) and np.array_equal(a.velocity, b.velocity)


def test_dynamic_law_on_mujoco_needs_torque_limits_and_then_tracks():
    d = experiment(duration=8.0, sample_period=0.01, law="dynamic", plant="mujoco")
    d["perturbations"] = []
    d["defaults"] = dict(d["defaults"], profile="epuck", mass=EPUCK.mass, inertia=EPUCK.inertia,
                         gains=dict(d["defaults"]["gains"], c_vx=15, c_vv=15, c_omega=15))
    with pytest.raises(SimulationError, match="max_wheel_torque"):
        run(d)  # 4.9 N on a 0.16 kg robot: the wheels cannot pass it and spin up
    d["defaults"]["profile"] = {"base": "epuck", "max_wheel_torque": 0.01}
    r = run(d)
    e = tracking_error_norm(r)
    assert e[-1].max() < 0.05 * e[0].max()
    assert r.force is not None and np.abs(r.force[..., 0]).max() <= 2 * 0.01 / EPUCK.wheel_radius + 1e-9


def test_a_torque_limited_stepper_loses_steps_instead_of_winding_up():
    """Commanded its top speed from rest with a torque limit that binds: without slip the servo's reference
    ran ahead and the wheel later overshot to 10.9 rad/s (1.7x the top speed) to catch up; now the wheel
    settles at the command with a transient overshoot under 10 %, and the lost steps are counted."""
    prof = RobotProfile.model_validate({"base": "epuck", "max_wheel_torque": 2e-3})
    plant = MujocoPlant([prof], np.zeros((1, 3)), Plant(type="mujoco"), "kinematic", np.array([0.16]),
                        np.array([EPUCK.inertia]))
    top = EPUCK.max_wheel_speed
    plant.apply(np.zeros((1, 2)), np.array([[top, top]]), np.ones(1, dtype=bool))
    speeds = []
    for k in range(300):
        plant.advance(0.005 * k, 0.005 * (k + 1))
        speeds.append(plant.wheel_speeds()[0, 0])
    assert max(speeds) < 1.1 * top and plant.lost_steps > 0
    assert np.mean(speeds[-50:]) == pytest.approx(top, rel=1e-3)
