"""Library orchestration of an offline scenario run: the code behind
``handarm scenario``, callable by the bag tools and the nodes alike.

:func:`run_scenario` samples a motion on a :class:`~handarm_ros.core.timegrid.TimeGrid`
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
from typing import TYPE_CHECKING, Any, Protocol
from collections.abc import Callable, Sequence

import numpy as np

from .core.dynamics import InverseDynamics, Loads, efforts_virtual_power, inverse_dynamics
from .core.kinematics import Kinematics, kinematics, loop_residuals
from .core.model import Model
from .core.motion import Motion
from .core.timegrid import TimeGrid

if TYPE_CHECKING:
    from . import export
    from .core.direct_run import DirectRun
    from .core.effort_inputs import EffortInput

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
                # the fused pass recomputes the chunk's kinematics: cheaper than handing the kinematics
                # above to a dynamics-only kernel (bench/bench_core.py measures both)
                dyn = inverse_dynamics(model, q, qd, qdd, loads)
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
        t, kin, qd, dyn, vp = zip(*self.kept, strict=True)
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
        self.tables: export.Tables | None = None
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


# --------------------------------------------------------------------------- simulation (chapter 7)

SIMULATION_MODES = ("round-trip", "table", "coupled")
LIMITED_STATUSES = ("speed-limited", "torque-limited", "stalled")
# Samples per output chunk of a simulation (their accelerations are one batched call).
SIMULATE_CHUNK = 200


@dataclass(frozen=True)
class SimulationSpec:
    """How to drive and integrate a simulation.

    mode: "round-trip" (the inverse dynamics of the motion: the simulated motion must reproduce it),
    "table" (``table`` = (t (K,), efforts (K, 13)) recorded efforts, interpolated by ``interp``) or
    "coupled" (the motion is the position command of the 13 actuator models, sampled at
    ``control_rate`` Hz; starts at rest). The integrator: ``method`` (a scipy one or "RK4"), ``rtol``,
    ``atol``, RK4's ``step`` (s)."""

    mode: str = "round-trip"
    table: tuple[np.ndarray, np.ndarray] | None = None
    table_name: str = "table"
    table_columns: str = ""  # which columns of the table were read, for the description
    interp: str = "cubic"
    control_rate: float = 1000.0
    method: str = "DOP853"
    rtol: float = 1e-10
    atol: float = 1e-12
    step: float = 1e-3


@dataclass(frozen=True)
class SimulationSetup:
    """A simulation ready to run: the efforts input and the initial state it implies, and how to say so."""

    model: Model
    motion: Motion
    grid: TimeGrid
    loads: Loads | None
    spec: SimulationSpec
    efforts: EffortInput
    q0: np.ndarray
    qd0: np.ndarray
    description: str  # what drives the motion
    start: str  # the initial state, in words
    imposed_label: str  # "imposed" or "commanded"
    notes: tuple[str, ...]  # what the user should know (what happens past the scenario's end)
    warnings: tuple[str, ...]  # what may not be what the user meant (a table shorter than the run)


def prepare_simulation(model: Model, motion: Motion, grid: TimeGrid, loads: Loads | None,
                       spec: SimulationSpec) -> SimulationSetup:
    """The efforts input of ``spec`` over ``grid``, the initial state (the motion's q, qd at the start;
    at rest when coupled) and its description."""
    from .core.coupling import coupled_efforts
    from .core.effort_inputs import EffortInput, round_trip_efforts

    if spec.mode not in SIMULATION_MODES:
        raise ValueError(f"simulation mode must be one of {', '.join(SIMULATION_MODES)}, got {spec.mode!r}")
    t0, t_end = grid.t0, grid.t_end
    q0, qd0, _ = (x[0] for x in motion.evaluate(np.array([t0])))
    notes, warnings = [], []
    if spec.mode == "coupled":
        efforts = coupled_efforts(model, motion, control_rate=spec.control_rate)
        qd0 = np.zeros_like(qd0)
        description = (f"coupled: the actuator models driven by the scenario as position commands, their "
                       f"controllers sampled at {spec.control_rate:g} Hz")
        start, label = f"q of the scenario at t = {t0:g} s, at rest (qd = 0)", "commanded"
        if t_end > motion.t_end:
            notes.append(f"past the scenario's end (t = {motion.t_end:g} s) the commands hold its last waypoints")
    elif spec.mode == "table":
        if spec.table is None:
            raise ValueError("a table simulation needs its table")
        tt, values = spec.table
        efforts = EffortInput.from_table(tt, values, kind=spec.interp)
        columns = f", columns {spec.table_columns}" if spec.table_columns else ""
        description = (f"table {spec.table_name} ({tt.size} rows, t = {tt[0]:g} ... {tt[-1]:g} s{columns}), "
                       f"{spec.interp} interpolation")
        start, label = f"q, qd of the scenario at t = {t0:g} s", "imposed"
        if tt[0] > t0 + 1e-12 or tt[-1] < t_end - 1e-12:
            warnings.append(f"{spec.table_name} covers t = {tt[0]:g} ... {tt[-1]:g} s, the simulation t = {t0:g} "
                            f"... {t_end:g} s: the end values are held outside the table")
    else:
        efforts = round_trip_efforts(model, motion, loads)
        description = "round trip: the inverse dynamics of the scenario"
        start, label = f"q, qd of the scenario at t = {t0:g} s", "imposed"
        if t_end > motion.t_end:
            notes.append(f"past the scenario's end (t = {motion.t_end:g} s) the efforts are those that hold its "
                         f"final pose; a parameter still moving there coasts on until an end stop holds it")
    return SimulationSetup(model, motion, grid, loads, spec, efforts, q0, qd0, description, start, label,
                           tuple(notes), tuple(warnings))


