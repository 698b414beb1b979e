"""Motion laws of section 4.2 and motions made of many segments.

A :class:`Motion` gives the 13 control parameters and their first two
derivatives at any times (vectorised). Each parameter follows waypoints
(t_k, value_k); between two waypoints it moves either by (4.1), which starts
and ends at rest with zero acceleration, so a chain of such segments is
continuous in position, velocity and acceleration, or by (4.2) at constant
speed, as the thesis drives its linear actuators. Before the first and after
the last waypoint a parameter holds its value.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from . import config_schema as cs
from .errors import ConfigError, MotionError
from .model import CONTROL_NAMES, Model, default_config_dir

SMOOTH = "smooth"
LINEAR = "linear"
TWO_PI = 2.0 * np.pi


def smooth_law(t: npt.ArrayLike, t1: np.ndarray | float, t2: np.ndarray | float, f1: np.ndarray | float,
               f2: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(4.1) and its analytic first and second derivatives."""
    t = np.asarray(t, dtype=float)
    T = t2 - t1
    tau = (t - t1) / T
    df = f2 - f1
    f = f1 + df * (tau - np.sin(TWO_PI * tau) / TWO_PI)
    fd = df / T * (1.0 - np.cos(TWO_PI * tau))
    fdd = df / (T * T) * TWO_PI * np.sin(TWO_PI * tau)
    return f, fd, fdd


