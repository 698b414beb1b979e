"""Library orchestration of an offline scenario run: the code behind
``handarm scenario``, callable by the bag tools and the nodes alike.

:func:`run_scenario` samples a motion on a :class:`~handarm_ros.core.direct.TimeGrid`
chunk by chunk, computes the kinematics of chapters 4-5 and (optionally) the
inverse dynamics of chapter 6 by both methods, hands each chunk to *sinks*
(CSV tables, plot samples, a bag writer, ...) and returns a
:class:`ScenarioResult` with the summary figures. Memory stays bounded by the
chunk size whatever the duration: nothing but the sinks' own state and the
running maxima is kept across chunks.

A sink is any object with ``open(setup)``, ``chunk(chunk)``, ``close() -> list[Path]``
and ``abort()``: :class:`ScenarioSetup` says what is coming, :class:`ScenarioChunk`
holds one chunk's arrays. On any exception (or Ctrl-C) every opened sink is
aborted, so that no truncated file is left behind.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Protocol, Sequence

import numpy as np

from .core.direct import TimeGrid
from .core.dynamics import InverseDynamics, Loads, efforts_virtual_power, inverse_dynamics
from .core.kinematics import Kinematics, kinematics, loop_residuals
from .core.model import Model
from .core.motion import Motion

# Samples per chunk: the virtual-power efforts hold ~0.5 MB a sample while they
# run, so 200 keep a chunk near 100 MB whatever the length of the scenario.
SCENARIO_CHUNK = 200
# Newton-Euler (6.1) and virtual powers (6.2) agree to rounding; beyond this
# relative gap one of them is wrong, and the user is told.
METHODS_RTOL = 1e-9


@dataclass(frozen=True)
class ScenarioSetup:
    """What a scenario run will produce, given to each sink's ``open``."""

    model: Model
    motion: Motion
    grid: TimeGrid
    loads: Loads | None
    dynamics: bool


@dataclass(frozen=True)
class ScenarioChunk:
    """One chunk of a run: samples ``k0 .. k1 - 1`` of the grid at times ``t`` (K,).

    ``q, qd, qdd`` (K, 13) are the control parameters of the motion laws (4.1)-(4.2);
    ``kin`` their kinematics (every body, joint and point); ``dyn`` the Newton-Euler
    inverse dynamics (6.1) and ``vp`` (K, 13) the virtual-power efforts (6.2), both
    None for a kinematics-only run."""

    k0: int
    k1: int
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    kin: Kinematics
    dyn: InverseDynamics | None
    vp: np.ndarray | None


class Sink(Protocol):
    def open(self, setup: ScenarioSetup) -> None: ...

    def chunk(self, chunk: ScenarioChunk) -> None: ...

    def close(self) -> list[Path]: ...

    def abort(self) -> None: ...


@dataclass
class ScenarioResult:
    """Summary of a run. Arrays over the 13 actuators are (13,)."""

    setup: ScenarioSetup
    first_jq: np.ndarray  # joint angles of the model's joints at the first sample
    last_jq: np.ndarray  # ... and at the last
    loop_residual: float  # largest loop-closure residual of any sample, m
    ne_vp_gap: np.ndarray | None  # max over samples of |NE - VP| per actuator (N m or N)
    effort_peak: np.ndarray | None  # max over samples of |NE| per actuator
    sizing: Any  # sizing.Sizer reports, or None without dynamics
    written: list[Path] = field(default_factory=list)
    wall_kinematics: float = 0.0
    wall_dynamics: float = 0.0

    @property
    def methods_disagree(self) -> bool:
        """True when Newton-Euler and virtual powers differ beyond METHODS_RTOL of
        the efforts of the same kind (servos in N m, linear actuators in N): an
        actuator whose effort is zero at every sample is compared with its kind's
        scale, not with zero."""
        if self.ne_vp_gap is None or self.effort_peak is None:
            return False
        servo = np.array([a.kind == "servo" for a in self.setup.model.actuators])
        peak, gap = self.effort_peak, self.ne_vp_gap
        for kind in (servo, ~servo):
            scale = max(float(peak[kind].max(initial=0.0)), 1e-12)
            if np.any(gap[kind] > METHODS_RTOL * np.maximum(peak[kind], 1e-3 * scale)):
                return True
        return False