@dataclass(frozen=True)
class SimulationChunk:
    """Output samples ``k0 .. k0 + K - 1`` of a simulation at times ``t`` (K,): the imposed (or commanded)
    q, qd, qdd of the motion, the simulated ones, the efforts applied, which parameters were held at an end
    stop, the actuators' statuses (coupled only, (K, 13) strings) and the kinematics of the simulated motion
    (None once it could not be computed)."""

    k0: int
    t: np.ndarray
    imposed: tuple[np.ndarray, np.ndarray, np.ndarray]
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    efforts: np.ndarray
    held: np.ndarray
    statuses: np.ndarray | None
    kin: Kinematics | None


@dataclass
class SimulationResult:
    """Summary of a simulation. ``run`` is the direct_run.DirectRun (success, message, events, nfev,
    t_reached, interrupted)."""

    setup: SimulationSetup
    run: DirectRun
    samples: int = 0
    max_dq: np.ndarray = field(default_factory=lambda: np.zeros(13))  # max |q_sim - q| per parameter
    max_dqd: np.ndarray = field(default_factory=lambda: np.zeros(13))
    limited: np.ndarray = field(default_factory=lambda: np.zeros(13))  # samples speed-/torque-limited/stalled
    last_lag: np.ndarray | None = None  # command - position at the last output
    last_status: np.ndarray | None = None
    kinematics_failure: str | None = None  # why joints.csv stopped, if it did
    written: list[Path] = field(default_factory=list)
    wall_integration: float = 0.0
    wall_outputs: float = 0.0


def run_simulation(setup: SimulationSetup, sinks: Sequence[Any] = (), *, kinematics_outputs: bool = True,
                   progress: Callable[[float], None] | None = None,
                   chunk_size: int | None = None) -> SimulationResult:
    """Integrate the equations of motion (7.21)-(7.26) of ``setup`` with end stops (direct_run.DirectRun),
    streaming each output chunk to ``sinks`` (``open(setup)``, ``chunk(SimulationChunk)``, ``close()``,
    ``abort()``), with the kinematics of the simulated motion when ``kinematics_outputs``. A run that
    fails (the integrator, a loop leaving its assembly range, a non-finite state) or is interrupted ends
    with ``result.run.success`` False and its message; what was computed is still streamed."""
    from .core import direct_run
    from .core.coupling import actuator_status
    from .core.errors import HandarmError

    s, spec = setup, setup.spec
    run = direct_run.DirectRun(s.model, s.efforts, (s.grid.t0, s.grid.t_end), s.q0, s.qd0, t_eval=s.grid,
                           method=spec.method, rtol=spec.rtol, atol=spec.atol, loads=s.loads, step=spec.step,
                           chunk=chunk_size or SIMULATE_CHUNK, progress=progress)
    result = SimulationResult(setup, run)
    coupled = spec.mode == "coupled"
    opened: list[Any] = []
    wall0 = time.perf_counter()
    try:
        for sink in sinks:
            sink.open(setup)
            opened.append(sink)
        for c in run.chunks():
            w0 = time.perf_counter()
            imposed = s.motion.evaluate(c.t)
            statuses = actuator_status(s.model, c.t, c.q, c.qd, s.motion, held=c.held) if coupled else None
            kin = None
            if kinematics_outputs and result.kinematics_failure is None:
                try:
                    kin = kinematics(s.model, c.q, c.qd, c.qdd)
                except (HandarmError, ValueError) as exc:
                    result.kinematics_failure = (f"the kinematics of the simulated motion failed at t = {c.t[0]:g} "
                                                 f"... {c.t[-1]:g} s: {' '.join(str(exc).split())}")
            chunk = SimulationChunk(result.samples, c.t, imposed, c.q, c.qd, c.qdd, c.efforts, c.held, statuses,
                                    kin)
            for sink in sinks:
                sink.chunk(chunk)
            result.max_dq = np.maximum(result.max_dq, np.abs(c.q - imposed[0]).max(axis=0))
            result.max_dqd = np.maximum(result.max_dqd, np.abs(c.qd - imposed[1]).max(axis=0))
            result.last_lag = imposed[0][-1] - c.q[-1]
            if statuses is not None:
                result.limited += np.isin(statuses, LIMITED_STATUSES).sum(axis=0)
                result.last_status = statuses[-1]
            result.samples += c.t.size
            result.wall_outputs += time.perf_counter() - w0
        result.wall_integration = time.perf_counter() - wall0 - result.wall_outputs
        for sink in sinks:
            result.written += sink.close()
    except BaseException:
        for sink in opened:
            sink.abort()
        raise
    return result


