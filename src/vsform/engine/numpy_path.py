"""The fixed-step engine in numpy: :func:`vsform.engine.kernels.rk4_block`, vectorised over the members of
an ensemble and their robots instead of looped.

The same calls as the compiled kernels -- the paper's arithmetic is :mod:`vsform.core.arith`'s, here
evaluated on arrays -- with numpy's ``sin``, ``cos`` and ``arctan2`` (the tests hold the two paths to
1e-12), and the coupling sums as ``np.add.reduceat`` over the CSR rows of the matrices (18)-(20). Needs
nothing beyond numpy. Working layout: (K, B, N).
"""

from __future__ import annotations

import numpy as np

from vsform.core import arith
from vsform.engine.kernels import STAGE_HALF_STEPS, TWO_PI


class NumpyStepper:
    """RK4 of the closed loop of an ensemble, one numpy operation over all members and robots at a time.

    Parameters are the arrays of :func:`vsform.engine.kernels.rk4_block` (see :mod:`vsform.engine.kernels`).
    """

    def __init__(
        self, indptr: np.ndarray, indices: np.ndarray, coupling: np.ndarray, dyn: np.ndarray,
        mass: np.ndarray, inertia: np.ndarray, form_of: np.ndarray, dynamic: bool, hold: bool,
        min_speed: float,
    ) -> None:
        self.starts = indptr[:-1]
        self.indices = indices
        self.C = coupling  # (B, 3, nnz)
        self.dyn = dyn
        self.mass = mass
        self.inertia = inertia
        self.form_of = form_of
        self.dynamic = dynamic
        self.hold = hold
        self.min_speed = min_speed

    def _sums(self, E: np.ndarray) -> np.ndarray:
        """(C^x E_x, C^y E_y, C^theta E_theta) for every member: (3, B, N)."""
        prod = self.C.transpose(1, 0, 2) * E[:, :, self.indices]
        return np.add.reduceat(prod, self.starts, axis=2)

    def _errors(self, sig: np.ndarray, P: np.ndarray, Z: np.ndarray, phi_ref: np.ndarray) -> tuple:
        """Desired motion (12)-(13), errors (14), rates (15)/(33): as :func:`kernels.errors_stage`."""
        col = [sig[:, k, None] for k in range(16)]  # (B, 1) each, the columns of kernels.SIGNALS
        x_d, y_d, dx, dy, ddx, ddy, dddx, dddy, hx, hy = arith.desired_motion(
            col[0], col[1], col[2], col[3], col[4], col[5], col[6], col[7],
            col[9], col[10], col[11], col[12], col[13], col[14], col[15],
            P[:, 0], P[:, 1], P[:, 2], P[:, 3], P[:, 4], P[:, 5], P[:, 6], P[:, 7], self.dynamic,
        )
        with np.errstate(all="ignore"):
            v_d, w_d, dv_d, dw_d = arith.desired_velocity(dx, dy, ddx, ddy, dddx, dddy, self.dynamic)
        phi = np.arctan2(hy, hx)
        phi = phi + TWO_PI * np.floor((phi_ref - phi) / TWO_PI + 0.5)
        th = Z[2]
        sn, cs = np.sin(th), np.cos(th)
        xe, ye, the = arith.body_error(x_d, y_d, col[8] + phi, Z[0], Z[1], th, cs, sn)
        E = np.stack([xe, ye, the])
        R = None
        if self.dynamic:
            R = np.stack(arith.error_rate(xe, ye, np.cos(the), np.sin(the), Z[3], Z[4], v_d, w_d))
        return E, R, v_d, w_d, dv_d, dw_d, sn, cs, phi

    def _law(self, sig: np.ndarray, P: np.ndarray, Z: np.ndarray, phi_ref: np.ndarray) -> tuple:
        """Derivative of the state (K, B, N), the inputs to hold, phi, v_d (for the singularity check)."""
        E, R, v_d, w_d, dv_d, dw_d, sn, cs, phi = self._errors(sig, P, Z, phi_ref)
        S = self._sums(E)
        if not self.dynamic:
            v, w = arith.formation_velocities(v_d, w_d, S[0], S[1], S[2])
            return np.stack([v * cs, v * sn, w]), (v, w), phi, v_d
        RS = self._sums(R)
        v, w = Z[3], Z[4]
        _, _, force, torque = arith.dynamic_formation_law(
            v_d, w_d, dv_d, dw_d, S[0], S[1], S[2], RS[0], RS[1], RS[2], E[0], v, w,
            self.dyn[:, 0], self.dyn[:, 1], self.dyn[:, 2], self.mass, self.inertia)
        return np.stack([v * cs, v * sn, w, force / self.mass, torque / self.inertia]), (force, torque), phi, v_d

    def _held(self, Z: np.ndarray, held: tuple) -> np.ndarray:
        sn, cs = np.sin(Z[2]), np.cos(Z[2])
        if self.dynamic:
            v = Z[3]
            return np.stack([v * cs, v * sn, Z[4], held[0] / self.mass, held[1] / self.inertia])
        return np.stack([held[0] * cs, held[0] * sn, held[1]])

    def run(
        self, n_steps: int, step0: int, h: float, every: int, out_base: int, sig: np.ndarray,
        place: np.ndarray, place_varies: bool, z: np.ndarray, phi: np.ndarray, out: np.ndarray,
        status: np.ndarray, status_info: np.ndarray,
    ) -> None:
        """As :func:`vsform.engine.kernels.rk4_block` (same arguments, same effect), for all members at once."""
        live = np.flatnonzero(status == 0)
        if live.size == 0:
            return
        g = self.form_of[live]
        Z0 = np.ascontiguousarray(z[live].transpose(2, 0, 1))
        PH = phi[live].copy()
        half, sixth = 0.5 * h, h / 6.0
        sub = NumpyStepper.__new__(NumpyStepper)
        sub.__dict__.update(self.__dict__)
        sub.C, sub.dyn, sub.mass, sub.inertia = self.C[live], self.dyn[live], self.mass[live], self.inertia[live]
        held: tuple = ()
        for s in range(n_steps):
            ACC = None
            ZS = Z0
            for stage in range(4):
                ts = 2 * s + STAGE_HALF_STEPS[stage]
                src = Z0 if stage == 0 else ZS
                if stage == 0 or not self.hold:
                    P = place[g, ts if place_varies else 0]
                    D, held, ph_new, v_d = sub._law(sig[g, ts], P, src, PH)
                    bad = ~(v_d >= self.min_speed)
                    if bad.any():
                        # As the kernel: the members concerned stop here (the driver then reports them).
                        t_bad = step0 * h + (s + 0.5 * STAGE_HALF_STEPS[stage]) * h
                        for m in np.flatnonzero(bad.any(axis=1)):
                            status[live[m]] = 1
                            status_info[live[m]] = (t_bad, np.flatnonzero(bad[m])[0])
                        return
                    if stage == 3 or self.hold:
                        PH = ph_new
                else:
                    D = sub._held(src, held)
                if stage == 0:
                    ACC = D.copy()
                    ZS = Z0 + half * D
                elif stage == 1:
                    ACC = ACC + 2.0 * D
                    ZS = Z0 + half * D
                elif stage == 2:
                    ACC = ACC + 2.0 * D
                    ZS = Z0 + h * D
                else:
                    Z0 = Z0 + sixth * (ACC + D)
            gs = step0 + s + 1
            if gs % every == 0:
                out[gs // every - out_base, live] = Z0.transpose(1, 2, 0)
        z[live] = Z0.transpose(1, 2, 0)
        phi[live] = PH