def linear_law(t: npt.ArrayLike, t1: np.ndarray | float, x0: np.ndarray | float,
               v: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(4.2): s = v_ml (t - t1) + x0, at constant speed."""
    t = np.asarray(t, dtype=float)
    return v * (t - t1) + x0, np.full_like(t, v), np.zeros_like(t)


@dataclass(frozen=True)
class ParameterLaw:
    """The law of one control parameter: waypoints and the law between them."""

    name: str
    law: str
    times: np.ndarray
    values: np.ndarray

    def __post_init__(self) -> None:
        if self.law not in (SMOOTH, LINEAR):
            raise MotionError(f"{self.name}: law must be '{SMOOTH}' or '{LINEAR}', got {self.law!r}")
        t = np.asarray(self.times, dtype=float)
        if t.ndim != 1 or t.size < 1 or t.shape != np.shape(self.values):
            raise MotionError(f"{self.name}: waypoints need matching 1-D times and values")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(self.values))):
            raise MotionError(f"{self.name}: waypoints must be finite")
        if np.any(np.diff(t) <= 0.0):
            raise MotionError(f"{self.name}: waypoint times must increase strictly, got {t.tolist()}")

    def evaluate(self, t: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Value, rate and acceleration of the law (4.1) or (4.2) at times t, each of t's shape."""
        t = np.asarray(t, dtype=float)
        tk, fk = np.asarray(self.times, float), np.asarray(self.values, float)
        if tk.size == 1:
            return np.full_like(t, fk[0]), np.zeros_like(t), np.zeros_like(t)
        # Segment k covers [t_k, t_k+1]; hold outside the waypoints.
        k = np.clip(np.searchsorted(tk, t, side="right") - 1, 0, tk.size - 2)
        t1, t2, f1, f2 = tk[k], tk[k + 1], fk[k], fk[k + 1]
        inside = (t >= tk[0]) & (t <= tk[-1])
        tc = np.clip(t, tk[0], tk[-1])
        if self.law == SMOOTH:
            f, fd, fdd = smooth_law(tc, t1, t2, f1, f2)
        else:
            f, fd, fdd = linear_law(tc, t1, f1, (f2 - f1) / (t2 - t1))
        return f, np.where(inside, fd, 0.0), np.where(inside, fdd, 0.0)


@dataclass(frozen=True)
class Motion:
    """Laws of all 13 control parameters, in the order of CONTROL_NAMES."""

    laws: tuple[ParameterLaw, ...]
    name: str = ""

    def __post_init__(self) -> None:
        names = tuple(law.name for law in self.laws)
        if names != CONTROL_NAMES:
            raise MotionError(f"a motion needs laws for {', '.join(CONTROL_NAMES)} in that order, got {names}")

    @property
    def t_start(self) -> float:
        return float(min(law.times[0] for law in self.laws))

    @property
    def t_end(self) -> float:
        return float(max(law.times[-1] for law in self.laws))

    def evaluate(self, t: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q, qd, qdd of shape t.shape + (13,)."""
        t = np.asarray(t, dtype=float)
        cols = [law.evaluate(t) for law in self.laws]
        q, qd, qdd = (np.stack([c[i] for c in cols], -1) for i in range(3))
        return q, qd, qdd

    def sample_times(self, dt: float) -> np.ndarray:
        if not (np.isfinite(dt) and dt > 0.0):
            raise MotionError(f"dt must be a positive number of seconds, got {dt!r}")
        n = int(np.floor((self.t_end - self.t_start) / dt + 1e-9))
        return self.t_start + dt * np.arange(n + 1)


def default_scenario_path() -> Path:
    return default_config_dir() / "scenario_thesis.yaml"


def build_motion(data: Any, source: str = "<dict>") -> Motion:
    top = cs.mapping(data, "", ("parameters",), ("name",))
    params = cs.mapping(top["parameters"], "parameters", CONTROL_NAMES)
    laws = []
    for name in CONTROL_NAMES:
        k = f"parameters.{name}"
        p = cs.mapping(params[name], k, ("law", "waypoints"))
        law = cs.choice(p["law"], f"{k}.law", (SMOOTH, LINEAR))
        wps = p["waypoints"]
        if not isinstance(wps, list) or not wps:
            raise ConfigError(f"{k}.waypoints", "expected a non-empty list of [t, value] pairs")
        pairs = [cs.vector(w, f"{k}.waypoints[{i}]", 2) for i, w in enumerate(wps)]
        times = np.array([w[0] for w in pairs])
        if np.any(np.diff(times) <= 0.0):
            raise ConfigError(f"{k}.waypoints", f"times must increase strictly, got {times.tolist()}")
        laws.append(ParameterLaw(name, law, times, np.array([w[1] for w in pairs])))
    return Motion(tuple(laws), name=str(top.get("name", source)))


def load_motion(path: str | os.PathLike | None = None) -> Motion:
    path = Path(path) if path is not None else default_scenario_path()
    return cs.load_file(path, "scenario file", build_motion)


def check_motion_in_range(motion: Motion, model: Model) -> None:
    """Refuse a motion that leaves an actuator's range or a linkage's usable stroke.

    Exact and free of any sampling: between two waypoints both laws are
    monotone ((4.1)'s rate df/T (1 - cos 2 pi tau) keeps the sign of df, (4.2)
    is a line) and a parameter holds outside its waypoints, so its values fill
    exactly the span of its waypoints. The first parameter to leave its range
    is named, with the waypoint that lies outside and the time it crosses the
    limit (bisection on the monotone segment)."""
    ranges = model.admissible_ranges
    worst: tuple[float, str, int, float, float, float, float] | None = None
    for i, (act, law) in enumerate(zip(model.actuators, motion.laws, strict=True)):
        lo, hi = float(ranges[i][0]), float(ranges[i][1])
        values = np.asarray(law.values, dtype=float)
        bad = np.flatnonzero((values < lo - 1e-12) | (values > hi + 1e-12))
        if not bad.size:
            continue
        k = int(bad[0])
        crossing = float(law.times[k]) if k == 0 else _crossing(law, k, lo, hi)
        if worst is None or crossing < worst[0]:
            worst = (crossing, act.name, k, float(values[k]), float(law.times[k]), lo, hi)
    if worst is not None:
        crossing, name, k, value, tk, lo, hi = worst
        leaves = "" if k == 0 else f", leaving it at t = {crossing:.6g} s"
        raise ConfigError(f"parameters.{name}",
                          f"reaches {value:.6g} at t = {tk:.6g} s (waypoint {k + 1}), outside [{lo:.6g}, {hi:.6g}]"
                          f"{leaves}")


def _crossing(law: ParameterLaw, k: int, lo: float, hi: float) -> float:
    """The first time in (t_k-1, t_k] where the monotone segment towards waypoint k leaves [lo, hi]."""
    a, b = float(law.times[k - 1]), float(law.times[k])
    outside = law.values[k] > hi + 1e-12

    def out(t: float) -> bool:
        q = float(law.evaluate(np.array([t]))[0][0])
        return q > hi + 1e-12 if outside else q < lo - 1e-12

    for _ in range(80):  # halves the segment down to rounding whatever its length
        m = 0.5 * (a + b)
        if m <= a or m >= b:
            break
        a, b = (a, m) if out(m) else (m, b)
    return b
