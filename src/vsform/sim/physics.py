"""A physics-engine plant: differential-drive robots in MuJoCo (optional extra ``vsform[physics]``).

Each robot is built from its :class:`~vsform.config.profiles.RobotProfile`: a free body (the chassis, its
mass and vertical inertia set so that the whole robot has the profile's -- or ``plant.mass`` /
``plant.inertia`` -- values), two wheels on hinge joints at +-L/2 on the axle, and two frictionless
casters (front and rear, clear of the floor by 2.5 % of the wheel radius, so that the wheels carry the
weight and a caster touches down only when the body pitches) on a plane with Coulomb friction
``plant.friction``. A wheel touches the floor at one point, as a thin tyre does (its contact geometry
is a sphere of the wheel radius); each wheel joint carries the profile's reflected motor and gearbox
inertia (``wheel_armature``). The kinematic law drives the wheels like steppers: integrated-velocity
servos (the wheel follows the integral of the commanded speed; critically damped, natural frequency
1 / ``plant.wheel_time_constant``; torque within ``max_wheel_torque`` when the profile has one); the
dynamic law (36) drives them with torque motors, and the robot then obeys (29) with the effective mass
and inertia of :func:`effective_mass_inertia` (the wheels' spin adds to both). Torques far above what
friction passes make the wheels spin up and the physics unstable: that is reported as a
:class:`~vsform.errors.SimulationError`, never silently reset. Robots collide with the floor only,
not with each other (the laws have no collision avoidance, and neither has the ideal plant).

Only physics is computed: no rendering, no OpenGL context, no display. ``MUJOCO_GL`` defaults to
``egl`` so that anything that does render later stays headless; no system package is needed for
physics-only use.

Event times of the loop are snapped to the physics time step ``plant.timestep`` (default 1 ms).
"""

from __future__ import annotations

import math
import os
import platform
from collections.abc import Sequence
from typing import Any

import numpy as np

from vsform.config.profiles import RobotProfile
from vsform.config.realistic import Plant
from vsform.errors import ScenarioError, SimulationError
from vsform.sim.drive import body_force, body_velocity, wheel_speeds

#: The MuJoCo contact softness: time constant (a multiple of the step) and damping ratio.
_SOLREF_STEPS = 2.0
_CASTER_RADIUS_FRACTION = 0.15  # of the body radius
_CASTER_GAP_FRACTION = 0.025  # of the wheel radius


def import_mujoco() -> Any:
    """Import MuJoCo headless (``MUJOCO_GL=egl`` unless set), or explain how to install it.

    Raises
    ------
    ScenarioError
        If the ``physics`` extra is not installed.
    """
    if platform.system() == "Linux":
        os.environ.setdefault("MUJOCO_GL", "egl")
    try:
        import mujoco  # the optional extra [physics], imported only when a MuJoCo plant is built
    except ImportError as exc:
        raise ScenarioError(
            f"plant: mujoco needs the MuJoCo physics engine: pip install 'vsform[physics]' ({exc})"
        ) from None
    return mujoco


def _f(x: float) -> str:
    return f"{x:.17g}"


