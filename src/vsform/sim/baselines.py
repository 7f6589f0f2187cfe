"""Baselines to measure the mutual coupling against: tracking only, and a leader-follower law.

*Tracking only* is the paper's law with every coupling gain zero (``tracking_only: true``, the
single-robot tracking law of Panteley et al. (1998)): nothing is communicated, so a network cannot
hurt it, and a perturbed robot is not helped by anyone.

*Leader-follower* (``leader_follower: {...}``) is the separation-bearing ("l-psi") controller of

    J. P. Desai, J. P. Ostrowski, V. Kumar, "Modeling and control of formations of nonholonomic mobile
    robots", IEEE Transactions on Robotics and Automation 17(6), 905-908, 2001

(also Das et al., IEEE T-RA 18(5), 2002). Each follower F keeps an off-axis point
P_F = (x_F + d cos theta_F, y_F + d sin theta_F), at ``offset`` d ahead of its axle, at distance l and
bearing psi from its leader L: P_F - p_L = l (cos(theta_L + psi), sin(theta_L + psi)). With
gamma = theta_L + psi - theta_F the relative kinematics are (Desai et al. 2001)

    dl/dt   = v_F cos gamma + d omega_F sin gamma - v_L cos psi,
    dpsi/dt = (v_L sin psi - v_F sin gamma + d omega_F cos gamma) / l - omega_L,

and the law (their input-output linearisation, solved here as a rotation, which has no singularity at
cos gamma = 0)

    A = dl_d/dt + k_l (l_d - l) + v_L cos psi,
    B = l (dpsi_d/dt + k_psi (psi_d - psi) + omega_L) - v_L sin psi,
    v_F = A cos gamma - B sin gamma,   omega_F = (A sin gamma + B cos gamma) / d,

gives exactly dl/dt = dl_d/dt + k_l (l_d - l) and dpsi/dt = dpsi_d/dt + k_psi (psi_d - psi): l and psi
converge exponentially (rates k_l, k_psi), and the heading is the stable internal dynamics when the
formation moves forward. The set points l_d(t), psi_d(t) are those of the virtual structure's desired
motion (12)-(13): the follower's desired off-axis point seen from its leader's desired pose, with their
exact time derivatives, so that both approaches aim at the same formation (for a rigid shape on a
straight path l_d, psi_d are constant, Desai et al.'s setting). A leader (a robot with no leader of its
own) tracks its own desired trajectory with the tracking law (16), couplings zero.

The follower needs its leader's pose and velocity (v_L, omega_L). In the sampled loop they come in the
leader's messages over the link leader -> follower (:mod:`vsform.sim.network`: delay, loss, failures),
robots processed leaders first, so that with a perfect link a follower uses its leader's pose and input
of the same instant. ``predict: true`` dead-reckons the leader's pose over the message's age with the
unicycle closed form at its sent velocity. A follower whose leader is silent beyond ``network.timeout``
(or never heard) falls back on the tracking law (16) on its own desired trajectory, unless
``on_timeout: hold``, which keeps using the last message.

Only the kinematic law is offered (``law: kinematic``): the dynamic extension (36) needs the exact time
derivative of the law's output, which the leader's measured motion does not give.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import cast

import numpy as np

from vsform.build import build_system
from vsform.config.baselines import LeaderFollower
from vsform.config.resolve import leader_of, levels_of
from vsform.config.scenario import Scenario
from vsform.core.closed_loop import Evaluation, System
from vsform.core.formation import DesiredMotion
from vsform.core.graph import Links
from vsform.core.law import GainMatrices, coupled_sum_local, coupled_sums, kinematic_inputs
from vsform.core.tracking import tracking_error, tracking_error_rate
from vsform.core.unicycle import advance_kinematic, kinematic_unicycle
from vsform.record import record
from vsform.result import Result
from vsform.sim.integrate import SolverOptions, integrate
from vsform.sim.network import Channels, Deliveries
from vsform.timebase import output_grid


# ----------------------------------------------------------------------------------------------- the law
def _wrap(a: np.ndarray) -> np.ndarray:
    """Angle in [-pi, pi)."""
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def separation_bearing(leader_pose: np.ndarray, follower_pose: np.ndarray, offset: float) -> tuple[np.ndarray, ...]:
    """Separation l, bearing psi and the angle phi = theta_L + psi of the follower's off-axis point.

    Parameters
    ----------
    leader_pose, follower_pose : (..., 3) poses (x, y, theta)
    offset : d [m]

    Returns
    -------
    l, psi, phi : (...) [m, rad, rad]; psi in [-pi, pi)
    """
    th_f = follower_pose[..., 2]
    rx = follower_pose[..., 0] + offset * np.cos(th_f) - leader_pose[..., 0]
    ry = follower_pose[..., 1] + offset * np.sin(th_f) - leader_pose[..., 1]
    phi = np.arctan2(ry, rx)
    return np.hypot(rx, ry), _wrap(phi - leader_pose[..., 2]), phi


def desired_separation_bearing(
    d: DesiredMotion, leaders: np.ndarray, followers: np.ndarray, offset: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Set points l_d, psi_d of the followers and their exact time derivatives, from (12)-(13).

    The follower's desired off-axis point P_d = r_dF + d e(theta_dF) moves with
    dP_d/dt = v_dF e(theta_dF) + d omega_dF e_perp(theta_dF); with r = P_d - r_dL = l_d e(phi_d),
    dl_d/dt = (dr/dt) . e(phi_d), dphi_d/dt = (dr/dt) . e_perp(phi_d) / l_d, psi_d = phi_d - theta_dL,
    dpsi_d/dt = dphi_d/dt - omega_dL.

    Returns
    -------
    l_d, psi_d, dl_d, dpsi_d : (n_t, M) for the M followers ``followers`` of ``leaders``.
    """
    th_l, th_f = d.theta[..., leaders], d.theta[..., followers]
    pose_l = np.stack([d.x[..., leaders], d.y[..., leaders], th_l], axis=-1)
    pose_f = np.stack([d.x[..., followers], d.y[..., followers], th_f], axis=-1)
    l_d, psi_d, phi = separation_bearing(pose_l, pose_f, offset)
    v_f, w_f, v_l = d.v[..., followers], d.omega[..., followers], d.v[..., leaders]
    rdx = v_f * np.cos(th_f) - offset * w_f * np.sin(th_f) - v_l * np.cos(th_l)
    rdy = v_f * np.sin(th_f) + offset * w_f * np.cos(th_f) - v_l * np.sin(th_l)
    dl = rdx * np.cos(phi) + rdy * np.sin(phi)
    dphi = (-rdx * np.sin(phi) + rdy * np.cos(phi)) / l_d
    return l_d, psi_d, dl, dphi - d.omega[..., leaders]


