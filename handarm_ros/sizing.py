"""Actuator sizing: the 13 motor efforts of chapter 6 against the ratings, as a report.

ROS-free and matplotlib-free: numpy and the model only. :func:`size_actuators`
takes the efforts of one scenario (from
:func:`handarm_ros.core.dynamics.inverse_dynamics` or
:func:`~handarm_ros.core.dynamics.efforts_virtual_power`, in CONTROL_NAMES
order) and, optionally, the actuator rates, and compares them with the
ratings of each actuator's model in the model file (``actuators:``), by the
rule of :mod:`handarm_ros.core.rating` (the ratings, the ratios and the
tolerance :data:`~handarm_ros.core.rating.RATIO_TOL` live there):

* servos: |torque| against ``stall_torque`` (N m); with rates, |speed|
  against ``no_load_speed`` (rad/s) and the operating point against the DC
  motor's torque-speed line: at speed w a servo delivers at most
  ``stall_torque * (1 - |w| / no_load_speed)``. The torque-speed ratio is
  |torque| / that available torque (infinite at or beyond the no-load
  speed), and its worst value over the scenario is reported;
* linear actuators: |force| against ``nominal_force`` (N), with the ratio to
  ``stall_force`` reported alongside; with rates, |speed| against
  ``nominal_speed`` (m/s) and, beside the ratings, the force-speed line of
  the same DC motor, ``stall_force * (1 - |v| / nominal_speed)``.

An actuator "exceeds rating" when any of its ratios is above 1 (for a linear
actuator the force-speed line is reported, not counted: its ratings are
force and speed), to within RATIO_TOL, so a motion planned at exactly the
rated speed (the thesis' 15 mm/s) is not flagged by rounding; that same
motion is beyond the force-speed line under any load (no force is left at
the no-load speed), which the report explains with the speed the actuator
does reach. :class:`Sizer` sizes a scenario chunk by chunk, with the reports
of one call over all samples. :func:`format_report` renders the reports as a
fixed-width table for the terminal (:func:`number_text`,
:func:`percent_text` and :func:`table_lines` are its cells and layout, for
other tables of the same look).
"""
from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from .core.model import CONTROL_NAMES, Model
from .core.rating import LINEAR, SERVO, above, envelope_ratio, load_ratio, ratings, reachable_speed

OK = "ok"
EXCEEDS = "exceeds rating"

Intervals = tuple[tuple[float, float], ...]
Array = npt.NDArray[np.float64]


@dataclass(frozen=True)
class ActuatorReport:
    """Sizing of one actuator over a scenario.

    Efforts: ``peak`` = max |effort| (``unit``), reached first at ``t_peak``
    with the signed value ``effort_at_peak``; ``rating`` is the stall torque
    (servo) or nominal force (linear), ``ratio`` = peak / rating and
    ``intervals`` the [t_start, t_end] runs of samples where |effort| >
    rating. ``stall_force`` and ``stall_ratio`` (peak / stall force) are set
    for linear actuators only.

    Speed (None / empty without rates): ``peak_speed`` = max |rate|
    (``speed_unit``) at ``t_peak_speed``, against ``speed_rating`` (servo:
    no-load speed, linear: nominal speed), ``speed_ratio``,
    ``speed_intervals``.

    Torque-speed envelope (servos with rates only): ``envelope_ratio`` = max
    over samples of |torque| / (stall_torque (1 - |w| / no_load_speed)), at
    ``t_envelope``; ``envelope_intervals`` where it is above 1.

    Force-speed line (linear actuators with rates only): the same with the
    stall force and the nominal (no-load) speed, ``force_speed_ratio`` at
    ``t_force_speed``, ``force_speed_intervals``. Above 1 the actuator cannot
    keep that speed under that force: at full voltage it runs at
    nominal_speed (1 - |F| / stall_force), slower than asked, so it lags (what
    the coupled simulation reports as torque-limited). A motion planned at
    exactly the nominal speed (the thesis' 15 mm/s) is there under any load;
    the ratings are not exceeded, so it does not set the status.
    ``line_point`` = (|rate|, |effort|) where the rate asked is the largest
    multiple of the rate reachable under that effort, no-load speed
    (1 - |effort| / stall effort).

    ``status`` is :data:`OK` or :data:`EXCEEDS`; ``limited_by`` names the
    check with the worst ratio ('effort', 'speed' or 'torque-speed').
    """

    name: str
    kind: str
    model: str
    unit: str
    peak: float
    effort_at_peak: float
    t_peak: float
    rating: float
    ratio: float
    intervals: Intervals
    status: str
    limited_by: str
    worst_ratio: float
    stall_force: float | None = None
    stall_ratio: float | None = None
    speed_unit: str = ""
    speed_rating: float | None = None
    peak_speed: float | None = None
    t_peak_speed: float | None = None
    speed_ratio: float | None = None
    speed_intervals: Intervals = ()
    envelope_ratio: float | None = None
    t_envelope: float | None = None
    envelope_intervals: Intervals = ()
    force_speed_ratio: float | None = None
    t_force_speed: float | None = None
    force_speed_intervals: Intervals = ()
    line_point: tuple[float, float] | None = None

    @property
    def exceeds(self) -> bool:
        return self.status == EXCEEDS


