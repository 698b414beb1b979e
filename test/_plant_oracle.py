"""The plant's coupled step in Python: the oracle the compiled step (core.plant_kernel.coupled_step, the
only production step) is held to, as the dense 270 x 270 solve checks the decoupled one.

Independent of the kernel where it can be: A and D by the thesis' 14 inverse dynamics of (7.21)-(7.24)
(not the body Jacobians), the solve by scipy's Cholesky (not the kernel's), the latches, stops and RK
stages in numpy. The drive is the plant's (core.drive, the one drive law; test_actuators checks it against
its closed forms). ``command_fn`` (t -> 13 position commands) evaluates the command at every stage.
"""
from __future__ import annotations

import numpy as np
import scipy.linalg

from handarm_ros.core.eom import THESIS, mass_matrix_and_bias
from handarm_ros.core.errors import DynamicsError
from handarm_ros.core.plant import POSITION, Plant


def _solve(A, D, Q, free):
    idx = np.flatnonzero(free)
    out = np.zeros(A.shape[0])
    if idx.size:
        try:
            c = scipy.linalg.cho_factor(A[np.ix_(idx, idx)], lower=True)
        except np.linalg.LinAlgError as exc:
            raise DynamicsError(f"mass matrix is not positive definite: {exc}") from None
        out[idx] = scipy.linalg.cho_solve(c, (Q - D)[idx])
    return out


class ReferencePlant(Plant):
    """A Plant whose coupled step is the Python oracle."""

    command_fn = None

    def _eom(self, q, qd):
        return mass_matrix_and_bias(self.model, q, qd, self.loads, method=THESIS)

    def _drive(self, t, q, qd, switches=True):
        if self.command_fn is None:
            return super()._drive(t, q, qd, switches)
        saved = self.target
        try:
            self.target = np.where(self.mode == POSITION, np.clip(self.command_fn(t), self.range[:, 0],
                                                                  self.range[:, 1]), saved)
            return super()._drive(t, q, qd, switches)
        finally:
            self.target = saved

    def _compiled_step(self, h):
        t, q, qd = self.t, self.q, self.qd
        for i in range(self.substeps):
            q, qd = self._coupled_step(t + i * h, q, qd, h)
        if not (np.isfinite(q).all() and np.isfinite(qd).all()):
            return q, qd, np.full(q.shape, np.nan), self.latch
        return q, qd, self._drive(t + self.dt, q, qd), self._switch_latch(q)

    def _accel(self, t, q, qd, free, A=None, D=None):
        """qdd at (q, qd), (7.17)-(7.26): A and D there (unless given), the drive's efforts, Cholesky."""
        if A is None:
            A, D = self._eom(q, qd)
        return _solve(A, D, self._drive(t, q, qd), free)

    def _coupled_step(self, t, q, qd, h):
        lo, hi = self._lo, self._hi
        latch = self.latch
        if latch.any():
            # a rod on its limit switch stays cut (and held by its lead screw) until its drive reverses
            raw = self._drive(t, q, np.where(latch != 0, 0.0, qd), switches=False)
            latch = np.where(((latch > 0) & (raw < 0)) | ((latch < 0) & (raw > 0)), 0, latch)
        self._latch_step = latch
        free = ~self.stalled & (latch == 0)
        if not free.all():
            qd = np.where(free, qd, 0.0)
        A, D = self._eom(q, qd)
        a1 = self._accel(t, q, qd, free, A, D)
        at_lo, at_hi = q <= lo, q >= hi
        if at_lo.any() or at_hi.any():
            # a parameter resting on its stop and pushed into it is locked for this step
            pressing = free & ((at_lo & (a1 < 0) & (qd <= 0)) | (at_hi & (a1 > 0) & (qd >= 0)))
            if pressing.any():
                free = free & ~pressing
                qd = np.where(free, qd, 0.0)
                a1 = self._accel(t, q, qd, free, A, D)
        m = self.method
        if m == "euler":  # semi-implicit (symplectic) Euler
            qd1 = qd + h * a1
            q1 = q + h * qd1
        elif m == "rk2":  # explicit midpoint
            qm, qdm = q + 0.5 * h * qd, qd + 0.5 * h * a1
            a2 = self._accel(t + 0.5 * h, qm, qdm, free)
            q1, qd1 = q + h * qdm, qd + h * a2
        else:  # classical RK4
            q2, qd2 = q + 0.5 * h * qd, qd + 0.5 * h * a1
            a2 = self._accel(t + 0.5 * h, q2, qd2, free)
            q3, qd3 = q + 0.5 * h * qd2, qd + 0.5 * h * a2
            a3 = self._accel(t + 0.5 * h, q3, qd3, free)
            q4, qd4 = q + h * qd3, qd + h * a3
            a4 = self._accel(t + h, q4, qd4, free)
            q1 = q + (h / 6.0) * (qd + 2.0 * qd2 + 2.0 * qd3 + qd4)
            qd1 = qd + (h / 6.0) * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        if not free.all():
            q1 = np.where(free, q1, q)
            qd1 = np.where(free, qd1, 0.0)
        # inelastic stops at the admissible range
        out = (q1 < lo) | (q1 > hi)
        if out.any():
            q1 = np.minimum(np.maximum(q1, lo), hi)
            qd1 = np.where(out, 0.0, qd1)
        return q1, qd1