def leader_follower_inputs(
    leader_pose: np.ndarray,
    v_l: np.ndarray,
    omega_l: np.ndarray,
    follower_pose: np.ndarray,
    setpoint: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    lf: LeaderFollower,
) -> tuple[np.ndarray, np.ndarray]:
    """The separation-bearing law of Desai et al. (2001) (see the module docstring).

    Parameters
    ----------
    leader_pose, follower_pose : (..., 3)
    v_l, omega_l : (...) the leader's speed and turn rate
    setpoint : (l_d, psi_d, dl_d/dt, dpsi_d/dt), each (...), from :func:`desired_separation_bearing`
    lf : gains k_l, k_psi and offset d

    Returns
    -------
    v_F, omega_F : (...) the follower's inputs of (10).
    """
    l_d, psi_d, dl_d, dpsi_d = setpoint
    l, psi, phi = separation_bearing(leader_pose, follower_pose, lf.offset)
    gamma = phi - follower_pose[..., 2]
    a = dl_d + lf.k_l * (l_d - l) + v_l * np.cos(psi)
    b = l * (dpsi_d + lf.k_psi * _wrap(psi_d - psi) + omega_l) - v_l * np.sin(psi)
    cg, sg = np.cos(gamma), np.sin(gamma)
    return a * cg - b * sg, (a * sg + b * cg) / lf.offset


