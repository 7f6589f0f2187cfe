"""Your own law, plant, reference and metric, registered in Python and named by a scenario (docs/extending.md).

Run: ``python examples/extending.py``. It registers

- ``vd-cos``: law (16) with the feed-forward v_d cos(thetae) instead of v_d and omega clipped to
  +-omega_max (a kinematic :class:`vsform.Law`);
- ``actuator-lag``: a unicycle whose speed and turn rate follow the commands with first-order lags
  tau_v, tau_omega (two more states; a :class:`vsform.Plant` with an exact hold step);
- ``lemniscate``: a figure-eight virtual centre with exact derivatives to order 3 (a :class:`vsform.Reference`);
- ``peak-speed``: the largest speed any robot reached (a :class:`vsform.Metric`),

then runs a triangle with them and prints what changed. From the command line, with the scenario
examples/extending.yaml that names the four::

    vsform --import examples/extending.py run examples/extending.yaml
"""

from __future__ import annotations

import math

import numpy as np

import vsform
from vsform.angle import AngleContinuation
from vsform.core.reference import ReferenceSample


class VdCosLaw(vsform.Law):
    """(16) with v_d cos(thetae) feed-forward and a turn-rate limit: v = v_d cos(thetae) + (C^x Xe)_i -
    omega_d (C^y Ye)_i, omega = clip(omega_d + (C^theta Thetae)_i, +-omega_max)."""

    kind = "kinematic"

    def __init__(self, omega_max: float = 2.0) -> None:
        if omega_max <= 0:
            raise ValueError(f"omega_max must be positive; got {omega_max}")
        self.omega_max = omega_max
        self.name = f"vd-cos (omega_max {omega_max:g})"

    def __call__(self, ctx: vsform.LawContext) -> tuple[np.ndarray, np.ndarray]:
        d, s = ctx.desired, ctx.sums
        v = d.v * np.cos(ctx.error[..., 2]) + s[..., 0] - d.omega * s[..., 1]
        omega = np.clip(d.omega + s[..., 2], -self.omega_max, self.omega_max)
        return v, omega

    @staticmethod
    def pointwise(p, v_d, omega_d, sx, sy, st, xe, ye, the):  # type: ignore[no-untyped-def]
        """The same law for one robot in plain arithmetic: vsform.simulate compiles it (numba)."""
        v = v_d * math.cos(the) + sx - omega_d * sy
        return v, min(max(omega_d + st, -p[0]), p[0])

    def pointwise_parameters(self) -> list[float]:
        return [self.omega_max]


class ActuatorLag(vsform.Plant):
    """dx = v cos(theta), dy = v sin(theta), dtheta = omega, dv = (v_c - v)/tau_v,
    domega = (omega_c - omega)/tau_omega: (v_c, omega_c) the commands, held; exact step not known in closed
    form, so the sampled loop integrates :meth:`derivative` over each hold."""

    input = "velocity"
    state_size = 5

    def __init__(self, tau_v: float = 0.1, tau_omega: float = 0.1) -> None:
        if tau_v <= 0 or tau_omega <= 0:
            raise ValueError("tau_v and tau_omega must be positive")
        self.tau = np.array([tau_v, tau_omega])
        self.name = f"actuator lag ({tau_v:g} s, {tau_omega:g} s)"

    def initial_state(self, pose: np.ndarray, velocity: np.ndarray) -> np.ndarray:
        return np.concatenate([pose, velocity], axis=-1)

    def derivative(self, t: np.ndarray, state: np.ndarray, inputs: np.ndarray) -> np.ndarray:
        v, w, th = state[..., 3], state[..., 4], state[..., 2]
        acc = (inputs - state[..., 3:5]) / self.tau
        return np.concatenate([np.stack([v * np.cos(th), v * np.sin(th), w], axis=-1), acc], axis=-1)

    def velocity(self, state: np.ndarray) -> np.ndarray:
        return state[..., 3:5]


