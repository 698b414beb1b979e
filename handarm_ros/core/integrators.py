"""Integrators of the direct dynamics besides scipy's: the classical RK4 at a fixed step, with its
continuous extension for outputs between steps."""
from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import numpy.typing as npt
import scipy.integrate

Array = npt.NDArray[np.float64]
SCIPY_METHODS = ("DOP853", "RK45", "RK23", "LSODA", "Radau", "BDF")
METHODS = (*SCIPY_METHODS, "RK4")


class RK4(scipy.integrate.OdeSolver):
    """The classical 4th-order Runge-Kutta method at a fixed step h (the last
    step shortened to end on t_bound), with its 3rd-order continuous
    extension for the outputs. Four right-hand sides a step, no error control:
    for the coupled mode, whose right-hand side is smooth between the
    actuator controllers' ticks and whose fastest dynamics (~60 1/s) stay far
    inside its stability region at h = 1 ms (|h lambda| < 0.1 << 2.8)."""

    def __init__(self, fun: Callable[[float, Array], Array], t0: float, y0: Array, t_bound: float, h: float,
                 **_ignored: Any):
        super().__init__(fun, t0, y0, t_bound, vectorized=False)
        if not (np.isfinite(h) and h > 0.0):
            raise ValueError(f"RK4 needs a positive step, got {h!r}")
        self.h = float(h)
        self.k: tuple[Array, Array, Array, Array] | None = None

    def _step_impl(self) -> tuple[bool, None]:
        t, y = self.t, self.y  # type: ignore[has-type]  # set by scipy's OdeSolver
        h = min(self.h, self.t_bound - t)
        landing = t + h >= self.t_bound - 1e-12 * self.h  # land exactly on the bound
        if landing:
            h = self.t_bound - t
        k1 = self.fun(t, y)
        k2 = self.fun(t + h / 2, y + h / 2 * k1)
        k3 = self.fun(t + h / 2, y + h / 2 * k2)
        k4 = self.fun(t + h, y + h * k3)
        self.k = (k1, k2, k3, k4)
        self.y_old = y
        self.y = y + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        self.t = self.t_bound if landing else t + h
        return True, None

    def _dense_output_impl(self) -> RK4Dense:
        assert self.k is not None  # a step was taken
        return RK4Dense(self.t_old, self.t, self.y_old, self.k)


def rk4_dense(t_old: float, h: float, y_old: Array, k1: Array, k2: Array, k3: Array, k4: Array,
              t: npt.ArrayLike) -> Array:
    """The classical RK4's continuous extension (order 3) over its step from t_old of length h, at t: (n,)
    for a scalar t, (n, K) for K times."""
    th = (np.asarray(t, dtype=float) - t_old) / h
    b1 = th - 1.5 * th**2 + (2.0 / 3.0) * th**3
    b23 = th**2 - (2.0 / 3.0) * th**3
    b4 = -0.5 * th**2 + (2.0 / 3.0) * th**3
    if th.ndim == 0:
        out: Array = y_old + h * (b1 * k1 + b23 * (k2 + k3) + b4 * k4)
        return out
    return y_old[:, None] + h * (np.outer(k1, b1) + np.outer(k2 + k3, b23) + np.outer(k4, b4))


class RK4Dense(scipy.integrate.DenseOutput):
    """The dense output of one RK4 step (:func:`rk4_dense`)."""

    def __init__(self, t_old: float, t: float, y_old: Array, k: tuple[Array, Array, Array, Array]):
        super().__init__(t_old, t)
        self.y_old, self.k, self.h = y_old, k, t - t_old

    def _call_impl(self, t: npt.ArrayLike) -> Array:
        return rk4_dense(self.t_old, self.h, self.y_old, *self.k, t)