def intervals(t: npt.ArrayLike, mask: npt.ArrayLike) -> Intervals:
    """Merge runs of consecutive samples where ``mask`` holds into
    ((t_start, t_end), ...), the times of each run's first and last sample."""
    tt = np.asarray(t, dtype=float).reshape(-1)
    mm = np.asarray(mask, dtype=bool).reshape(-1)
    if mm.shape != tt.shape:
        raise ValueError(f"mask of shape {mm.shape} for {tt.shape[0]} times")
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mm.astype(np.int8), [0]])))
    return tuple((float(tt[a]), float(tt[b - 1])) for a, b in zip(edges[::2], edges[1::2], strict=True))


def _check(values: npt.ArrayLike, n: int, name: str) -> Array:
    arr = np.asarray(values, dtype=float)
    if arr.shape != (n, len(CONTROL_NAMES)):
        raise ValueError(f"{name} must have shape (N, {len(CONTROL_NAMES)}) = ({n}, {len(CONTROL_NAMES)}), "
                         f"got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains non-finite values")
    return arr


def size_actuators(model: Model, t: npt.ArrayLike, efforts: npt.ArrayLike,
                   rates: npt.ArrayLike | None = None) -> list[ActuatorReport]:
    """Compare the efforts (N, 13) (N m, N; CONTROL_NAMES order) and, if
    given, the rates (N, 13) (rad/s, m/s) with each actuator's ratings in
    ``model.actuators``. Returns one :class:`ActuatorReport` per actuator,
    in CONTROL_NAMES order. (:class:`Sizer` does the same chunk by chunk.)"""
    sizer = Sizer(model)
    sizer.add(t, efforts, rates)
    return sizer.reports()


class _Runs:
    """The [t_start, t_end] runs of a mask over samples that arrive chunk by
    chunk: a run still open at the end of a chunk continues into the next."""

    def __init__(self) -> None:
        self.closed: list[tuple[float, float]] = []
        self.pending: tuple[float, float] | None = None

    def add(self, t: Array, mask: npt.NDArray[np.bool_]) -> None:
        iv = list(intervals(t, mask))
        if self.pending is not None:
            if iv and mask[0]:
                iv[0] = (self.pending[0], iv[0][1])
            else:
                self.closed.append(self.pending)
            self.pending = None
        if iv and mask[-1]:
            self.pending = iv.pop()
        self.closed.extend(iv)

    def result(self) -> Intervals:
        return tuple(self.closed + ([self.pending] if self.pending is not None else []))


class _Peak:
    """Largest value of a series and where it first occurs, chunk by chunk."""

    def __init__(self) -> None:
        self.value = -np.inf
        self.t: float | None = None
        self.k = 0  # index within the chunk of the last update, for the caller

    def add(self, t: Array, x: Array) -> bool:
        k = int(np.argmax(x))
        if x[k] > self.value or self.t is None:
            self.value, self.t, self.k = float(x[k]), float(t[k]), k
            return True
        return False