class Lemniscate(vsform.Reference):
    """x = a sin(w t), y = (a/2) sin(2 w t): heading and its derivatives by the curvature formula, exact."""

    def __init__(self, a: float = 4.0, w: float = 0.1) -> None:
        if a <= 0 or w <= 0:
            raise ValueError("a and w must be positive")
        self.a, self.w = a, w
        # theta_vc continued in time, never wrapped (heading errors (14) must not jump by 2 pi)
        self._heading = AngleContinuation(lambda t: np.arctan2(a * w * np.cos(2 * w * t), a * w * np.cos(w * t)),
                                          step=0.01, label="the lemniscate's heading")

    def sample(self, t: np.ndarray) -> ReferenceSample:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        a, w = self.a, self.w
        pos = np.empty((4, t.size, 2))
        for k in range(4):  # d^k/dt^k sin(c t) = c^k sin(c t + k pi/2)
            pos[k, :, 0] = a * w**k * np.sin(w * t + k * np.pi / 2)
            pos[k, :, 1] = 0.5 * a * (2 * w) ** k * np.sin(2 * w * t + k * np.pi / 2)
        (dx, dy), (ddx, ddy), (dddx, dddy) = pos[1].T, pos[2].T, pos[3].T
        q = dx**2 + dy**2
        num = ddy * dx - ddx * dy
        omega = num / q
        domega = (dddy * dx - dddx * dy) / q - num * 2 * (dx * ddx + dy * ddy) / q**2
        theta = self._heading(t, np.arctan2(dy, dx))
        # the second derivative of omega by the same quotient rule, exactly (orders 4 of x, y)
        d4x, d4y = a * w**4 * np.sin(w * t), 0.5 * a * (2 * w) ** 4 * np.sin(2 * w * t)
        dnum = dddy * dx - dddx * dy
        ddnum = d4y * dx + dddy * ddx - d4x * dy - dddx * ddy
        dq = 2 * (dx * ddx + dy * ddy)
        ddq = 2 * (ddx**2 + dx * dddx + ddy**2 + dy * dddy)
        ddomega = ddnum / q - 2 * dnum * dq / q**2 - num * ddq / q**2 + 2 * num * dq**2 / q**3
        return ReferenceSample(pos=pos, theta=np.stack([theta, omega, domega, ddomega]))


class PeakSpeed(vsform.Metric):
    unit = "m/s"
    description = "the largest speed any robot reached"

    def __call__(self, result: vsform.Result) -> float:
        return float(np.max(np.abs(result.velocity[..., 0])))


def register() -> None:
    """Register the four under their keys (what an entry point would do for an installed package)."""
    for group, key, factory in ((vsform.registry.LAWS, "vd-cos", VdCosLaw),
                                (vsform.registry.PLANTS, "actuator-lag", ActuatorLag),
                                (vsform.registry.REFERENCES, "lemniscate", Lemniscate),
                                (vsform.registry.METRICS, "peak-speed", PeakSpeed)):
        vsform.register(group, key, factory, replace=True)


def main() -> dict[str, float]:
    register()
    base = {  # a triangle behind a unicycle centre, coupled in a ring (the paper's Table-1 gains)
        "name": "triangle", "duration": 60.0, "output_step": 0.1,
        "reference": {"v": 1.0, "omega": "0.2*sin(0.1*t)"},
        "defaults": {"gains": {"c_x": 1.0, "c_y": 2.0, "c_theta": 1.5}},
        "robots": [{"place": [0, 0], "pose": [-1, 0.5, 0.3]}, {"place": [-1, 1], "pose": [-2, 2, 0]},
                   {"place": [-1, -1], "pose": [-1.5, -1, -0.2]}],
        "graph": {"topology": "ring", "coupling": {"ct_x": 1.0, "ct_y": 1.0, "ct_theta": 1.0}},
    }
    mine = dict(base, controller={"type": "vd-cos", "parameters": {"omega_max": 2.0}},
                plant={"type": "actuator-lag", "parameters": {"tau_v": 0.2, "tau_omega": 0.1}},
                reference={"type": "lemniscate", "parameters": {"a": 20.0, "w": 0.05}}, metrics=["peak-speed"])
    out = {}
    for name, d in (("paper", base), ("mine", mine)):
        res = vsform.simulate(vsform.scenario_from_dict(d))
        err = float(np.max(np.hypot(res.error[-1, :, 0], res.error[-1, :, 1])))
        out[f"final_error_{name}"], out[f"peak_speed_{name}"] = err, PeakSpeed()(res)
        print(f"{name:6s} final position error {err:.2e} m, peak speed {out[f'peak_speed_{name}']:.3f} m/s")
    return out


register()  # at import too: `vsform --import examples/extending.py run examples/extending.yaml`

if __name__ == "__main__":
    main()