class SimulationTables:
    """A sink writing a simulation's tables into ``out``: imposed_vs_simulated.csv, efforts_applied.csv,
    joints.csv (the layout of the scenario's; dropped, with the others kept, if the kinematics of the
    simulated motion fails) and status.csv (coupled)."""

    def __init__(self, out: Path, announce: Callable[[str], None] | None = None):
        self.out, self.announce = Path(out), announce
        self.tables: export.Tables | None = None
        self.size = 0

    def open(self, setup: SimulationSetup) -> None:
        from . import export
        from .core.model import CONTROL_NAMES

        columns = {
            "imposed_vs_simulated": [f"{n}.{s}" for n in CONTROL_NAMES
                                     for s in ("q_imposed", "q_sim", "qd_imposed", "qd_sim", "qdd_imposed",
                                               "qdd_sim")],
            "efforts_applied": [f"{n}.effort" for n in CONTROL_NAMES],
            "joints": export.joint_columns(setup.model),
        }
        if setup.spec.mode == "coupled":
            columns["status"] = [f"{n}.status" for n in CONTROL_NAMES]
        self.model, self.size = setup.model, setup.grid.size
        self.tables = export.Tables(self.out, columns)

    def chunk(self, c: SimulationChunk) -> None:
        from .export import joints_table

        w = self.tables
        assert w is not None
        simulated = (c.q, c.qd, c.qdd)
        comparison = np.stack([x for pair in zip(c.imposed, simulated, strict=True) for x in pair], -1)  # (K, 13, 6)
        w.append("imposed_vs_simulated", c.t, comparison.reshape(c.t.size, -1))
        w.append("efforts_applied", c.t, c.efforts)
        if c.statuses is not None:
            w.append_labels("status", c.t, c.statuses)
        if "joints" in w.writers:
            if c.kin is None:
                w.drop("joints")
            else:
                w.append("joints", c.t, joints_table(self.model, c.kin)[1])
        if c.k0 == 0:
            w.check_size(self.size, announce=self.announce)

    def close(self) -> list[Path]:
        return [] if self.tables is None else self.tables.close()

    def abort(self) -> None:
        if self.tables is not None:
            self.tables.abort()


class SimulationPlotSamples:
    """A sink keeping at most plots.PLOT_SAMPLES evenly spaced outputs for figs. 7.1-7.13."""

    def __init__(self) -> None:
        self.kept: list[list[np.ndarray]] = []
        self.keep = np.zeros(0, int)

    def open(self, setup: SimulationSetup) -> None:
        from .plots import plot_indices

        self.keep = plot_indices(setup.grid.size)

    def chunk(self, c: SimulationChunk) -> None:
        sel = self.keep[(self.keep >= c.k0) & (self.keep < c.k0 + c.t.size)] - c.k0
        if sel.size:
            self.kept.append([c.t[sel]] + [np.array(x[sel]) for x in (*c.imposed, c.q, c.qd, c.qdd)])

    def close(self) -> list[Path]:
        return []

    def abort(self) -> None:
        self.kept = []

    def save(self, out: Path, setup: SimulationSetup) -> list[Path]:
        from .plots import save_simulation_plots

        if not self.kept:
            return []
        tp, *cols = (np.concatenate(c) for c in zip(*self.kept, strict=True))
        return save_simulation_plots(out, tp, setup.model, tuple(cols[:3]), tuple(cols[3:]), setup.imposed_label)
