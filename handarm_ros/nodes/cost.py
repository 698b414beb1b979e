"""What a node's callback costs: the median and the worst over the last second, for /diagnostics.

Each callback adds its cost (``add``); :meth:`CallbackCost.values` gives the median and the worst of the
costs of the last ``window`` seconds, in microseconds. Memory is bounded: a ring of the last ``size``
costs (at 1 kHz, 4096 hold four seconds), so a node spinning for days holds the same few kilobytes.
"""
from __future__ import annotations

import array
import time

import numpy as np


class CallbackCost:
    """A ring of (monotonic time, cost) of the last ``size`` callbacks."""

    def __init__(self, size: int = 4096, window: float = 1.0):
        # add() runs in every callback, values() about once a second: the ring is written as array.array
        # items (a plain int store, no numpy scalar conversion) and read through numpy views of the same memory
        self._t = array.array("q", bytes(8 * size))
        self._cost = array.array("q", bytes(8 * size))
        self._t_view = np.frombuffer(self._t, dtype=np.int64)
        self._cost_view = np.frombuffer(self._cost, dtype=np.int64)
        self._size = size
        self._i = 0
        self._n = 0
        self._window_ns = int(window * 1e9)

    def add(self, cost_ns: int, now_ns: int | None = None) -> None:
        i = self._i
        self._t[i] = time.monotonic_ns() if now_ns is None else now_ns
        self._cost[i] = cost_ns
        i += 1
        self._i = 0 if i == self._size else i
        if self._n < self._size:
            self._n += 1

    def recent(self, now_ns: int | None = None) -> np.ndarray:
        """The costs (ns) of the callbacks within the window before now."""
        now = time.monotonic_ns() if now_ns is None else now_ns
        t, c = self._t_view[:self._n], self._cost_view[:self._n]
        return c[t >= now - self._window_ns]

    def values(self, what: str = "callback", now_ns: int | None = None) -> dict:
        """``<what> cost median (us, last 1 s)`` and ``... worst ...``: NaN when no callback ran in the window."""
        c = self.recent(now_ns)
        med, worst = (float(np.median(c)) * 1e-3, float(c.max()) * 1e-3) if c.size else (float("nan"),) * 2
        span = f"{self._window_ns * 1e-9:g} s"
        return {f"{what} cost median (us, last {span})": med, f"{what} cost worst (us, last {span})": worst,
                f"{what}s in the last {span}": int(c.size)}