def robot_mjcf(
    profiles: Sequence[RobotProfile],
    poses: np.ndarray,
    plant: Plant,
    law: str,
    mass: np.ndarray,
    inertia: np.ndarray,
) -> str:
    """MJCF (MuJoCo's XML) of the robots on a plane, robot i at ``poses[i]`` = (x, y, theta).

    Parameters
    ----------
    profiles : one profile per robot
    poses : (N, 3) initial poses
    plant : the ``plant`` settings (time step, friction, servo time constant)
    law : ``"kinematic"`` (wheel velocity servos) or ``"dynamic"`` (wheel torque motors)
    mass, inertia : (N,) the whole robot's true mass [kg] and vertical inertia [kg m^2]

    Raises
    ------
    ScenarioError
        If the wheels alone are heavier than the robot, or their inertia exceeds the robot's.
    """
    dt = plant.timestep
    mu = plant.friction
    solref = f'solref="{_f(_SOLREF_STEPS * dt)} 1"'
    parts = [
        '<mujoco model="vsform">',
        f'  <option timestep="{_f(dt)}" integrator="implicitfast" gravity="0 0 -9.81"/>',
        "  <worldbody>",
        f'    <geom name="floor" type="plane" size="0 0 1" friction="{_f(mu)} 0.001 0.0001" '
        f'contype="1" conaffinity="1" {solref}/>',
    ]
    actuators = []
    for i, (p, pose) in enumerate(zip(profiles, poses, strict=True)):
        r, L = p.wheel_radius, p.axle_length
        R, h = p.resolved_body_radius(), p.resolved_body_height()
        mw, ww, arm = p.resolved_wheel_mass(), p.resolved_wheel_width(), p.resolved_wheel_armature()
        i_axial = 0.5 * mw * r * r
        i_diam = mw * (3.0 * r * r + ww * ww) / 12.0
        m_c = float(mass[i]) - 2.0 * mw
        izz_c = float(inertia[i]) - 2.0 * (i_diam + mw * (0.5 * L) ** 2)
        if m_c <= 0 or izz_c <= 0:
            raise ScenarioError(
                f"robots[{i + 1}].profile: the two wheels ({mw:g} kg each at +-{L / 2:g} m) are heavier or have "
                f"more inertia than the whole robot (mass {float(mass[i]):g} kg, inertia {float(inertia[i]):g} "
                "kg m^2); lower wheel_mass or raise mass/inertia"
            )
        ixy_c = max(m_c * (3.0 * R * R + h * h) / 12.0, 0.5 * izz_c * (1.0 + 1e-9))
        zc = 0.5 * h + 0.2 * r
        rc = _CASTER_RADIUS_FRACTION * R
        # the casters clear the floor by a little: the wheels carry the weight (and so can pass their
        # torque), a caster touches down only when the body pitches
        gap = _CASTER_GAP_FRACTION * r
        xc = R - rc
        x, y, th = (float(v) for v in pose[:3])
        name = f"r{i + 1}"
        parts += [
            f'    <body name="{name}" pos="{_f(x)} {_f(y)} 0" '
            f'quat="{_f(math.cos(th / 2))} 0 0 {_f(math.sin(th / 2))}">',
            f'      <freejoint name="{name}_root"/>',
            f'      <inertial pos="0 0 {_f(zc)}" mass="{_f(m_c)}" diaginertia="{_f(ixy_c)} {_f(ixy_c)} {_f(izz_c)}"/>',
            f'      <geom name="{name}_chassis" type="cylinder" size="{_f(R)} {_f(h / 2)}" pos="0 0 {_f(zc)}" '
            'contype="0" conaffinity="0" rgba=".6 .6 .7 1"/>',
        ]
        for side, xs in (("front", xc), ("rear", -xc)):
            parts.append(
                f'      <geom name="{name}_caster_{side}" type="sphere" size="{_f(rc)}" '
                f'pos="{_f(xs)} 0 {_f(rc + gap)}" '
                f'condim="1" priority="1" contype="1" conaffinity="0" {solref}/>'
            )
        for side, ys in (("right", -0.5 * L), ("left", 0.5 * L)):
            parts += [
                f'      <body name="{name}_{side}" pos="0 {_f(ys)} {_f(r)}">',
                f'        <joint name="{name}_{side}" type="hinge" axis="0 1 0" armature="{_f(arm)}"/>',
                f'        <inertial pos="0 0 0" mass="{_f(mw)}" '
                f'diaginertia="{_f(i_diam)} {_f(i_axial)} {_f(i_diam)}"/>',
                # contact of a thin tyre: a sphere of the wheel radius touches the floor at one point
                # (a cylinder's two rim contacts scrub when turning and make the robot turn ~20 % slow)
                f'        <geom type="sphere" size="{_f(r)}" condim="3" '
                f'friction="{_f(mu)} 0.001 0.0001" contype="1" conaffinity="0" {solref}/>',
                "      </body>",
            ]
            limit = (f'forcelimited="true" forcerange="{_f(-p.max_wheel_torque)} {_f(p.max_wheel_torque)}"'
                     if p.max_wheel_torque is not None else 'forcelimited="false"')
            if law == "kinematic":
                # A stepper follows its step train: an integrated-velocity servo (the reference angle is
                # the integral of the commanded speed), critically damped, natural frequency 1/tau.
                i_eff = i_axial + arm + 0.5 * float(mass[i]) * r * r
                wn = 1.0 / plant.wheel_time_constant
                kp, kv = i_eff * wn * wn, 2.0 * i_eff * wn
                actuators.append(
                    f'    <intvelocity name="{name}_{side}" joint="{name}_{side}" kp="{_f(kp)}" kv="{_f(kv)}" '
                    f'actrange="-1e12 1e12" {limit}/>'
                )
            else:
                actuators.append(
                    f'    <motor name="{name}_{side}" joint="{name}_{side}" gear="1" ctrllimited="false" {limit}/>'
                )
        parts.append("    </body>")
    parts += ["  </worldbody>", "  <actuator>", *actuators, "  </actuator>", "</mujoco>"]
    return "\n".join(parts) + "\n"