# ------------------------------------------------------------------------------------ continuous closed loop
@dataclass(frozen=True)
class LeaderFollowerLoop:
    """The closed loop of a :class:`~vsform.core.closed_loop.System`'s robots under the leader-follower law
    (leaders: the tracking law (16)). It offers what :func:`vsform.sim.integrate.integrate` and
    :func:`vsform.sim.integrate.record` use of a System: ``evaluate`` and the sizes, names, initial state, jumps.
    """

    system: System
    leaders: np.ndarray  # (N,) 0-based leader of each robot, -1 for a leader
    levels: tuple[np.ndarray, ...]
    lf: LeaderFollower
    tracking: GainMatrices  # (18)-(20) with zero coupling: the leaders' law (16)

    @classmethod
    def of(cls, system: System, sc: Scenario) -> LeaderFollowerLoop:
        """The loop of scenario ``sc`` (which has a ``leader_follower``) on its ``system``."""
        if sc.leader_follower is None:
            raise ValueError("LeaderFollowerLoop needs a scenario with leader_follower")
        leaders = leader_of(sc)
        return cls(system, leaders, levels_of(leaders), sc.leader_follower,
                   GainMatrices.build(system.gains, system.graph.without_coupling()))

    n_robots = property(lambda self: self.system.n_robots)
    state_size = property(lambda self: self.system.state_size)
    initial_state = property(lambda self: self.system.initial_state)
    jumps = property(lambda self: self.system.jumps)
    names = property(lambda self: self.system.names)
    law = property(lambda self: self.system.law)
    formation = property(lambda self: self.system.formation)
    is_paper = False  # not law (16): the compiled closed loop does not run it (integrate, compiled=False)

    def custom_parts(self) -> list[str]:
        """What is not the paper's closed loop (:meth:`System.custom_parts`): the baseline's law."""
        return ["the leader-follower baseline (Desai et al. 2001)"]

    def evaluate(self, t: np.ndarray, state: np.ndarray, desired: DesiredMotion | None = None) -> Evaluation:
        """The closed loop at times t (n_t,) for states (n_t, N, 3): leaders' (16), then followers' law
        level by level (each follower uses its leader's current pose and input)."""
        d = self.system.formation.desired(t) if desired is None else desired
        err = tracking_error(state[..., :3], d.x, d.y, d.theta)
        v, omega = kinematic_inputs(d.v, d.omega, coupled_sums(self.tracking, err))
        for idx in self.levels[1:]:
            lead = self.leaders[idx]
            sp = desired_separation_bearing(d, lead, idx, self.lf.offset)
            v[..., idx], omega[..., idx] = leader_follower_inputs(
                state[..., lead, :3], v[..., lead], omega[..., lead], state[..., idx, :3], sp, self.lf)
        rate = tracking_error_rate(err, v, omega, d.v, d.omega)
        return Evaluation(d, err, rate, v, omega, v, omega, None, None, kinematic_unicycle(state, v, omega))


def simulate_leader_follower(
    sc: Scenario, *, options: SolverOptions | None = None, progress: Callable[[float, float], None] | None = None
) -> Result:
    """The leader-follower baseline in continuous time (no ``sample_period``), by the core integrator."""
    system = cast("System", LeaderFollowerLoop.of(build_system(sc), sc))
    if options is None:
        ig = sc.integrator
        options = SolverOptions(ig.method, ig.rtol, ig.atol, ig.max_step)
    # the compiled closed loop (vsform.engine) knows the coupled law only
    options = SolverOptions(options.method, options.rtol, options.atol, options.max_step, compiled=False)
    grid = output_grid(sc.duration, sc.output_step)
    states, stats = integrate(system, grid, sc.duration, options, progress)
    return record(system, grid, states, sc.to_dict(),
                  {"baseline": "leader_follower", "solver": stats, "options": options.__dict__})