class Sizer:
    """:func:`size_actuators` over samples that arrive in chunks: peaks, their
    times and the exceedance runs are carried from one chunk to the next, so
    a scenario of any length is sized in the memory of one chunk, with the
    same reports as one call over all samples."""

    def __init__(self, model: Model) -> None:
        self.ratings = ratings(model)
        self.n = 0
        self.with_rates: bool | None = None
        m = len(CONTROL_NAMES)
        self.effort = [_Peak() for _ in range(m)]
        self.at_peak = [0.0] * m
        self.speed = [_Peak() for _ in range(m)]
        self.line = [_Peak() for _ in range(m)]  # worst ratio to the torque- (force-) speed line
        self.shortfall = [_Peak() for _ in range(m)]  # worst |rate| / rate reachable under that effort
        self.line_point: list[tuple[float, float]] = [(0.0, 0.0)] * m  # (|rate|, |effort|) there
        self.runs = {c: [_Runs() for _ in range(m)] for c in ("effort", "speed", "line")}

    def add(self, t: npt.ArrayLike, efforts: npt.ArrayLike, rates: npt.ArrayLike | None = None) -> None:
        """Samples t (K,) with their efforts (K, 13) and, if sizing speeds, rates (K, 13)."""
        tt = np.asarray(t, dtype=float).reshape(-1)
        k = tt.shape[0]
        if k == 0:
            return
        if not np.all(np.isfinite(tt)):
            raise ValueError("t contains non-finite values")
        e = _check(efforts, k, "efforts")
        w_all = None if rates is None else _check(rates, k, "rates")
        if self.with_rates is None:
            self.with_rates = w_all is not None
        elif self.with_rates != (w_all is not None):
            raise ValueError("rates must be given with every chunk or with none")
        self.n += k
        for i, r in enumerate(self.ratings):
            x = e[:, i]
            if self.effort[i].add(tt, np.abs(x)):
                self.at_peak[i] = float(x[self.effort[i].k])
            self.runs["effort"][i].add(tt, above(load_ratio(x, r.effort)))
            if w_all is None:
                continue
            w = w_all[:, i]
            self.speed[i].add(tt, np.abs(w))
            self.runs["speed"][i].add(tt, above(load_ratio(w, r.speed)))
            env = envelope_ratio(x, w, r.stall, r.speed)
            self.line[i].add(tt, env)
            self.runs["line"][i].add(tt, above(env))
            # the same line in speed: |rate| / the rate reachable under |effort|
            reach = reachable_speed(x, r.stall, r.speed)
            with np.errstate(divide="ignore", invalid="ignore"):
                short = np.where(reach > 0.0, np.abs(w) / reach, np.where(np.abs(w) > 0.0, np.inf, 0.0))
            if self.shortfall[i].add(tt, short):
                j = self.shortfall[i].k
                self.line_point[i] = (float(abs(w[j])), float(abs(x[j])))

    def reports(self) -> list[ActuatorReport]:
        if self.n == 0:
            raise ValueError("no samples to size")
        out = []
        for i, r in enumerate(self.ratings):
            unit, speed_unit = r.units
            peak = self.effort[i].value
            fields: dict[str, Any] = dict(
                name=r.name, kind=r.kind, model=r.model, unit=unit, peak=peak,
                effort_at_peak=self.at_peak[i], t_peak=self.effort[i].t, rating=r.effort, ratio=peak / r.effort,
                intervals=self.runs["effort"][i].result(), speed_unit=speed_unit, speed_rating=r.speed,
            )
            ratios = {"effort": fields["ratio"]}
            if r.kind == LINEAR:
                fields["stall_force"] = r.stall
                fields["stall_ratio"] = peak / r.stall
            if self.with_rates:
                speed = self.speed[i].value
                fields.update(peak_speed=speed, t_peak_speed=self.speed[i].t, speed_ratio=speed / r.speed,
                              speed_intervals=self.runs["speed"][i].result(), line_point=self.line_point[i])
                ratios["speed"] = fields["speed_ratio"]
                line = dict(ratio=self.line[i].value, t=self.line[i].t, iv=self.runs["line"][i].result())
                if r.kind == SERVO:
                    fields.update(envelope_ratio=line["ratio"], t_envelope=line["t"], envelope_intervals=line["iv"])
                    ratios["torque-speed"] = fields["envelope_ratio"]
                else:  # reported beside the ratings, not part of the status (see ActuatorReport)
                    fields.update(force_speed_ratio=line["ratio"], t_force_speed=line["t"],
                                  force_speed_intervals=line["iv"])
            limited_by = max(ratios, key=lambda k: ratios[k])
            worst = ratios[limited_by]
            out.append(ActuatorReport(status=EXCEEDS if above(worst) else OK, limited_by=limited_by,
                                      worst_ratio=worst, **fields))
        return out


# --------------------------------------------------------------------------- the table


def number_text(x: float | None, unit: str = "") -> str:
    """A number to four significant digits, with its unit; "-" for None."""
    if x is None:
        return "-"
    s = f"{x:.4g}"
    return f"{s} {unit}" if unit else s


def percent_text(r: float | None) -> str:
    """A ratio as a percentage ("735%", "1.2%"); "inf", "-" for None."""
    if r is None:
        return "-"
    if not np.isfinite(r):
        return "inf"
    p = 100.0 * r
    return f"{p:.0f}%" if p >= 9.95 else f"{p:#.2g}%"


def _time(x: float | None) -> str:
    return "-" if x is None else f"{x:.3f}"


def _spans(iv: Intervals, limit: int = 3) -> str:
    shown = ", ".join(f"{a:.3f}-{b:.3f}" if a != b else f"{a:.3f}" for a, b in iv[:limit])
    more = len(iv) - limit
    return shown + (f" (+{more} more)" if more > 0 else "") + " s"


