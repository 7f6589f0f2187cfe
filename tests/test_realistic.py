"""The realistic loop: sampled control, wheels, localisation, link; against the continuous loop and exact solutions."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import triangle_dict
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from vsform import paper
from vsform.build import build_system
from vsform.config.load import scenario_from_dict
from vsform.config.profiles import EPUCK, RobotProfile, profile
from vsform.core.unicycle import advance_dynamic, advance_kinematic, dynamic_unicycle, unicycle_closed_form
from vsform.errors import ScenarioError
from vsform.result import formation_index, load_result, tracking_error_norm
from vsform.sim.drive import WheelModel, body_force, body_velocity, quantise, saturate, wheel_speeds, wheel_torques
from vsform.sim.integrate import SolverOptions
from vsform.sim.run import simulate
from vsform.sim.sampled import DesiredTable

LAB = {
    "sensing": {"position_std": 0.002, "heading_std": 0.02, "latency": 0.06, "drop": 0.05},
    "actuation": {"latency": 0.03, "loss": 0.05},
}


def experiment(duration: float = 12.0, coupled: bool = True, **keys) -> dict:
    """Section-5 case (45)-(46), Table 3, shortened, robot 2 displaced at t = duration / 2."""
    d = paper.section5(coupled).to_dict()
    d["duration"] = duration
    d["perturbations"] = [dict(d["perturbations"][0], time=duration / 2)]
    d.update(keys)
    return d


def run(d: dict):
    return simulate(scenario_from_dict(d, "test"))


def epuck_defaults(d: dict, prof) -> dict:
    return dict(d["defaults"], profile=prof)


# ------------------------------------------------------------------------------------- drive model
speeds = st.floats(-50.0, 50.0, allow_nan=False)


@given(v=speeds, w=speeds, r=st.floats(0.005, 0.5), L=st.floats(0.02, 1.0))
def test_wheel_speeds_and_back_are_inverse(v, w, r, L):
    right, left = wheel_speeds(np.array(v), np.array(w), r, L)
    v2, w2 = body_velocity(right, left, r, L)
    assert v2 == pytest.approx(v, abs=1e-12 * (1 + abs(v) + abs(w) * L))
    assert w2 == pytest.approx(w, abs=1e-12 * (1 + abs(w) + abs(v) / L))
    f2, t2 = body_force(*wheel_torques(np.array(v), np.array(w), r, L), r, L)
    assert f2 == pytest.approx(v, abs=1e-11 * (1 + abs(v) + abs(w) / L))
    assert t2 == pytest.approx(w, abs=1e-11 * (1 + abs(w) + abs(v) * L))


def test_wheel_speeds_of_a_pure_turn_and_a_straight_line():
    r, L = EPUCK.wheel_radius, EPUCK.axle_length
    right, left = wheel_speeds(np.array(0.1), np.array(0.0), r, L)
    assert right == left == pytest.approx(0.1 / r)
    right, left = wheel_speeds(np.array(0.0), np.array(2.0), r, L)
    assert right == -left == pytest.approx(2.0 * L / 2 / r)


@settings(max_examples=300)
@given(right=speeds, left=speeds, limit=st.floats(0.1, 30.0))
def test_saturation_policies_respect_the_limit_and_keep_what_they_promise(right, left, limit):
    R, Lw, lim = np.array(right), np.array(left), np.array(limit)
    bound = limit * (1 + 1e-12)
    for policy in ("scale", "clip", "turn_first"):
        r2, l2, sat = saturate(R, Lw, lim, policy)
        assert abs(r2) <= bound and abs(l2) <= bound
        assert bool(sat) == (max(abs(right), abs(left)) > limit)
        if not sat:  # nothing binds: untouched
            assert (r2, l2) == (right, left)
    r2, l2, sat = saturate(R, Lw, lim, "scale")
    # same ratio of wheel speeds, so the same curvature omega/v, the same direction of travel
    assert r2 * left == pytest.approx(l2 * right, abs=1e-9 * (1 + abs(right * left)))
    assert np.sign(r2 + l2) == np.sign(right + left) or abs(r2 + l2) < 1e-9
    r2, l2, sat = saturate(R, Lw, lim, "turn_first")
    if abs(right - left) / 2 <= limit:  # the turn rate is kept, only the forward speed gives
        assert r2 - l2 == pytest.approx(right - left, abs=1e-9 * (1 + abs(right - left)))
        assert abs(r2 + l2) <= abs(right + left) + 1e-9
    else:
        assert abs(r2 + l2) < 1e-9 and abs(r2 - l2) == pytest.approx(2 * limit)
    r2, l2, _ = saturate(R, Lw, lim, "clip")
    assert (r2, l2) == (np.clip(right, -limit, limit), np.clip(left, -limit, limit))


def test_unknown_policy_is_an_error():
    with pytest.raises(ValueError, match="turn_first"):
        saturate(np.array(1.0), np.array(1.0), np.array(0.5), "nearest")  # type: ignore[arg-type]


@given(w=st.floats(-10.0, 10.0, allow_nan=False))
def test_stepper_quantisation_gives_integer_steps_within_half_a_step_and_the_limit(w):
    step = np.array([EPUCK.wheel_step])
    limit = np.array([EPUCK.max_wheel_speed])
    q = quantise(np.array([w]), step, limit)
    steps = q[0] / EPUCK.wheel_step
    assert steps == pytest.approx(round(steps), abs=1e-9)
    assert abs(steps) <= 1000 + 1e-9
    if abs(w) <= EPUCK.max_wheel_speed:
        assert abs(q[0] - w) <= 0.5 * EPUCK.wheel_step + 1e-12
    # no stepper: unchanged
    assert quantise(np.array([w]), np.array([np.nan]), np.array([np.inf]))[0] == w


def test_wheel_model_scale_keeps_curvature_and_quantisation_stays_within_a_step():
    wm = WheelModel.from_profiles([EPUCK, EPUCK, None])
    v = np.array([0.4, -0.3, 0.4])  # far above the e-puck's 0.129 m/s
    w = np.array([1.5, 2.0, 1.5])
    wheels, body, sat = wm.velocity_command(v, w, "scale", quantised=False)
    assert list(sat) == [True, True, False]
    assert np.all(np.abs(wheels[:2]) <= EPUCK.max_wheel_speed * (1 + 1e-12))
    np.testing.assert_allclose(body[:2, 1] / body[:2, 0], w[:2] / v[:2], rtol=1e-12)
    assert np.array_equal(body[2], [v[2], w[2]])  # no profile: the command itself
    wq, _, _ = wm.velocity_command(v, w, "scale", quantised=True)
    assert np.all(np.abs(wq[:2] - wheels[:2]) <= 0.5 * EPUCK.wheel_step + 1e-12)
    assert np.all(np.abs(wq[:2]) <= EPUCK.max_wheel_speed + 1e-12)


def test_epuck_profile_numbers_and_user_profiles():
    assert EPUCK.wheel_radius == 0.0205 and EPUCK.axle_length == 0.053
    assert EPUCK.steps_per_revolution == 1000
    assert EPUCK.max_speed == pytest.approx(0.1288, abs=1e-4)  # 1000 steps/s at the rim
    assert 0.15 <= EPUCK.mass <= 0.2
    mine = RobotProfile.model_validate({"base": "epuck", "max_wheel_speed": 3.0})
    assert mine.max_wheel_speed == 3.0 and mine.wheel_radius == EPUCK.wheel_radius and mine.name == "epuck-modified"
    full = RobotProfile(wheel_radius=0.03, axle_length=0.1, mass=0.5, inertia=0.002)
    assert full.wheel_step is None and full.max_speed is None
    with pytest.raises(ValueError, match="did you mean 'epuck'"):
        profile("epuk")


# ------------------------------------------------------------------------------------- exact holds
def test_advance_kinematic_is_the_closed_form():
    rng = np.random.default_rng(3)
    pose = rng.normal(size=(6, 3))
    v = rng.normal(size=6)
    w = np.array([0.0, 1e-12, -0.7, 2.3, 5.0, -11.0])
    out = advance_kinematic(pose, v, w, 0.37)
    for i in range(6):
        # omega = 1e-12: the circle formula cancels catastrophically (radius 1e12); the line is exact to 1e-12
        ref = unicycle_closed_form(pose[i], v[i], w[i] if i != 1 else 0.0, np.array(0.37))
        np.testing.assert_allclose(out[i], ref, rtol=0, atol=1e-13 if i != 1 else 1e-12)


def test_advance_dynamic_matches_a_tight_ode_solution():
    rng = np.random.default_rng(4)
    state = np.column_stack([rng.normal(size=(4, 3)), rng.normal(size=4), 3 * rng.normal(size=4)])
    force, torque = rng.normal(size=4), rng.normal(size=4)
    mass, inertia = np.array([0.16, 1.7, 2.2, 0.4]), np.array([1e-4, 0.3, 1.1, 0.05])
    dt = 0.25
    out = advance_dynamic(state, force, torque, mass, inertia, dt)
    sol = solve_ivp(lambda t, z: dynamic_unicycle(z.reshape(4, 5), force, torque, mass, inertia).ravel(),
                    (0, dt), state.ravel(), method="DOP853", rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(out, sol.y[:, -1].reshape(4, 5), atol=1e-10)


def test_desired_table_gives_the_formation_values():
    system = build_system(scenario_from_dict(experiment(), "test"))
    times = 0.04 * np.arange(300)
    table = DesiredTable(system.formation, times, chunk=64)
    for k in (0, 63, 64, 200, 299):
        a, b = table.at(k), system.formation.desired(times[k:k + 1])
        for name in ("pos", "theta", "v", "omega", "dv", "domega", "place"):
            np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=1e-13, atol=1e-13)


# ------------------------------------------------------------------------------------- the loop
def test_sampled_control_converges_to_the_continuous_loop_at_first_order():
    d = experiment(duration=10.0)
    ref = run(d)
    errs = []
    for h in (0.04, 0.02, 0.01):
        r = run(dict(d, sample_period=h))
        assert r.info["loop"] == "sampled"
        errs.append(float(np.abs(r.pose - ref.pose).max()))
    # zero-order hold: error proportional to the period
    assert 0.35 < errs[1] / errs[0] < 0.65 and 0.35 < errs[2] / errs[1] < 0.65, errs
    assert errs[-1] < 1e-2  # [m], on a 0.3 m triangle kicked by 0.45 m


def test_sampled_dynamic_law_converges_to_the_continuous_loop():
    d = triangle_dict("dynamic", duration=6.0, defaults={"mass": 1.8, "inertia": 0.4})
    ref = run(d)
    errs = [float(np.abs(run(dict(d, sample_period=h)).pose - ref.pose).max()) for h in (0.02, 0.01)]
    assert 0.35 < errs[1] / errs[0] < 0.65 and errs[1] < 0.06, errs  # [m], robots 3 m apart at 1.3 m/s


def test_zero_noise_zero_latency_profile_without_limits_equals_the_ideal_plant():
    d = experiment(duration=8.0, sample_period=0.04)
    ideal = run(d)
    unlimited = {"base": "epuck", "max_wheel_speed": None, "steps_per_revolution": None}
    quiet = dict(d, defaults=epuck_defaults(d, unlimited),
                 sensing={"position_std": 0.0, "heading_std": 0.0, "latency": 0.0, "drop": 0.0},
                 actuation={"saturation": "clip", "latency": 0.0, "loss": 0.0})
    r = run(quiet)
    # through the wheels and back: equal up to rounding
    np.testing.assert_allclose(r.pose, ideal.pose, rtol=0, atol=1e-11)
    np.testing.assert_allclose(r.velocity, ideal.velocity, rtol=0, atol=1e-11)
    assert r.info["commands_saturated"] == 0 and r.info["frames_dropped"] == r.info["commands_lost"] == 0
    # zero noise from another seed draws other numbers, multiplied by 0: the same run, bit for bit
    r2 = run(dict(quiet, seed=99))
    assert np.array_equal(r2.pose, r.pose)


def test_seeded_runs_are_reproducible_bit_for_bit_and_seeds_matter():
    d = experiment(duration=6.0, sample_period=0.04, **LAB)
    d["defaults"] = epuck_defaults(d, "epuck")
    a, b = run(d), run(d)
    for name in ("pose", "velocity", "error", "desired"):
        assert np.array_equal(getattr(a, name), getattr(b, name))
    assert a.info == b.info
    c = run(dict(d, seed=1))
    assert not np.array_equal(a.pose, c.pose)


def test_resolved_scenario_of_a_sampled_run_reproduces_it():
    d = experiment(duration=4.0, sample_period=0.04, **LAB)
    d["defaults"] = epuck_defaults(d, "epuck")
    a = run(d)
    b = simulate(scenario_from_dict(a.scenario, "resolved"))
    assert np.array_equal(a.pose, b.pose)
    assert a.scenario["defaults"]["profile"]["wheel_radius"] == EPUCK.wheel_radius


def test_wheel_limits_and_steps_hold_along_a_run():
    d = experiment(duration=8.0, sample_period=0.04)
    d["defaults"] = epuck_defaults(d, "epuck")
    r = run(d)
    right, left = wheel_speeds(r.velocity[..., 0], r.velocity[..., 1], EPUCK.wheel_radius, EPUCK.axle_length)
    for w in (right, left):
        assert np.abs(w).max() <= EPUCK.max_wheel_speed * (1 + 1e-9)
        steps = w / EPUCK.wheel_step
        np.testing.assert_allclose(steps, np.rint(steps), atol=1e-6)
    assert r.info["commands_saturated"] > 0  # the e-puck is too slow for Table 3's gains at the start
    assert np.abs(r.velocity[..., 0]).max() <= EPUCK.max_speed * (1 + 1e-9)


def test_policies_differ_where_limits_bind():
    d = experiment(duration=6.0, sample_period=0.04)
    d["defaults"] = epuck_defaults(d, "epuck")
    runs = {p: run(dict(d, actuation={"saturation": p})) for p in ("scale", "clip", "turn_first")}
    assert not np.array_equal(runs["scale"].pose, runs["clip"].pose)
    assert not np.array_equal(runs["scale"].pose, runs["turn_first"].pose)


def test_latency_holds_the_robots_until_the_first_frame_arrives():
    d = experiment(duration=3.0, sample_period=0.04, output_step=0.01,
                   sensing={"latency": 0.13}, actuation={"latency": 0.05})
    r = run(d)
    first = 0.16 + 0.05  # first frame at 0 arrives at 0.13, used at the control step 0.16, applied 0.05 later
    before = r.t < first - 1e-9
    assert np.all(r.velocity[before] == 0.0)
    assert np.all(r.pose[before] == r.pose[0])
    assert np.all(np.abs(r.velocity[np.searchsorted(r.t, first)]).sum(axis=-1) > 0)


def test_dropped_frames_and_lost_commands_are_counted_at_their_rates():
    d = experiment(duration=10.0, sample_period=0.02, sensing={"drop": 0.3}, actuation={"loss": 0.2})
    r = run(d)
    info = r.info
    assert info["frames"] == info["commands"] == 3 * 501
    assert info["frames_dropped"] / info["frames"] == pytest.approx(0.3, abs=0.04)
    assert info["commands_lost"] / info["commands"] == pytest.approx(0.2, abs=0.04)
    assert np.all(np.isfinite(formation_index(r)))


def test_camera_noise_sets_a_floor_under_the_index():
    d = experiment(duration=30.0, sample_period=0.04)
    d["perturbations"] = []
    clean = formation_index(run(d))
    noisy = formation_index(run(dict(d, sensing={"position_std": 0.003, "heading_std": 0.02})))
    late = slice(-50, None)  # the last 5 s
    assert clean[late].mean() < 1e-5
    assert noisy[late].mean() > 10 * clean[late].mean()


def test_a_sampled_result_saves_loads_and_exports(tmp_path):
    d = experiment(duration=3.0, sample_period=0.04, **LAB)
    d["defaults"] = epuck_defaults(d, "epuck")
    r = run(d)
    r.save(tmp_path / "r.nc")
    back = load_result(tmp_path / "r.nc")
    assert np.array_equal(back.pose, r.pose) and back.info["loop"] == "sampled"
    r.write_csv(tmp_path)
    assert (tmp_path / "trajectory.csv").read_text().startswith("t,robot,x,y,theta,v,omega,xe,ye,thetae")
    assert tracking_error_norm(r).shape == (r.n_t, 3)


# ------------------------------------------------------------------------------- model mismatch (36)
def _aligned_dynamic(duration: float) -> dict:
    from vsform.studies.experiment import aligned_dynamic_scenario

    return aligned_dynamic_scenario(paper.section5(True), 0.16, 9.8e-5, (15.0, 15.0, 15.0), duration).to_dict()


def test_dynamic_law_with_the_plant_of_its_model_is_the_core_loop():
    d = _aligned_dynamic(4.0)
    ig = d["integrator"]
    interpreted = SolverOptions(ig["method"], ig["rtol"], ig["atol"], compiled=False)
    core = simulate(scenario_from_dict(d, "test"), options=interpreted)
    same = run(dict(d, plant={"mass": 0.16, "inertia": 9.8e-5}))
    assert same.info["loop"] == "continuous"
    assert np.array_equal(core.pose, same.pose)  # System.evaluate either way: the same numbers
    np.testing.assert_allclose(run(d).pose, same.pose, atol=1e-8)  # the compiled core loop
    assert tracking_error_norm(core).max() < 1e-7  # started on the trajectory, it stays there


def test_dynamic_law_on_a_mismatched_plant_measured_effect():
    """Eq. (36) with m, J of the model on a plant with rho m, rho J: (33) gets the disturbance
    (rho - 1) (dv_bar/dt, domega_bar/dt) and rho-scaled gains, so from an aligned start the errors grow
    from 0 to a level roughly proportional to |rho - 1|; inertia errors dominate on this trajectory."""
    d = _aligned_dynamic(8.0)
    err = {}
    for key, plant in {"both-1.25": {"mass": 0.2, "inertia": 1.225e-4}, "both-1.5": {"mass": 0.24, "inertia": 1.47e-4},
                       "mass-1.5": {"mass": 0.24}, "inertia-1.5": {"inertia": 1.47e-4}}.items():
        err[key] = float(tracking_error_norm(run(dict(d, plant=plant))).max())
    assert err["both-1.25"] > 1e-4
    assert 1.5 < err["both-1.5"] / err["both-1.25"] < 2.5
    assert err["inertia-1.5"] > 5 * err["mass-1.5"]


# ------------------------------------------------------------------------------------- schema
@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"defaults": {"profile": "epuck"}}, "sample_period: required"),
        ({"sensing": {"position_std": 0.01}}, "sample_period: required"),
        ({"sample_period": 0.04, "defaults": {"profile": "epuk"}}, "did you mean 'epuck'"),
        ({"sample_period": 0.04, "plant": "bullet"},
         "plant.type: no plant is registered as 'bullet'; known: ideal, mujoco"),
        ({"plant": {"mass": 2.0}}, "the ideal kinematic plant (10) has no mass"),
        ({"law": "dynamic", "plant": {"mass": [1.0, 2.0]}}, "plant.mass: expected one value per robot (3); got 2"),
        ({"sample_period": 0.04, "plant": "mujoco"}, "have none"),
        ({"sample_period": 0.04, "sensing": {"drop": 1.0}}, "sensing.drop"),
        ({"sample_period": 0.04, "actuation": {"saturation": "nearest"}}, "actuation.saturation"),
        ({"sample_period": 0.04, "sensing": {"laetncy": 0.1}}, "did you mean 'latency'"),
        ({"sample_period": 100.0}, "sample_period: expected at most the duration"),
    ],
)
def test_bad_realistic_keys_are_scenario_errors_naming_the_field(change, message):
    d = experiment(duration=12.0)
    for key, value in change.items():
        d[key] = dict(d[key], **value) if key == "defaults" else value
    with pytest.raises(ScenarioError) as exc:
        scenario_from_dict(d, "my.yaml")
    assert message in str(exc.value)
    assert str(exc.value).startswith("my.yaml")


def test_realistic_keys_are_in_the_resolved_scenario_with_defaults():
    sc = scenario_from_dict(experiment(), "test")
    d = sc.to_dict()
    assert d["sample_period"] is None and d["sensing"] is None and d["plant"]["type"] == "ideal"
    assert math.isclose(d["plant"]["timestep"], 0.001)


# ------------------------------------------------------------------------------ the Section-5 study
def test_mismatch_study_rows():
    from vsform.studies.experiment import mismatch_study

    rows = mismatch_study(None, ratios=(1.0, 1.5), alone=(1.5,), duration=4.0)
    assert set(rows) == {"both-1", "both-1.5", "mass-1.5", "inertia-1.5"}
    assert rows["both-1"]["max_tracking_error_m"] < 1e-7
    assert rows["both-1.5"]["max_tracking_error_m"] > 100 * rows["both-1"]["max_tracking_error_m"]


@pytest.mark.slow
def test_experiment_study_writes_figures_table_and_claims(tmp_path):
    import json

    import yaml

    from vsform.studies.experiment import PLANTS, run_experiment

    rep = run_experiment(tmp_path, mismatch=False)
    data = json.loads((tmp_path / "experiment.json").read_text())
    plants = [p for p in PLANTS if f"{p}-coupled" in rep.rows]
    assert set(data["rows"]) == {f"{p}-{g}" for p in plants for g in ("uncoupled", "coupled")}
    for name in ("fig12-epuck-paths.png", "fig13-epuck-index.png", "experiment.md"):
        assert (tmp_path / name).stat().st_size > 1000
    # the ideal rows are the paper's experiment cases
    ideal = simulate(paper.section5(True))
    assert rep.rows["ideal-coupled"]["I_peak"] == pytest.approx(formation_index(ideal)[ideal.t >= 30].max())
    assert rep.rows["ideal-coupled"]["rms_distance_from_ideal_m"] == 0.0
    # realistic runs pay for noise with a floor under I, and each reproduces from its scenario.yaml
    assert rep.rows["sampled-coupled"]["I_final"] > 10 * rep.rows["ideal-coupled"]["I_final"]
    sc = scenario_from_dict(yaml.safe_load((tmp_path / "sampled-coupled" / "scenario.yaml").read_text()), "x")
    assert np.array_equal(simulate(sc).pose, load_result(tmp_path / "sampled-coupled" / "result.nc").pose)
    assert len(rep.claims) >= 3 * len(plants) and rep.conclusions


def test_dynamic_plant_holds_a_wheel_at_its_speed_limit():
    """Constant force from rest on a straight line: v = a t until the wheels reach r * limit, then v
    stays there exactly (the torque beyond is cut); a turn-only torque likewise caps omega."""
    from vsform.sim.sampled import IdealDynamicPlant

    wheels = WheelModel.from_profiles([EPUCK, EPUCK])
    plant = IdealDynamicPlant(np.zeros((2, 5)), np.array([0.2, 0.2]), np.array([1e-4, 1e-4]), wheels)
    v_max = EPUCK.wheel_radius * EPUCK.max_wheel_speed
    turn_max = 2.0 * v_max / EPUCK.axle_length
    plant.apply(np.array([[0.1, 0.0], [0.0, 1e-3]]), np.zeros((2, 2)), np.array([True, True]))
    plant.advance(0.0, 0.1)  # a = 0.5 m/s^2: v = 0.05 m/s, below the limit
    assert plant.state()[0, 3] == pytest.approx(0.05, rel=1e-12) and plant.speed_limited == 0
    plant.advance(0.1, 1.0)
    x = plant.state()
    assert x[0, 3] == pytest.approx(v_max, rel=1e-12) and x[0, 4] == pytest.approx(0.0, abs=1e-15)
    t_hit = v_max / 0.5
    assert x[0, 0] == pytest.approx(0.5 * 0.5 * t_hit**2 + v_max * (1.0 - t_hit), rel=1e-9)
    assert x[1, 4] == pytest.approx(turn_max, rel=1e-12) and abs(x[1, 3]) < 1e-15
    assert plant.speed_limited == 4  # both wheels of both robots


def test_the_dynamic_law_on_an_epuck_respects_its_wheel_speed_limit():
    d = paper.scenario("experiment-coupled").to_dict()
    d.update(law="dynamic", sample_period=0.04, duration=12.0)
    d["defaults"]["profile"] = "epuck"
    d["perturbations"] = [{"time": 6.0, "robot": 2, "displacement": [0.225, 0.39]}]
    r = simulate(scenario_from_dict(d, "dynamic e-puck"))
    right, left = wheel_speeds(r.velocity[..., 0], r.velocity[..., 1], np.full(3, EPUCK.wheel_radius),
                               np.full(3, EPUCK.axle_length))
    assert np.abs(np.stack([right, left])).max() <= EPUCK.max_wheel_speed * (1 + 1e-9)
    assert r.info["wheel_speed_limited"] > 0  # the push makes the wheels hit their limit
