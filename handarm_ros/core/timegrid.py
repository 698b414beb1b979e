"""Output times of a run: a regular grid that ends on its end time, never materialised whole.

Used by the scenario runs (kinematics and inverse dynamics, :mod:`handarm_ros.runs`), the bag exports
and the direct dynamics' outputs alike; it depends on numpy only.
"""
from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt


@dataclass(frozen=True)
class TimeGrid:
    """Output times t0, t0 + dt, t0 + 2 dt, ... and, when dt does not divide
    the interval, its end t1 as a last, shorter step: every run ends on its
    end time. Never materialised whole: :meth:`times` gives a slice, so a
    grid of millions of samples costs nothing until used."""

    t0: float
    dt: float
    n_regular: int  # samples t0 + k dt, k = 0 ... n_regular - 1
    t_last: float | None = None  # the end, when it is not on the regular grid

    @classmethod
    def spanning(cls, t0: float, t1: float, dt: float) -> TimeGrid:
        if not (np.isfinite(dt) and dt > 0.0):
            raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
        if not (np.isfinite(t0) and np.isfinite(t1) and t1 >= t0):
            raise ValueError(f"the interval must be finite and increasing, got {t0!r} ... {t1!r}")
        steps = (t1 - t0) / dt
        n = int(np.floor(steps + 1e-9))
        # the same samples as Motion.sample_times(dt), plus t1 if it is off the grid
        extra = t1 if steps - n > 1e-6 and t1 > t0 + dt * n else None
        return cls(float(t0), float(dt), n + 1, None if extra is None else float(extra))

    @classmethod
    def count(cls, t0: float, t1: float, dt: float) -> float:
        """How many samples :meth:`spanning` would make (a float: it may be astronomical)."""
        return float(np.floor((t1 - t0) / dt + 1e-9)) + 2.0

    @property
    def size(self) -> int:
        return self.n_regular + (self.t_last is not None)

    def __len__(self) -> int:
        return self.size

    @property
    def t_end(self) -> float:
        return self.t_last if self.t_last is not None else self.t0 + self.dt * (self.n_regular - 1)

    def times(self, k0: int = 0, k1: int | None = None) -> npt.NDArray[np.float64]:
        k1 = self.size if k1 is None else min(k1, self.size)
        k0 = max(0, min(k0, k1))
        t = self.t0 + self.dt * np.arange(k0, min(k1, self.n_regular), dtype=float)
        if self.t_last is not None and k1 > self.n_regular:
            t = np.append(t, self.t_last)
        return t

    def chunks(self, size: int) -> Iterator[tuple[int, int]]:
        """(k0, k1) index ranges of at most ``size`` samples covering the grid."""
        for k0 in range(0, self.size, size):
            yield k0, min(k0 + size, self.size)


class TimeArray:
    """Output times given as an increasing array (simulate's t_eval), read like a :class:`TimeGrid`."""

    def __init__(self, t: npt.ArrayLike):
        self._t = np.asarray(t, dtype=float).reshape(-1)
        if self._t.size and (not np.all(np.isfinite(self._t)) or np.any(np.diff(self._t) <= 0.0)):
            raise ValueError("t_eval must be finite and increase strictly")
        self.size = int(self._t.size)

    def times(self, k0: int = 0, k1: int | None = None) -> npt.NDArray[np.float64]:
        return self._t[k0:k1]