# ------------------------------------------------------------------------------------- over the network
class LeaderFollowerOverNetwork:
    """The leader-follower law at each control instant, the leader's pose and velocity coming in its
    messages over the link leader -> follower (a :class:`vsform.sim.timeline.ControlLaw`)."""

    def __init__(self, sc: Scenario, system: System, control_t: np.ndarray) -> None:
        if sc.leader_follower is None:
            raise ValueError("LeaderFollowerOverNetwork needs a scenario with leader_follower")
        self._system = system
        self._lf: LeaderFollower = sc.leader_follower
        self._leaders = leader_of(sc)
        self._levels = levels_of(self._leaders)
        followers = np.flatnonzero(self._leaders >= 0)
        self._link_of = np.full(system.n_robots, -1, dtype=np.int64)
        self._link_of[followers] = np.arange(followers.size)
        self._channels = Channels.of(sc, Links(self._leaders[followers].astype(np.int64), followers.astype(np.int64)),
                                     control_t)
        self._deliveries = self._channels.deliveries
        self._policy = self._channels.policy
        self._c = np.stack([system.gains.c_x, system.gains.c_y, system.gains.c_theta], axis=-1)
        self._sent = np.full((control_t.size, system.n_robots, 5), np.nan)  # (x, y, theta, v, omega) sent at k
        self._computed = np.zeros(control_t.size, dtype=bool)
        self._fallback = 0
        self._steps = 0

    @property
    def deliveries(self) -> Deliveries:
        return self._deliveries

    def __call__(self, k: int, t: float, measured: np.ndarray, desired: DesiredMotion) -> Evaluation:
        d = desired
        state = measured[None]
        err = tracking_error(state[..., :3], d.x, d.y, d.theta)
        none = np.zeros((0, 3))
        sums = np.stack([coupled_sum_local(self._c[i], none, err[0, i], none) for i in range(err.shape[1])])[None]
        v, omega = kinematic_inputs(d.v, d.omega, sums)  # the tracking law (16): leaders, and the fallback
        self._computed[k] = True
        self._sent[k, :, :3] = measured[:, :3]
        src_all = self._deliveries.latest[:, k]
        age_all = self._deliveries.age(k)
        for depth, idx in enumerate(self._levels):
            if depth > 0:
                links = self._link_of[idx]
                src = src_all[links]
                have = src >= 0
                have[have] = self._computed[src[have]]
                # the timeout rule (a follower's link has no reverse: the leader never uses its follower)
                ok = self._channels.in_use(k, np.ones(links.size, dtype=bool), np.where(have, src, -1))
                self._fallback += int((~ok).sum())
                self._steps += int(ok.size)
                f, lk, s = idx[ok], self._leaders[idx[ok]], src[ok]
                if f.size:
                    msg = self._sent[s, lk]  # (M, 5) the leader's latest message
                    pose_l = msg[:, :3]
                    if self._lf.predict:  # dead reckoning over each message's age (the closed form of (10))
                        pose_l = advance_kinematic(pose_l, msg[:, 3], msg[:, 4], age_all[links][ok])  # type: ignore[arg-type]
                    sp = desired_separation_bearing(d, lk, f, self._lf.offset)
                    vf, wf = leader_follower_inputs(pose_l[None], msg[None, :, 3], msg[None, :, 4], state[:, f, :3],
                                                    sp, self._lf)
                    v[0, f], omega[0, f] = vf[0], wf[0]
            # What a leader sends is the (v, omega) its law commands. With a robot profile the wheels may
            # saturate or quantise it, so a follower's feed-forward can then exceed what its leader does
            # (the law's own command is what the leader knows when it sends).
            self._sent[k, idx, 3] = v[0, idx]
            self._sent[k, idx, 4] = omega[0, idx]
        rate = tracking_error_rate(err, v, omega, d.v, d.omega)
        return Evaluation(d, err, rate, v, omega, v, omega, None, None, kinematic_unicycle(state, v, omega))

    def report(self) -> dict[str, object]:
        """Counts for ``Result.info['network']``: the channels', and how often a follower fell back on (16)."""
        out = self._deliveries.report()
        out["controller"] = "leader_follower"
        out["follower_fallback"] = self._fallback / self._steps if self._steps else 0.0
        out["policy"] = self._policy
        return out