def run_scenario(model: Model, motion: Motion, grid: TimeGrid, loads: Loads | None = None, *,
                 dynamics: bool = True, sinks: Sequence[Sink] = (),
                 progress: Callable[[float], None] | None = None,
                 chunk_size: int | None = None) -> ScenarioResult:
    """Run ``motion`` over ``grid`` through the kinematics and (``dynamics``) both
    inverse-dynamics methods, streaming every chunk to ``sinks``.

    ``chunk_size`` samples go through at once (default ``SCENARIO_CHUNK``);
    ``progress(t)`` is called after each chunk with the time reached. Returns the
    summary; the sinks' ``close()`` paths are in ``result.written`` in sink order."""
    setup = ScenarioSetup(model, motion, grid, loads, dynamics)
    sizer = None
    if dynamics:
        from .sizing import Sizer

        sizer = Sizer(model)
    opened: list[Sink] = []
    residual, gap, peak = 0.0, None, None
    first = last = None
    wall_kin = wall_dyn = 0.0
    try:
        for sink in sinks:
            sink.open(setup)
            opened.append(sink)
        for k0, k1 in grid.chunks(chunk_size or SCENARIO_CHUNK):
            t = grid.times(k0, k1)
            q, qd, qdd = motion.evaluate(t)
            w0 = time.perf_counter()
            kin = kinematics(model, q, qd, qdd)
            wall_kin += time.perf_counter() - w0
            dyn = vp = None
            if dynamics:
                w0 = time.perf_counter()
                dyn = inverse_dynamics(model, kin, loads)
                vp = efforts_virtual_power(model, q, qd, qdd, loads, kin=kin)
                wall_dyn += time.perf_counter() - w0
                assert sizer is not None
                sizer.add(t, dyn.efforts, qd)
                d = np.abs(dyn.efforts - vp).max(axis=0)
                p = np.abs(dyn.efforts).max(axis=0)
                gap = d if gap is None else np.maximum(gap, d)
                peak = p if peak is None else np.maximum(peak, p)
            residual = max([residual] + [float(np.max(r)) for r in loop_residuals(model, kin).values()])
            first = kin.jq[0].copy() if first is None else first
            last = kin.jq[-1].copy()
            chunk = ScenarioChunk(k0, k1, t, q, qd, qdd, kin, dyn, vp)
            for sink in sinks:
                sink.chunk(chunk)
            if progress is not None:
                progress(float(t[-1]))
        written: list[Path] = []
        for sink in sinks:
            written += sink.close()
    except BaseException:
        for sink in opened:
            sink.abort()
        raise
    assert first is not None and last is not None  # a TimeGrid has at least one sample
    return ScenarioResult(setup, first, last, residual, gap, peak,
                          None if sizer is None else sizer.reports(), written, wall_kin, wall_dyn)


class PlotSamples:
    """A sink that keeps at most ``plots.PLOT_SAMPLES`` evenly spaced samples
    of a run for its figures (the CSVs and the sizing have every sample)."""

    def __init__(self) -> None:
        self.kept: list[tuple] = []
        self.keep = np.zeros(0, int)
        self.size = 0

    def open(self, setup: ScenarioSetup) -> None:
        from .plots import plot_indices

        self.size = setup.grid.size
        self.keep = plot_indices(setup.grid.size)

    def chunk(self, c: ScenarioChunk) -> None:
        from .plots import take_rows

        sel = self.keep[(self.keep >= c.k0) & (self.keep < c.k1)] - c.k0
        if sel.size:
            self.kept.append((c.t[sel], take_rows(c.kin, sel), c.qd[sel],
                              None if c.dyn is None else take_rows(c.dyn, sel),
                              None if c.vp is None else c.vp[sel]))

    def close(self) -> list[Path]:
        return []

    def abort(self) -> None:
        self.kept = []

    def save(self, out: Path, setup: ScenarioSetup) -> list[Path]:
        """Draw the thesis-style figures of the kept samples into ``out``."""
        from .plots import concat_rows, save_dynamics_plots, save_scenario_plots

        if not self.kept:
            return []
        t, kin, qd, dyn, vp = zip(*self.kept)
        tp = np.concatenate(t)
        written = save_scenario_plots(out, tp, setup.model, concat_rows(list(kin)))
        if setup.dynamics:
            written += save_dynamics_plots(out, tp, setup.model, concat_rows(list(dyn)), np.concatenate(vp),
                                           np.concatenate(qd))
        return written




class CsvTables:
    """A sink writing the scenario's CSV tables (``joints``, ``points``, ``efforts``,
    ``reactions``: the layouts of :mod:`handarm_ros.export`) into ``out``, streamed
    (export.Tables); the output size is checked after the first chunk."""

    def __init__(self, out: Path, tables: Sequence[str], announce: Callable[[str], None] | None = None):
        self.out, self.names, self.announce = Path(out), tuple(tables), announce
        self.tables = None
        self.size = 0
        self.layout: dict = {}

    def open(self, setup: ScenarioSetup) -> None:
        from . import export

        m = setup.model
        self.layout = {
            "joints": (export.joint_columns(m), lambda c: export.joints_table(m, c.kin)[1]),
            "points": (export.point_columns(m), lambda c: export.points_table(m, c.kin)[1]),
            "efforts": (export.effort_columns(), lambda c: export.efforts_table(c.dyn.efforts, c.vp)[1]),
            "reactions": (export.reaction_columns(m), lambda c: export.reactions_table(m, c.dyn)[1]),
        }
        self.size = setup.grid.size
        self.tables = export.Tables(self.out, {n: self.layout[n][0] for n in self.names})

    def chunk(self, c: ScenarioChunk) -> None:
        assert self.tables is not None
        for name in self.names:
            self.tables.append(name, c.t, self.layout[name][1](c))
        if c.k0 == 0:
            self.tables.check_size(self.size, announce=self.announce)

    def close(self) -> list[Path]:
        return [] if self.tables is None else self.tables.close()

    def abort(self) -> None:
        if self.tables is not None:
            self.tables.abort()
