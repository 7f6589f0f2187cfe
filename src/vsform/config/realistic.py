"""Scenario keys of the realistic loop: ``sample_period``, ``sensing``, ``actuation``, ``plant``.

These pydantic models are the schema; :mod:`vsform.sim.sampled` runs them. They import nothing of
the scenario module, so that :mod:`vsform.config.scenario` can use them as field types.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Literal

from pydantic import Field, model_validator

from vsform.config.model import Model

if TYPE_CHECKING:
    from vsform.config.scenario import Scenario

SaturationPolicy = Literal["scale", "clip", "turn_first"]


_Spec = Model


class Sensing(_Spec):
    """Localisation (an overhead camera): pose frames at a fixed period, noisy, late, sometimes lost.

    Frame j is taken at t = j * period from the true pose, with independent Gaussian noise on x, y
    (``position_std``) and on the heading (``heading_std``); it reaches the controller ``latency``
    seconds later, unless it is dropped (probability ``drop``, per robot and frame). The law always uses
    the last pose it received. The controller starts once a frame of *every* robot has arrived (it runs
    the law for all of them); until then every command is zero: wheels at rest (kinematic law) or no
    force (dynamic law: a robot with an initial velocity coasts).
    Headings are measured continuously (a camera's heading unwrapped frame to frame). With the dynamic
    law the velocity states (v, omega) come with the frame, exact (wheel odometry).
    """

    period: float | None = Field(None, gt=0, description="frame period [s] (default: sample_period)")
    position_std: float = Field(0.0, ge=0, description="standard deviation of the noise on x and on y [m]")
    heading_std: float = Field(0.0, ge=0, description="standard deviation of the noise on the heading [rad]")
    latency: float = Field(0.0, ge=0, description="delay from taking a frame to the controller receiving it [s]")
    drop: float = Field(0.0, ge=0, lt=1, description="probability that a robot's pose is missing from a frame")


class Actuation(_Spec):
    """Commands to the wheels: saturation policy, stepper quantisation, link latency and loss.

    The law's (v, omega) (kinematic) or (F, tau) (dynamic) become right/left wheel speeds or torques
    through the robot's profile. When a wheel would exceed its limit the ``saturation`` policy decides:

    - ``scale``: both wheels scaled by the same factor, so the curvature omega/v (and the ratio of the
      wheel speeds) is kept exactly -- up to the quantisation below, which rounds each wheel on its own
      (one step/s per wheel; at small turn rates this can change the curvature a lot); speed and turn
      rate shrink together;
    - ``clip``: each wheel clipped on its own; the curvature changes;
    - ``turn_first``: the turn rate omega (the wheel-speed difference) is kept and the forward speed v
      reduced, so the heading loop of (16) is unaffected while |omega| <= the profile's top turn rate;
      beyond it omega is clipped and v = 0.

    Quantisation (steppers): the wheel speed is rounded to the nearest integer number of steps/s, then
    kept within the limit. With the dynamic law the policy applies to the wheel *torques*
    (``max_wheel_torque``); the speed limit is the plant's: the ideal plant (29) gives a wheel at its
    ``max_wheel_speed`` no torque beyond it (``Result.info['wheel_speed_limited']`` counts those events),
    while the MuJoCo plant's torque motors have no speed cap (set ``max_wheel_torque``).
    A command is lost with probability ``loss`` (per robot and command; the robot
    keeps the last command it received) and applied ``latency`` seconds after it was computed.
    """

    saturation: SaturationPolicy = Field(
        "scale", description="rule when a wheel limit binds: scale | clip | turn_first"
    )
    quantise: bool = Field(True, description="round wheel speeds to integer steps/s when the profile has steps")
    latency: float = Field(0.0, ge=0, description="delay from computing a command to the wheels applying it [s]")
    loss: float = Field(0.0, ge=0, lt=1, description="probability that a command to a robot is lost")


class Plant(_Spec):
    """What the commands drive: the ideal model (10)/(29), or a MuJoCo robot (optional extra ``physics``).

    ``mass`` / ``inertia`` are the plant's true values, which may differ from the law's model values
    ``robots[].mass`` / ``inertia`` (Eq. (36) uses those). Ideal plant: default the law's values (a
    matched model). MuJoCo: default the robot profile's values. A number applies to every robot, a
    list gives one per robot. ``plant: mujoco`` is short for ``plant: {type: mujoco}``.
    """

    type: str = Field("ideal", description="ideal unicycle (10)/(29), mujoco physics, or the key of a registered "
                      "plant of your own (docs/extending.md)")
    parameters: dict[str, Any] = Field({}, description="a registered plant's parameters (keyword arguments of its "
                                       "factory)")
    mass: float | list[float] | None = Field(None, description="true mass of the robots [kg] (see above)")
    inertia: float | list[float] | None = Field(None, description="true inertia about the vertical axis [kg m^2]")
    timestep: float = Field(0.001, gt=0, le=0.01, description="mujoco: physics time step [s]")
    friction: float = Field(1.0, gt=0, description="mujoco: wheel-floor sliding friction coefficient [-]")
    wheel_time_constant: float = Field(
        0.01, gt=0, description="mujoco, kinematic law: 1/(natural frequency) of the wheels' stepper-like servos [s]"
    )

    @model_validator(mode="before")
    @classmethod
    def _from_name(cls, data: Any) -> Any:
        if isinstance(data, str):
            return {"type": data}
        return data

    @model_validator(mode="after")
    def _check_values(self) -> Plant:
        if self.type != "mujoco":  # no key without an effect: the MuJoCo plant's own settings
            for key in ("timestep", "friction", "wheel_time_constant"):
                if getattr(self, key) != type(self).model_fields[key].default:
                    raise ValueError(f"{key}: a setting of the mujoco plant; plant.type is {self.type!r}; got "
                                     f"{key}: {getattr(self, key)!r}")
        if self.type not in ("ideal", "mujoco"):
            for key in ("mass", "inertia"):
                if getattr(self, key) is not None:
                    raise ValueError(f"{key}: a registered plant ({self.type!r}) takes its values as parameters; got "
                                     f"{key}: {getattr(self, key)!r}")
        for key in ("mass", "inertia"):
            val = getattr(self, key)
            vals = val if isinstance(val, list) else [val] if val is not None else []
            if any(not (x > 0) for x in vals):
                raise ValueError(f"{key}: expected positive numbers; got {val!r}")
        return self

    def per_robot(self, key: Literal["mass", "inertia"], n_robots: int) -> list[float] | None:
        """``mass`` or ``inertia`` as one value per robot, or None when not given."""
        val = getattr(self, key)
        if val is None:
            return None
        return list(val) if isinstance(val, list) else [float(val)] * n_robots


def check_realistic(sc: Scenario) -> None:
    """Cross-field rules of the realistic keys (called by the Scenario validator).

    Raises
    ------
    ValueError
        With the field path and the rule.
    """
    n = len(sc.robots)
    profiles = [r.profile if r.profile is not None else sc.defaults.profile for r in sc.robots]
    needs_period = []
    if sc.sensing is not None:
        needs_period.append("sensing")
    if sc.actuation is not None:
        needs_period.append("actuation")
    if any(p is not None for p in profiles):
        needs_period.append("a robot profile")
    if sc.plant.type == "mujoco":
        needs_period.append("plant: mujoco")
    if needs_period and sc.sample_period is None:
        raise ValueError(
            f"sample_period: required when {', '.join(needs_period)} is given (the law runs every "
            "sample_period seconds); got none"
        )
    if sc.sample_period is not None and sc.sample_period > sc.duration:
        raise ValueError(f"sample_period: expected at most the duration {sc.duration:g} s; got {sc.sample_period:g}")
    for key, spec, what in (("sensing", sc.sensing, "no pose frame would reach the controller"),
                            ("actuation", sc.actuation, "no command would reach the wheels")):
        if spec is not None and spec.latency >= sc.duration:
            raise ValueError(f"{key}.latency: expected less than the duration {sc.duration:g} s ({what} within the "
                             f"run); got {spec.latency:g}")
    if sc.sensing is not None and sc.sensing.period is not None and sc.sensing.period > sc.duration:
        raise ValueError(f"sensing.period: expected at most the duration {sc.duration:g} s; got {sc.sensing.period:g}")
    for key in ("mass", "inertia"):
        val = getattr(sc.plant, key)
        if isinstance(val, list) and len(val) != n:
            raise ValueError(f"plant.{key}: expected one value per robot ({n}); got {len(val)}")
        if val is not None and sc.plant.type == "ideal" and sc.law == "kinematic":
            raise ValueError(
                f"plant.{key}: the ideal kinematic plant (10) has no {key}; use law: dynamic or plant: mujoco"
            )
    if sc.plant.type == "mujoco":
        missing = [k + 1 for k, p in enumerate(profiles) if p is None]
        if missing:
            raise ValueError(
                f"plant: mujoco builds each robot from its profile; robots {', '.join(map(str, missing))} have "
                "none (set defaults.profile, e.g. epuck, or robots[i].profile)"
            )
