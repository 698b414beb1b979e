"""Acceleration from measured velocities, for nodes fed by sensors.

The hardware measures positions and velocities, not accelerations, yet the
kinematics of chapter 5 ((5.8), (5.10)) and the inverse dynamics of chapter 6
need qdd. The estimate is the backward difference of the measured velocity
passed through a first-order low-pass filter (time constant 1 / (2 pi f_c)),
discretised exactly for the actual sample interval, so irregular sampling is
handled:

    a_raw = (qd_k - qd_{k-1}) / dt,    alpha = 1 - exp(-2 pi f_c dt),
    a_k   = a_{k-1} + alpha (a_raw - a_{k-1}).

The filter delays the estimate by about 1 / (2 pi f_c) (3.2 ms at 50 Hz) and
attenuates velocity noise of standard deviation sigma sampled at dt from
sigma sqrt(2) / dt to roughly sigma sqrt(2 alpha / (2 - alpha)) / dt.
``cutoff_hz = inf`` gives the raw difference. The first sample, a reset,
or a gap longer than ``max_gap`` seconds restarts it at a = 0.
"""
from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt


class AccelerationEstimator:
    """Filtered backward difference of velocities of shape (n,)."""

    def __init__(self, n: int, cutoff_hz: float = 50.0, max_gap: float = 0.5):
        if not cutoff_hz > 0:
            raise ValueError(f"cutoff_hz must be positive, got {cutoff_hz!r}")
        if not max_gap > 0:
            raise ValueError(f"max_gap must be positive, got {max_gap!r}")
        self.n = n
        self.cutoff_hz = float(cutoff_hz)
        self.max_gap = float(max_gap)
        self.reset()

    def reset(self) -> None:
        self._t: float | None = None
        self._qd = np.zeros(self.n)
        self._a = np.zeros(self.n)

    def update(self, t: float, qd: npt.ArrayLike) -> np.ndarray:
        """The estimate at time t (s) given the velocities there; a time not after
        the previous one raises ValueError (the caller refuses that sample)."""
        v = np.asarray(qd, dtype=float)
        if self._t is not None and not t > self._t:
            raise ValueError(f"time {t!r} s does not follow the previous sample at {self._t!r} s")
        if self._t is None or t - self._t > self.max_gap:
            self._a = np.zeros(self.n)
        else:
            dt = t - self._t
            raw = (v - self._qd) / dt
            alpha = 1.0 if math.isinf(self.cutoff_hz) else -math.expm1(-2.0 * math.pi * self.cutoff_hz * dt)
            self._a = self._a + alpha * (raw - self._a)
        self._t = float(t)
        self._qd = v.copy()
        return self._a.copy()