def table_lines(header: Sequence[str], units: Sequence[str], rows: Sequence[Sequence[object]]) -> list[str]:
    """Fixed-width lines: names, units, a rule, then the rows. The first and
    last columns (name, status) are left-aligned, the numbers right-aligned."""
    widths = [max(len(str(c)) for c in col) for col in zip(header, units, *rows, strict=True)]

    def line(cells: Sequence[object]) -> str:
        last = len(cells) - 1
        return "  ".join(str(c).ljust(w) if i in (0, last) else str(c).rjust(w)
                         for i, (c, w) in enumerate(zip(cells, widths, strict=True))).rstrip()

    return [line(header), line(units), "  ".join("-" * w for w in widths), *(line(r) for r in rows)]


def _mm(x: float | None) -> float | None:
    return None if x is None else 1e3 * x


def format_report(reports: Iterable[ActuatorReport]) -> str:
    """The reports as fixed-width text: one table for the servos, one for the
    linear actuators, then one line per exceeding actuator with the time
    spans of each exceeded check, and one per linear actuator beyond its
    force-speed line with the speed it reaches under its load there."""
    num, pct = number_text, percent_text
    reports = list(reports)
    lines: list[str] = []
    servos = [r for r in reports if r.kind == SERVO]
    linear = [r for r in reports if r.kind == LINEAR]
    if servos:
        header: tuple[str, ...] = ("servo", "peak |M|", "at t", "stall M", "load", "peak |w|", "no-load w",
                                   "speed", "torque-speed", "status")
        units: tuple[str, ...] = ("", "N m", "s", "N m", "", "rad/s", "rad/s", "", "", "")
        rows: list[tuple[object, ...]] = [
            (r.name, num(r.peak), _time(r.t_peak), num(r.rating), pct(r.ratio), num(r.peak_speed),
             num(r.speed_rating), pct(r.speed_ratio), pct(r.envelope_ratio), r.status)
            for r in servos]
        lines += table_lines(header, units, rows)
    if linear:
        if lines:
            lines.append("")
        header = ("linear actuator", "peak |F|", "at t", "nominal F", "load", "stall F", "of stall",
                  "peak |v|", "nominal v", "speed", "force-speed", "status")
        units = ("", "N", "s", "N", "", "N", "", "mm/s", "mm/s", "", "", "")
        rows = [(r.name, num(r.peak), _time(r.t_peak), num(r.rating), pct(r.ratio), num(r.stall_force),
                 pct(r.stall_ratio), num(_mm(r.peak_speed)), num(_mm(r.speed_rating)), pct(r.speed_ratio),
                 pct(r.force_speed_ratio), r.status)
                for r in linear]
        lines += table_lines(header, units, rows)
    if lines:
        lines.append("load = peak |effort| / rating, speed = peak |rate| / rated speed, torque-speed =")
        lines.append("worst |M| / M available at that speed, stall M (1 - |w| / no-load w); force-speed =")
        lines.append("worst |F| / F available at that speed, stall F (1 - |v| / nominal v)")
    notes = []
    for r in reports:
        parts: list[str] = []
        if r.intervals:
            parts.append(f"|effort| > {num(r.rating, r.unit)} at {_spans(r.intervals)}")
        if r.speed_intervals:
            parts.append(f"|speed| > {num(r.speed_rating, r.speed_unit)} at {_spans(r.speed_intervals)}")
        if r.envelope_intervals:
            parts.append(f"beyond the torque-speed line at {_spans(r.envelope_intervals)}")
        if parts and r.exceeds:
            notes.append(f"  {r.name}: " + "; ".join(parts))
    slow = [r for r in linear if r.force_speed_intervals]
    slow_notes = []
    for r in slow:
        assert r.line_point is not None and r.speed_rating is not None and r.stall_force is not None
        v, f = r.line_point
        reach = max(float(reachable_speed(f, r.stall_force, r.speed_rating)), 0.0)
        slow_notes.append(f"  {r.name}: at {_spans(r.force_speed_intervals)}; asked {num(1e3 * v)} mm/s under "
                          f"{num(f)} N, it reaches {num(1e3 * reach)} mm/s ({pct(1.0 - reach / v)} slow)")
    n_bad = sum(r.exceeds for r in reports)
    lines.append("")
    lines.append(f"{n_bad} of {len(reports)} actuators exceed their rating" + (":" if notes else "."))
    lines += notes
    if slow_notes:
        lines.append(f"{len(slow)} linear actuator{'s are' if len(slow) > 1 else ' is'} beyond the force-speed line: "
                     "asked for a speed they cannot keep")
        lines.append("under that force, they run at full voltage, slower, and lag (what `handarm simulate "
                     "--coupled` reports")
        lines.append("as torque-limited); a motion at exactly the nominal (no-load) speed is there under "
                     "any load:")
        lines += slow_notes
    return "\n".join(lines)
