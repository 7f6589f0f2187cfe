"""Robot profiles: the physical differential-drive robot behind a unicycle of the paper.

A profile gives what the laws (16)/(36) do not know about a real robot: wheel radius and axle length
(the map between (v, omega) and wheel speeds), per-wheel speed and torque limits, the stepper
resolution, and mass, inertia and body size (for the physics-engine plant, :mod:`vsform.sim.physics`).

The built-in ``epuck`` profile is the e-puck of the paper's Section 5 (Mondada and Bonani 2007), from
public specifications: wheel diameter 41 mm, axle (wheel separation) 53 mm, stepper motors with 1000
steps per wheel revolution, at most 1000 steps/s (2 pi rad/s, 0.129 m/s at the wheel rim), body
diameter 70 mm, height about 50 mm, mass 0.15-0.2 kg (we take 0.16 kg). The moment of inertia about
the vertical axis is not published: we take that of a uniform disc of the body's radius,
J = m R^2 / 2 = 9.8e-5 kg m^2. The wheel mass and width (5 g, 4 mm) and the motor and 50:1 gearbox
inertia reflected to each wheel axle (2e-5 kg m^2; a small stepper rotor of 1e-8 to 1e-7 kg m^2 reflects
2.5e-5 to 2.5e-4 through 50:1) are guesses that only the physics plant uses; with them the MuJoCo
e-puck's effective mass and inertia for (29) are 0.26 kg and 1.7e-4 kg m^2 (see
:func:`vsform.sim.physics.effective_mass_inertia`). No published stall torque is used: ``max_wheel_torque``
is unset.

In a scenario a profile is given by name (``profile: epuck``), by name with changes
(``profile: {base: epuck, max_wheel_speed: 3.0}``), or in full (``profile: {wheel_radius: 0.03,
axle_length: 0.1, mass: 0.5, inertia: 0.002}``).
"""

from __future__ import annotations

import difflib
import math
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, model_validator


class RobotProfile(BaseModel):
    """A differential-drive robot: geometry, wheel limits, stepper resolution, mass and inertia. In a
    scenario: a built-in name (`profile: epuck`), a built-in with changes (`profile: {base: epuck,
    max_wheel_speed: 3.0}`: the key `base` names it, the other keys below replace its values), or a
    full profile with at least `wheel_radius` and `axle_length`.

    Wheel speeds are angular [rad/s]; forward wheel rotation moves the robot forward. Limits that are
    ``None`` do not bind. ``inertia`` is about the vertical axis through the midpoint of the axle.
    """

    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True, allow_inf_nan=False)

    name: str = Field("custom", description="name of the profile (for outputs)")
    wheel_radius: float = Field(gt=0, description="wheel radius r [m]")
    axle_length: float = Field(gt=0, description="distance between the two wheels' contact points L [m]")
    steps_per_revolution: int | None = Field(
        None, gt=0, description="stepper steps per wheel revolution (wheel speeds become integer steps/s); "
        "null: continuous wheel speeds",
    )
    max_wheel_speed: float | None = Field(None, gt=0, description="largest wheel speed |w| [rad/s]; null: no limit")
    max_wheel_torque: float | None = Field(
        None, gt=0, description="largest wheel torque [N m] (dynamic law; physics plant servos); null: no limit"
    )
    mass: float = Field(1.0, gt=0, description="mass of the whole robot [kg]")
    inertia: float = Field(1.0, gt=0, description="moment of inertia about the vertical axis [kg m^2]")
    body_radius: float | None = Field(None, gt=0, description="radius of the body [m] (default 0.66 L)")
    body_height: float | None = Field(None, gt=0, description="height of the body [m] (default 2 r)")
    wheel_mass: float | None = Field(None, gt=0, description="mass of one wheel [kg] (default 3 % of the mass)")
    wheel_width: float | None = Field(None, gt=0, description="width of a wheel [m] (default 0.1 L)")
    wheel_armature: float | None = Field(
        None, ge=0, description="inertia of motor and gearbox reflected to a wheel axle [kg m^2] (default 0.1 m r^2)"
    )

    @model_validator(mode="before")
    @classmethod
    def _from_name(cls, data: Any) -> Any:
        """Accept a built-in name, or a mapping with ``base: <name>`` and fields that change it."""
        if isinstance(data, str):
            return _builtin_data(data)
        if isinstance(data, dict) and "base" in data:
            base = _builtin_data(data["base"])
            rest = {k: v for k, v in data.items() if k != "base"}
            base.update(rest)
            if "name" not in rest:
                base["name"] = f"{base['name']}-modified" if rest else base["name"]
            return base
        return data

    @property
    def wheel_step(self) -> float | None:
        """Wheel-speed quantum of the stepper: one step/s in rad/s, 2 pi / steps_per_revolution."""
        return None if self.steps_per_revolution is None else 2.0 * math.pi / self.steps_per_revolution

    @property
    def max_speed(self) -> float | None:
        """Top forward speed r * max_wheel_speed [m/s] (both wheels at the limit)."""
        return None if self.max_wheel_speed is None else self.wheel_radius * self.max_wheel_speed

    @property
    def max_turn_rate(self) -> float | None:
        """Top turn rate 2 r max_wheel_speed / L [rad/s] (wheels at opposite limits)."""
        if self.max_wheel_speed is None:
            return None
        return 2.0 * self.wheel_radius * self.max_wheel_speed / self.axle_length

    def resolved_body_radius(self) -> float:
        return self.body_radius if self.body_radius is not None else 0.66 * self.axle_length

    def resolved_body_height(self) -> float:
        return self.body_height if self.body_height is not None else 2.0 * self.wheel_radius

    def resolved_wheel_mass(self) -> float:
        return self.wheel_mass if self.wheel_mass is not None else 0.03 * self.mass

    def resolved_wheel_width(self) -> float:
        return self.wheel_width if self.wheel_width is not None else 0.1 * self.axle_length

    def resolved_wheel_armature(self) -> float:
        return self.wheel_armature if self.wheel_armature is not None else 0.1 * self.mass * self.wheel_radius**2


_EPUCK: dict[str, Any] = {
    "name": "epuck",
    "wheel_radius": 0.0205,
    "axle_length": 0.053,
    "steps_per_revolution": 1000,
    "max_wheel_speed": 2.0 * math.pi,  # 1000 steps/s
    "max_wheel_torque": None,
    "mass": 0.16,
    "inertia": 0.5 * 0.16 * 0.035**2,
    "body_radius": 0.035,
    "body_height": 0.05,
    "wheel_mass": 0.005,
    "wheel_width": 0.004,
    "wheel_armature": 2e-5,
}

#: Built-in profiles by name (plain data; :func:`profile` validates them).
BUILTIN: dict[str, dict[str, Any]] = {"epuck": _EPUCK}


def _builtin_data(name: Any) -> dict[str, Any]:
    if isinstance(name, str) and name in BUILTIN:
        return dict(BUILTIN[name])
    close = difflib.get_close_matches(str(name), list(BUILTIN), n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    raise ValueError(f"unknown robot profile {name!r}{hint}; built-in profiles: {', '.join(BUILTIN)}")


def profile(name: str) -> RobotProfile:
    """A built-in profile by name (``"epuck"``).

    Raises
    ------
    ValueError
        For an unknown name (with the nearest known one).
    """
    return RobotProfile.model_validate(name)


EPUCK = profile("epuck")