def effective_mass_inertia(profile: RobotProfile, mass: float, inertia: float) -> tuple[float, float]:
    """Mass and inertia with which the MuJoCo robot obeys (29) under wheel torques.

    The wheels' spin (their axial inertia plus the reflected motor ``wheel_armature``, I_w each) adds
    2 I_w / r^2 to the mass and 2 I_w (L/2)^2 / r^2 to the inertia: F = (T_R + T_L)/r accelerates
    m + 2 I_w / r^2, tau = (T_R - T_L) L/(2r) turns J + I_w L^2 / (2 r^2).

    Parameters
    ----------
    profile : the robot's profile; mass, inertia : the whole robot's [kg], [kg m^2]
    """
    r, L = profile.wheel_radius, profile.axle_length
    i_w = 0.5 * profile.resolved_wheel_mass() * r * r + profile.resolved_wheel_armature()
    return mass + 2.0 * i_w / (r * r), inertia + 2.0 * i_w * (0.5 * L) ** 2 / (r * r)


def _yaw(q: np.ndarray) -> np.ndarray:
    """Heading of unit quaternions (w, x, y, z), (N, 4) -> (N,), in (-pi, pi]."""
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    return np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


class MujocoPlant:
    """N differential-drive robots in MuJoCo, with the plant interface of :mod:`vsform.sim.sampled`.

    Parameters
    ----------
    profiles : one profile per robot
    initial : (N, 3) poses, or (N, 5) poses and (v, omega) (dynamic law)
    plant : ``plant`` settings
    law : ``"kinematic"``: inputs are wheel speeds [rad/s] to velocity servos; ``"dynamic"``: wheel
        torques [N m] to motors
    mass, inertia : (N,) true mass and vertical inertia of each whole robot

    Notes
    -----
    Before t = 0 the robots settle on the floor for 0.1 s with the wheels held, then their x, y and
    heading are reset to ``initial`` exactly. Headings are unwrapped (continuous), read at least every
    0.05 s of simulated time.
    """

    settle_time = 0.1
    max_chunk = 0.05
    slip_chunk = 0.002  # [s] how often a torque-limited stepper's reference is kept within its slip

    def __init__(
        self,
        profiles: Sequence[RobotProfile],
        initial: np.ndarray,
        plant: Plant,
        law: str,
        mass: np.ndarray,
        inertia: np.ndarray,
    ) -> None:
        mujoco = import_mujoco()
        self._mj = mujoco
        self.law = law
        self.n = len(profiles)
        initial = np.asarray(initial, dtype=float)
        self.xml = robot_mjcf(profiles, initial[:, :3], plant, law, np.asarray(mass), np.asarray(inertia))
        self.model = mujoco.MjModel.from_xml_string(self.xml)
        self.data = mujoco.MjData(self.model)
        self.dt = float(self.model.opt.timestep)
        self._r = np.array([p.wheel_radius for p in profiles])
        self._L = np.array([p.axle_length for p in profiles])
        self._qadr = np.array([self.model.jnt_qposadr[mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT,
                                                                       f"r{i + 1}_root")] for i in range(self.n)])
        self._vadr = np.array([self.model.jnt_dofadr[mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT,
                                                                      f"r{i + 1}_root")] for i in range(self.n)])
        self._wheel_vadr = np.array(
            [[self.model.jnt_dofadr[mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, f"r{i + 1}_{s}")]
              for s in ("right", "left")] for i in range(self.n)]
        )
        self._wheel_qadr = np.array(
            [[self.model.jnt_qposadr[mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, f"r{i + 1}_{s}")]
              for s in ("right", "left")] for i in range(self.n)]
        )
        self._root_bodies = np.array(
            [mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, f"r{i + 1}") for i in range(self.n)]
        )
        self._ctrl = np.zeros((self.n, 2))
        self.warnings: list[str] = []
        self._body = np.zeros((self.n, 2))
        mujoco.mj_forward(self.model, self.data)
        mujoco.mj_step(self.model, self.data, nstep=max(1, round(self.settle_time / self.dt)))
        self._theta = initial[:, 2].copy()
        for i in range(self.n):
            self._set_planar(i, initial[i, 0], initial[i, 1], initial[i, 2])
        self.data.qvel[:] = 0.0
        if initial.shape[1] >= 5:
            self._set_velocity(initial[:, 3], initial[:, 4])
        if self.data.act.size:  # the servos' reference angles start where the wheels are
            self.data.act[:] = self.data.qpos[self._wheel_qadr].ravel()
        # A stepper whose torque limit binds loses steps: its step train (the servo's reference angle)
        # cannot lead the rotor by more than about two steps beyond the servo's own steady lag at the
        # commanded speed (2 |w| / wn for this critically damped servo). Without this the reference winds
        # up and the wheel later races past its top speed to catch up. Only with a torque limit.
        lag = [2.0 * (p.wheel_step if p.wheel_step is not None else 0.01) for p in profiles]
        self._slip = np.array([[g, g] for g in lag]).ravel() if law == "kinematic" and any(
            p.max_wheel_torque is not None for p in profiles) else None
        self._wn = 1.0 / plant.wheel_time_constant
        self._slip_mask = np.array([[p.max_wheel_torque is not None] * 2 for p in profiles]).ravel()
        self.lost_steps = 0
        self.data.time = 0.0
        mujoco.mj_forward(self.model, self.data)
        self._steps = 0

    # -- helpers
    def _quat(self, i: int) -> np.ndarray:
        a = self._qadr[i]
        return self.data.qpos[a + 3:a + 7]

    def _rotation(self, i: int) -> np.ndarray:
        mat = np.empty(9)
        self._mj.mju_quat2Mat(mat, np.array(self._quat(i)))
        return mat.reshape(3, 3)

    def _axle_offset(self, i: int) -> np.ndarray:
        """World vector from the body origin (the floor point under the axle when upright) to the axle's
        midpoint: the robot's position is that midpoint, which a pitch about the axle does not move."""
        return self._r[i] * self._rotation(i)[:, 2]

    def _set_planar(self, i: int, x: float, y: float, theta: float) -> None:
        """Put robot i's axle midpoint over (x, y) with heading theta, keeping its height, roll and pitch."""
        a = self._qadr[i]
        q = np.array(self._quat(i))
        dyaw = theta - float(_yaw(q[None])[0])
        rot = np.array([math.cos(dyaw / 2), 0.0, 0.0, math.sin(dyaw / 2)])
        out = np.empty(4)
        self._mj.mju_mulQuat(out, rot, q)
        self.data.qpos[a + 3:a + 7] = out / np.linalg.norm(out)
        off = self._axle_offset(i)
        self.data.qpos[a:a + 2] = (x - off[0], y - off[1])

    def _set_velocity(self, v: np.ndarray, omega: np.ndarray) -> None:
        th = self._theta
        for i in range(self.n):
            b = self._vadr[i]
            self.data.qvel[b:b + 3] = (v[i] * math.cos(th[i]), v[i] * math.sin(th[i]), 0.0)
            self.data.qvel[b + 3:b + 6] = (0.0, 0.0, omega[i])
        right, left = wheel_speeds(v, omega, self._r, self._L)
        self.data.qvel[self._wheel_vadr[:, 0]] = right
        self.data.qvel[self._wheel_vadr[:, 1]] = left

    def _read_heading(self) -> None:
        q = np.stack([self._quat(i) for i in range(self.n)])
        yaw = _yaw(q)
        self._theta = self._theta + np.angle(np.exp(1j * (yaw - self._theta)))

    # -- the plant interface
    def state(self) -> np.ndarray:
        """True state (N, 3) (x, y, theta) of the axle midpoints or, dynamic law, (N, 5) with (v, omega)."""
        xy = np.stack([self.data.qpos[a:a + 2] + self._axle_offset(i)[:2] for i, a in enumerate(self._qadr)])
        pose = np.column_stack([xy, self._theta])
        if self.law == "dynamic":
            return np.column_stack([pose, self.velocity()])
        return pose

    def velocity(self) -> np.ndarray:
        """(v, omega) of each body (N, 2): forward speed of the axle midpoint, vertical turn rate."""
        out = np.empty((self.n, 2))
        for i in range(self.n):
            b = self._vadr[i]
            mat = self._rotation(i)
            spin = mat @ self.data.qvel[b + 3:b + 6]  # world frame
            lin = self.data.qvel[b:b + 3] + np.cross(spin, self._r[i] * mat[:, 2])
            heading = mat[:2, 0] / np.linalg.norm(mat[:2, 0])
            out[i, 0] = lin[0] * heading[0] + lin[1] * heading[1]
            out[i, 1] = spin[2]
        return out

    def wheel_speeds(self) -> np.ndarray:
        """Actual wheel speeds (N, 2) (right, left) [rad/s]."""
        return np.column_stack([self.data.qvel[self._wheel_vadr[:, 0]], self.data.qvel[self._wheel_vadr[:, 1]]])

    def applied(self) -> np.ndarray:
        """The held input as body quantities: (v, omega) commanded (kinematic) or (F, tau) (dynamic)."""
        if self.law == "dynamic":
            f, t = body_force(self._ctrl[:, 0], self._ctrl[:, 1], self._r, self._L)
        else:
            f, t = body_velocity(self._ctrl[:, 0], self._ctrl[:, 1], self._r, self._L)
        return np.column_stack([f, t])

    def apply(self, body: np.ndarray, wheels: np.ndarray, mask: np.ndarray) -> None:
        """Hold new wheel commands (N, 2) (right, left) for the robots in ``mask``."""
        self._ctrl[mask] = wheels[mask]
        self.data.ctrl[:] = self._ctrl.ravel()

    def advance(self, t0: float, t1: float) -> None:
        """Step the physics up to the time step nearest to t1."""
        target = round(t1 / self.dt)
        chunk = max(1, int((self.max_chunk if self._slip is None else self.slip_chunk) / self.dt))
        bad = self._mj.mjtWarning.mjWARN_BADQACC
        while self._steps < target:
            n = min(chunk, target - self._steps)
            previous = self._mj.get_mju_user_warning()
            self._mj.set_mju_user_warning(self.warnings.append)  # not MuJoCo's MUJOCO_LOG.TXT in the cwd
            try:
                self._mj.mj_step(self.model, self.data, nstep=n)
            finally:
                self._mj.set_mju_user_warning(previous)
            self._steps += n
            if self._slip is not None:
                q = self.data.qpos[self._wheel_qadr].ravel()
                slip = self._slip + 2.0 * np.abs(self._ctrl.ravel()) / self._wn
                ahead = np.abs(self.data.act - q) > slip
                slipped = ahead & self._slip_mask
                if slipped.any():
                    self.lost_steps += int(slipped.sum())
                    self.data.act[slipped] = np.clip(self.data.act, q - slip, q + slip)[slipped]
            if self.data.warning[bad].number > 0:  # MuJoCo reset the state: the run is lost
                t = self._steps * self.dt
                robot = self._robot_of_dof(int(self.data.warning[bad].lastinfo))
                raise SimulationError(
                    f"the MuJoCo plant became unstable by t = {t:g} s (robot {robot}): wheel torques far above what "
                    "friction can pass make the wheels spin up; limit them (profile max_wheel_torque) or lower the "
                    "gains", time=t, robot=robot,
                )
            self._read_heading()

    def _robot_of_dof(self, dof: int) -> int:
        """1-based robot owning degree of freedom ``dof``."""
        body = int(self.model.dof_bodyid[min(max(dof, 0), self.model.nv - 1)])
        root = int(self.model.body_rootid[body])
        return int(np.searchsorted(self._root_bodies, root)) + 1

    def jump(self, robot: int, delta: tuple[float, float, float]) -> None:
        """Move robot ``robot`` by (dx, dy, dtheta), turning its velocity with it."""
        a, b = self._qadr[robot], self._vadr[robot]
        x, y = self.data.qpos[a:a + 2] + self._axle_offset(robot)[:2]
        theta = self._theta[robot] + delta[2]
        self._set_planar(robot, x + delta[0], y + delta[1], theta)
        c, s = math.cos(delta[2]), math.sin(delta[2])
        vx, vy = self.data.qvel[b:b + 2]
        self.data.qvel[b:b + 2] = (c * vx - s * vy, s * vx + c * vy)
        self._theta[robot] = theta
        self._mj.mj_forward(self.model, self.data)
