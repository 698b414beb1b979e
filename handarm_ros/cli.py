"""``handarm``: the offline command-line tool (no ROS needed).

Subcommands:
  handarm scenario --out DIR [--config FILE] [--scenario FILE] [--dt S] [--no-plots] [--tables LIST]
                   [--tip-force FINGER FX FY FZ]... [--tip-moment FINGER MX MY MZ]... [--gravity GX GY GZ]
                   [--payload MASS X Y Z] [--no-dynamics] [--quiet]
      sample a scenario, compute the kinematics of chapters 4-5 and the
      inverse dynamics of chapter 6 by both methods, chunk by chunk, write
      DIR/joints.csv, DIR/points.csv, DIR/efforts.csv, DIR/reactions.csv as
      they are computed and the thesis-style PNGs, and print the actuator
      sizing table.
  handarm simulate --out DIR [--config FILE] [--scenario FILE] [--efforts FILE]
                   [--interp cubic|linear|previous] [--coupled] [--control-rate HZ] [--method M]
                   [--step S] [--rtol R] [--atol A] [--dt S] [--t-end T] [--backend numpy|fast|auto]
                   [LOADS] [--no-plots] [--quiet]
      direct dynamics of chapter 7: integrate the equations of motion under
      the inverse-dynamics efforts of the scenario (the round trip), a
      recorded effort table, or the actuator models driven by the scenario
      (--coupled), with end stops; stream DIR/joints.csv,
      DIR/imposed_vs_simulated.csv, DIR/efforts_applied.csv (and
      DIR/status.csv when coupled), write DIR/events.csv, figs. 7.1-7.13, and
      print the deviation from the scenario.
  handarm urdf [--config FILE] [--out FILE]
      print (or write) the URDF of the model.

Any length runs in bounded memory: the work goes in chunks of samples
(SCENARIO_CHUNK, SIMULATE_CHUNK), each table is streamed to a temporary file
renamed into place at the end (export.TableWriter), the sizing is carried
from chunk to chunk (sizing.Sizer) and the plots are drawn from at most
plots.PLOT_SAMPLES samples. The output size is estimated from the first
chunk: announced on stderr above ANNOUNCE_BYTES, refused when the disk
cannot hold it. Progress goes to stderr (Progress: a line rewritten in place
on a terminal, a plain line every 15 s otherwise, nothing with --quiet).

Errors the user can fix (a refused model or scenario, a loop that does not
assemble, a file that cannot be written, an absurd sample count) end with
one line ``handarm: error: <message>`` on stderr and exit code 2; valid but
implausible values give ``handarm: warning: ...`` lines and go on. Heavy
imports (numpy-based core, matplotlib) happen inside the subcommands, so
``handarm --help`` stays fast. A simulation whose integrator fails or stalls
writes what it has, prints the cause and exits with code 1 (130 on Ctrl-C).
A closed stdout pipe (``handarm ... | head``) silences the summary and
changes nothing else.

New subcommands: write ``_add_<name>(sub)`` that registers the parser and
sets ``func``, and list it in ``SUBCOMMANDS``.
"""
from __future__ import annotations

import argparse
import io
import math
import os
import re
import sys
import time
import warnings
from pathlib import Path

from . import __version__

PROG = "handarm"
EXIT_USAGE = 2
EXIT_FAILED = 1  # the work ran but did not complete (solver failure)
EXIT_INTERRUPTED = 130  # Ctrl-C, as a shell reports SIGINT
# A run of more samples is refused before any work: at ~25 kB of CSV a sample,
# it could not be written anyway (and --dt 1e-300 would ask for 1e299).
MAX_SAMPLES = 100_000_000


class CliError(Exception):
    """A one-line error for the user."""


def _error(message: str) -> int:
    print(f"{PROG}: error: {message}", file=sys.stderr)
    return EXIT_USAGE


def _os_message(exc: OSError) -> str:
    what = exc.strerror or str(exc)
    return f"{exc.filename}: {what}" if exc.filename else what


# --------------------------------------------------------------------------- scenario


def _add_scenario(sub):
    p = sub.add_parser(
        "scenario",
        help="run a motion scenario: kinematics and dynamics CSVs, actuator sizing, thesis-style plots",
        description="Sample a scenario (default: the thesis scenario of section 4.5), compute the "
                    "kinematics of every body, joint and point in one batched call and the inverse "
                    "dynamics of chapter 6 (Newton-Euler and virtual powers), write joints.csv, "
                    "points.csv, efforts.csv, reactions.csv and PNG plots (figs. 4.7-6.18) into --out, "
                    "and print the actuator sizing table (efforts and speeds against the ratings of "
                    "the model file).",
    )
    p.add_argument("--out", required=True, metavar="DIR", help="output directory (created if missing)")
    p.add_argument("--config", metavar="FILE", help="model YAML (default: config/handarm.yaml)")
    p.add_argument("--scenario", metavar="FILE", help="scenario YAML (default: config/scenario_thesis.yaml)")
    p.add_argument("--dt", type=float, default=1e-3, metavar="SECONDS",
                   help="sampling step in seconds (default: %(default)g)")
    p.add_argument("--no-plots", action="store_true", help="write the CSV files only")
    p.add_argument("--tables", type=_table_list, default=None, metavar="LIST",
                   help=f"comma-separated tables to write, of {', '.join(SCENARIO_TABLES)} (default: all; "
                        "points.csv is 60 %% of the output); the sizing uses every sample whatever is "
                        "written")
    _add_quiet(p)
    d = p.add_argument_group("dynamics and sizing")
    _add_load_options(d)
    d.add_argument("--no-dynamics", action="store_true",
                   help="kinematics only: no efforts.csv, reactions.csv, sizing table or chapter 6 plots")
    p.set_defaults(func=cmd_scenario)


SCENARIO_TABLES = ("joints", "points", "efforts", "reactions")


def _table_list(text):
    names = [x.strip().removesuffix(".csv") for x in text.split(",") if x.strip()]
    bad = [x for x in names if x not in SCENARIO_TABLES]
    if bad or not names:
        raise argparse.ArgumentTypeError(f"expected a comma-separated list of {', '.join(SCENARIO_TABLES)}, "
                                         f"got {text!r}")
    return tuple(dict.fromkeys(names))


def _add_quiet(p):
    p.add_argument("--quiet", "-q", action="store_true",
                   help="no progress line and no output-size notice on stderr (warnings and errors stay)")


def _add_load_options(d):
    d.add_argument("--tip-force", nargs=4, action="append", default=[], metavar=("FINGER", "FX", "FY", "FZ"),
                   help="constant force in N, global frame 0, applied at fingertip E of finger FINGER "
                        "(1 = thumb ... 5); repeatable, forces on the same finger add up")
    d.add_argument("--tip-moment", nargs=4, action="append", default=[], metavar=("FINGER", "MX", "MY", "MZ"),
                   help="constant moment in N m, global frame 0, applied to the distal phalanx of finger "
                        "FINGER at E; repeatable")
    d.add_argument("--gravity", nargs=3, metavar=("GX", "GY", "GZ"),
                   help="gravity in m/s^2, global frame 0 (default: the model's, 0 0 -9.81)")
    d.add_argument("--payload", nargs=4, metavar=("MASS", "X", "Y", "Z"),
                   help="point mass in kg rigidly fixed to the hand plate (body 7) at (X, Y, Z) m in "
                        "frame 7; it also moves the plate's centre of mass in points.csv")


def _numbers(values, option, what):
    """Finite floats from the strings of an option, or a one-line CliError."""
    try:
        out = [float(v) for v in values]
    except ValueError:
        raise CliError(f"{option}: {what} must be numbers, got {' '.join(values)!r}") from None
    if not all(math.isfinite(x) for x in out):
        raise CliError(f"{option}: {what} must be finite, got {' '.join(values)!r}")
    return out


# Plausibility of the load options: warned about, never refused (see core.model.implausible).
PLAUSIBLE_GRAVITY = 100.0  # m/s^2
PLAUSIBLE_PAYLOAD = 20.0  # kg
PLAUSIBLE_REACH = 2.0  # m from the plate's origin
PLAUSIBLE_TIP_FORCE = 1000.0  # N (the linear actuators stall at ~100 N)


def _warn(message):
    print(f"{PROG}: warning: {message}", file=sys.stderr)


def _scenario_loads(args):
    """(tip_force (5, 3) or None, tip_moment (5, 3) or None, gravity (3,) or None,
    payload (mass, com) or None) from the options, checked before any work is done."""
    dynamic = [o for o, v in (("--tip-force", args.tip_force), ("--tip-moment", args.tip_moment),
                              ("--gravity", args.gravity), ("--payload", args.payload)) if v]
    if getattr(args, "no_dynamics", False) and dynamic:
        raise CliError(f"{', '.join(dynamic)} need the dynamics: drop --no-dynamics")
    tips = []
    for option, entries, what in (("--tip-force", args.tip_force, "force FX FY FZ"),
                                  ("--tip-moment", args.tip_moment, "moment MX MY MZ")):
        tip = None
        for finger, *vec in entries:
            if finger.strip() not in {"1", "2", "3", "4", "5"}:
                raise CliError(f"{option}: FINGER must be 1, 2, 3, 4 or 5 (1 is the thumb), got {finger!r}")
            f = _numbers(vec, option, f"the {what} of finger {finger.strip()}")
            if math.hypot(*f) > PLAUSIBLE_TIP_FORCE:
                _warn(f"{option} on finger {finger.strip()}: |{_vec(f, '')[:-1].strip()}| = {math.hypot(*f):g} is "
                      f"over {PLAUSIBLE_TIP_FORCE:g} (N or N m)")
            tip = [[0.0] * 3 for _ in range(5)] if tip is None else tip
            d = int(finger) - 1
            tip[d] = [a + b for a, b in zip(tip[d], f)]
        tips.append(tip)
    gravity = None if args.gravity is None else _numbers(args.gravity, "--gravity", "GX GY GZ")
    if gravity is not None and math.hypot(*gravity) > PLAUSIBLE_GRAVITY:
        _warn(f"--gravity: {math.hypot(*gravity):g} m/s^2 is over {PLAUSIBLE_GRAVITY:g} m/s^2, "
              f"ten times the Earth's")
    payload = None
    if args.payload is not None:
        mass, *com = _numbers(args.payload, "--payload", "MASS X Y Z")
        if mass <= 0.0:
            raise CliError(f"--payload: MASS must be positive (kg), got {args.payload[0]!r}")
        if mass > PLAUSIBLE_PAYLOAD:
            _warn(f"--payload: {mass:g} kg is over {PLAUSIBLE_PAYLOAD:g} kg (grams written as kg?)")
        if math.hypot(*com) > PLAUSIBLE_REACH:
            _warn(f"--payload: ({', '.join(f'{x:g}' for x in com)}) is {math.hypot(*com):g} m from the "
                  f"plate origin, over {PLAUSIBLE_REACH:g} m (millimetres written as metres?)")
        payload = (mass, com)
    return tips[0], tips[1], gravity, payload


def _model_and_loads(args):
    """The model (with the payload, if any), the Loads, and their description."""
    import numpy as np

    from .core.dynamics import Loads, with_payload
    from .core.model import load_model

    tip_force, tip_moment, gravity, payload = _scenario_loads(args)
    model = load_model(args.config)
    if payload is not None:
        model = with_payload(model, payload[0], payload[1])
    loads = Loads(gravity=None if gravity is None else np.array(gravity),
                  tip_force=None if tip_force is None else np.array(tip_force),
                  tip_moment=None if tip_moment is None else np.array(tip_moment))
    text = [f"gravity {_vec(model.gravity if gravity is None else gravity, 'm/s^2')}"]
    if tip_force is not None:
        text += [f"tip force finger {d + 1} {_vec(f, 'N')}" for d, f in enumerate(tip_force) if any(f)]
    if tip_moment is not None:
        text += [f"tip moment finger {d + 1} {_vec(f, 'N m')}" for d, f in enumerate(tip_moment) if any(f)]
    if payload is not None:
        text.append(f"payload {payload[0]:g} kg at {_vec(payload[1], 'm')} in frame 7")
    return model, loads, text


def _grid(t0, t1, dt, end_option=None):
    """The output times t0, t0 + dt, ... ending on t1 (TimeGrid), or a CliError
    for a dt that is not a positive number or gives more than MAX_SAMPLES."""
    from .core.direct import TimeGrid

    if not (math.isfinite(dt) and dt > 0.0):
        raise CliError(f"--dt must be a positive number of seconds, got {dt:g}")
    count = TimeGrid.count(t0, t1, dt)
    if count > MAX_SAMPLES:
        raise CliError(f"--dt {dt:g} s over t = {t0:g} ... {t1:g} s{end_option or ''} makes {count:.3g} samples, "
                       f"more than {MAX_SAMPLES:,}: choose a larger --dt")
    return TimeGrid.spanning(t0, t1, dt)


def _last_step_note(grid):
    short = grid.t_last - (grid.t0 + grid.dt * (grid.n_regular - 1))
    return (f"note:     dt = {grid.dt:g} s does not divide the interval: the last step is {short:.6g} s, "
            f"so the last sample is the end, t = {grid.t_last:g} s")


def _methods_disagree(model, efforts_ne, diff) -> bool:
    """True when Newton-Euler and virtual powers differ beyond 1e-9 of the
    efforts of the same kind (servos in N m, linear actuators in N): an
    actuator whose effort is exactly zero at every sample (a single sample at
    rest) is compared with its kind's scale, not with zero."""
    import numpy as np

    servo = np.array([a.kind == "servo" for a in model.actuators])
    peak = np.abs(efforts_ne).max(axis=0) if efforts_ne.size else np.zeros(servo.size)
    for kind in (servo, ~servo):
        scale = max(float(peak[kind].max(initial=0.0)), 1e-12)
        if np.any(diff.max(axis=0)[kind] > 1e-9 * np.maximum(peak[kind], 1e-3 * scale)):
            return True
    return False


def _vec(v, unit):
    return "(" + ", ".join(f"{x:g}" for x in v) + f") {unit}"


# Samples per chunk: the virtual-power efforts hold ~0.5 MB a sample while they
# run, so 200 keep a chunk near 100 MB whatever the length of the scenario.
SCENARIO_CHUNK = 200
# Output size from which a notice is printed before the large write.
ANNOUNCE_BYTES = 200e6


def cmd_scenario(args) -> int:
    import numpy as np

    from .core.kinematics import kinematics, loop_residuals
    from .core.motion import check_motion_in_range, load_motion
    from .export import effort_columns, efforts_table, joint_columns, joints_table, point_columns, points_table, \
        reaction_columns, reactions_table
    from .plots import plot_indices, concat_rows, take_rows

    wall0 = time.perf_counter()
    if args.tables is not None and args.no_dynamics and set(args.tables) & {"efforts", "reactions"}:
        raise CliError("--tables efforts and reactions need the dynamics: drop --no-dynamics")
    model, loads, loads_text = _model_and_loads(args)
    motion = load_motion(args.scenario)
    grid = _grid(motion.t_start, motion.t_end, args.dt)
    # Range check at least as fine as the default 1 ms, whatever --dt is.
    check_motion_in_range(motion, model, dt=min(args.dt, 1e-3))
    dynamics = not args.no_dynamics
    tables = args.tables or (SCENARIO_TABLES if dynamics else SCENARIO_TABLES[:2])
    if dynamics:
        from .core.dynamics import efforts_virtual_power, inverse_dynamics
        from .sizing import Sizer, format_report

        sizer = Sizer(model)

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    layout = {"joints": (joint_columns(model), lambda kin, dyn, vp: joints_table(model, kin)[1]),
              "points": (point_columns(model), lambda kin, dyn, vp: points_table(model, kin)[1]),
              "efforts": (effort_columns(), lambda kin, dyn, vp: efforts_table(dyn.efforts, vp)[1]),
              "reactions": (reaction_columns(model), lambda kin, dyn, vp: reactions_table(model, dyn)[1])}
    progress = Progress("scenario", grid.t0, grid.t_end, quiet=args.quiet)
    keep = plot_indices(grid.size) if not args.no_plots else np.zeros(0, int)
    kept_t, kept_kin, kept_dyn, kept_vp, kept_qd = [], [], [], [], []
    residual, ne_vp, ne_peak = 0.0, None, None
    wall_kin = wall_dyn = 0.0
    first = last = None
    with _Tables(out, {name: layout[name][0] for name in tables}) as writers:
        for k0, k1 in grid.chunks(SCENARIO_CHUNK):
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
                sizer.add(t, dyn.efforts, qd)
                diff = np.abs(dyn.efforts - vp).max(axis=0)
                peak = np.abs(dyn.efforts).max(axis=0)
                ne_vp = diff if ne_vp is None else np.maximum(ne_vp, diff)
                ne_peak = peak if ne_peak is None else np.maximum(ne_peak, peak)
            residual = max([residual] + [float(np.max(r)) for r in loop_residuals(model, kin).values()])
            first = kin.jq[0].copy() if first is None else first
            last = kin.jq[-1].copy()
            for name in tables:
                writers.append(name, t, layout[name][1](kin, dyn, vp))
            sel = keep[(keep >= k0) & (keep < k1)] - k0
            if sel.size:
                kept_t.append(t[sel])
                kept_kin.append(take_rows(kin, sel))
                kept_qd.append(qd[sel])
                if dynamics:
                    kept_dyn.append(take_rows(dyn, sel))
                    kept_vp.append(vp[sel])
            if k0 == 0:
                writers.check_size(grid.size, quiet=args.quiet)
            progress.update(float(t[-1]))
        progress.close()
        written = writers.close()
    if dynamics:
        reports = sizer.reports()
    if not args.no_plots:
        from .plots import save_dynamics_plots, save_scenario_plots

        tp = np.concatenate(kept_t)
        kin_p = concat_rows(kept_kin)
        written += save_scenario_plots(out, tp, model, kin_p)
        if dynamics:
            written += save_dynamics_plots(out, tp, model, concat_rows(kept_dyn), np.concatenate(kept_vp),
                                           np.concatenate(kept_qd))
    wall = time.perf_counter() - wall0

    print(f"scenario: {motion.name}")
    print(f"model:    {model.source}")
    print(f"samples:  {grid.size}, t = {grid.t0:g} ... {grid.t_end:g} s, dt = {args.dt:g} s")
    if grid.t_last is not None:
        print(_last_step_note(grid))
    print("finger flexion theta13 (joint O13) start -> end [deg]:")
    for d in range(1, 6):
        j = model.joint_index(f"finger_{d}_joint_O13")
        # + 0.0 after rounding: print 0.000, not -0.000, for a -1e-15 rad start
        a0, a1 = (round(float(np.degrees(x[j])), 3) + 0.0 for x in (first, last))
        print(f"  finger {d}: {a0:8.3f} -> {a1:8.3f}")
    print(f"max loop-closure residual: {residual:.3g} m")
    if dynamics:
        print(f"loads:    {'; '.join(loads_text)}")
        servo = np.array([a.kind == "servo" for a in model.actuators])
        print(f"max |NE - VP| (Newton-Euler 6.1 vs virtual powers 6.2): "
              f"{ne_vp[servo].max():.2g} N m (servos), {ne_vp[~servo].max():.2g} N (linear)")
        if _methods_disagree(model, ne_peak[None], ne_vp[None]):
            print(f"{PROG}: warning: the two inverse-dynamics methods disagree beyond 1e-9 relative",
                  file=sys.stderr)
        print("actuator sizing (efforts and speeds of the scenario against the model's ratings):")
        print(format_report(reports))
    if keep.size and keep.size < grid.size:
        print(f"plots:    drawn from {keep.size} of the {grid.size} samples, evenly spaced (the CSVs and "
              f"the sizing have every sample)")
    _print_written(out, written)
    timing = f"kinematics {wall_kin:.3f} s" + ("" if not dynamics else f", dynamics {wall_dyn:.3f} s")
    print(f"wall time: {wall:.3f} s ({timing})")
    return 0


def _print_written(out, written):
    print(f"files written ({len(written)}) in {out}:")
    pngs = [p for p in written if p.suffix == ".png"]
    for p in written:
        if p.suffix != ".png":
            print(f"  {p.name}  ({_size(p.stat().st_size)})")
    if pngs:  # one line for the plots keeps the summary short
        print(f"  {len(pngs)} plots: {pngs[0].name} ... {pngs[-1].name}" if len(pngs) > 1 else f"  {pngs[0].name}")


def _size(n):
    return f"{n / 1e9:.2f} GB" if n >= 1e9 else f"{n / 1e6:.2f} MB"


class _Tables:
    """The CSV tables of a run, streamed chunk by chunk (export.TableWriter),
    with the output size estimated from the first chunk: announced before a
    large write, and refused (CliError) when it cannot fit on the disk. On an
    exception every table is dropped (no truncated file is left)."""

    def __init__(self, out: Path, columns: dict):
        from .export import TableWriter

        self.out = out
        self.writers = {}
        try:
            for name, cols in columns.items():
                self.writers[name] = TableWriter(out / f"{name}.csv", cols)
        except BaseException:
            self.abort()
            raise

    def append(self, name, t, data):
        self.writers[name].append(t, data)

    def append_labels(self, name, t, labels):
        self.writers[name].append_labels(t, labels)

    def estimate(self, total_rows):
        """Estimated final size in bytes, from the rows written so far."""
        out = 0.0
        for w in self.writers.values():
            if w.rows:
                header = len(",".join(w.header)) + 1
                out += header + (w.bytes - header) / w.rows * total_rows
        return out

    def check_size(self, total_rows, quiet=False):
        import shutil

        need = self.estimate(total_rows) - sum(w.bytes for w in self.writers.values())
        try:
            free = shutil.disk_usage(self.out).free
        except OSError:
            free = None
        names = ", ".join(f"{n}.csv" for n in self.writers)
        if free is not None and need > 0.95 * free:
            raise CliError(f"the tables ({names}) need about {_size(need)} more and only {_size(free)} are free "
                           f"in {self.out}: choose a larger --dt, fewer --tables, or another --out")
        if need > ANNOUNCE_BYTES and not quiet:
            print(f"{PROG}: writing about {_size(self.estimate(total_rows))} of CSV ({names}) into {self.out}",
                  file=sys.stderr)

    def close(self):
        paths = []
        try:
            for w in self.writers.values():
                paths.append(w.close())
        except BaseException:
            self.abort()
            raise
        return paths

    def abort(self):
        for w in self.writers.values():
            w.abort()

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is not None:
            self.abort()


class Progress:
    """Progress of a long run on stderr: simulated time reached, rate and ETA.

    On a terminal, one line rewritten in place about 4 times a second (a bar,
    the time reached, simulated seconds per wall second, the time left),
    cleared at the end; otherwise (a log, a pipe, a test) a plain line every
    PLAIN_INTERVAL s of wall time, none for a run shorter than that. Nothing
    with ``quiet``. The rate is measured from :meth:`start` (call it after a
    first-use compilation, which is not integration time)."""

    TTY_INTERVAL = 0.25
    PLAIN_INTERVAL = 15.0
    WIDTH = 24

    def __init__(self, what, t0, t1, quiet=False, stream=None):
        self.what, self.t0, self.t1 = what, float(t0), float(t1)
        self.stream = stream or sys.stderr
        self.quiet = quiet
        try:
            self.tty = bool(self.stream.isatty())
        except (AttributeError, ValueError):
            self.tty = False
        self.start()
        self.shown = False

    def start(self):
        self.wall0 = time.perf_counter()
        self.next = self.wall0 + (self.TTY_INTERVAL if self.tty else self.PLAIN_INTERVAL)

    def line(self, t, now=None):
        now = time.perf_counter() if now is None else now
        span = max(self.t1 - self.t0, 1e-300)
        done = min(max((t - self.t0) / span, 0.0), 1.0)
        wall = now - self.wall0
        rate = (t - self.t0) / wall if wall > 0 else 0.0
        eta = (self.t1 - t) / rate if rate > 0 else float("inf")
        text = (f"t = {t:.4g} of {self.t1:.4g} s ({100 * done:.0f} %), {rate:.3g} simulated s per wall s, "
                f"{_clock(wall)} elapsed, {_clock(eta)} left")
        if self.tty:
            bar = "#" * int(round(done * self.WIDTH))
            return f"{self.what} [{bar:<{self.WIDTH}}] {text}"
        return f"{PROG}: {self.what}: {text}"

    def update(self, t):
        if self.quiet:
            return
        now = time.perf_counter()
        if now < self.next:
            return
        self.next = now + (self.TTY_INTERVAL if self.tty else self.PLAIN_INTERVAL)
        try:
            if self.tty:
                self.stream.write("\r" + self.line(t, now) + "\033[K")
            else:
                self.stream.write(self.line(t, now) + "\n")
            self.stream.flush()
            self.shown = True
        except (OSError, ValueError):
            self.quiet = True

    def close(self):
        if self.shown and self.tty and not self.quiet:
            try:
                self.stream.write("\r\033[K")
                self.stream.flush()
            except (OSError, ValueError):
                pass
        self.shown = False


def _clock(seconds):
    if not math.isfinite(seconds):
        return "?"
    seconds = int(round(seconds))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


# --------------------------------------------------------------------------- simulate

BACKENDS = ("numpy", "fast", "auto")
INTERP_KINDS = ("cubic", "linear", "previous")
LIMITED_STATUSES = ("speed-limited", "torque-limited", "stalled")
RTOL_ROUND_TRIP = 1e-10
# Only for an error-controlled --method in the coupled mode: between the
# controllers' ticks its right-hand side is smooth.
RTOL_COUPLED = 1e-6
METHODS = ("DOP853", "RK45", "RK23", "LSODA", "Radau", "BDF", "RK4")
ATOL = 1e-12
# The actuator controllers of the coupled mode are sampled at this rate (Hz),
# and RK4 steps once per tick: 1 kHz is the rate of a digital servo's loop.
CONTROL_RATE = 1000.0
SIMULATE_CHUNK = 200  # output samples per chunk (their kinematics: ~40 kB each with numpy)
EVENTS_SHOWN = 12


def _add_simulate(sub):
    p = sub.add_parser(
        "simulate",
        help="direct dynamics (chapter 7): integrate the motion that efforts produce, compare with the scenario",
        description="Integrate the equations of motion of chapter 7 (A qdd + D = Q by (7.21)-(7.24)) and "
                    "compare the motion with the scenario's, like figs. 7.1-7.13. Efforts, by default: the "
                    "inverse dynamics of the scenario (the round trip: the simulated motion must reproduce "
                    "the imposed one; DOP853). The initial state is the scenario's q and qd at its start "
                    "(qd = 0 with --coupled), also with --efforts. A parameter reaching an end of its range "
                    "(a servo's mechanical range, a rod's usable stroke) stops there and is held until its "
                    "effort pulls it back (events.csv). Writes joints.csv (the format of `handarm scenario`), "
                    "imposed_vs_simulated.csv, efforts_applied.csv, events.csv, status.csv (--coupled) and "
                    "PNG plots into --out, streaming: memory does not grow with the duration. Exit code 1 if "
                    "the integration fails or stalls (what it computed is still written).",
    )
    p.add_argument("--out", required=True, metavar="DIR", help="output directory (created if missing)")
    p.add_argument("--config", metavar="FILE", help="model YAML (default: config/handarm.yaml)")
    p.add_argument("--scenario", metavar="FILE",
                   help="scenario YAML (default: config/scenario_thesis.yaml): the imposed motion, "
                        "the initial state and, with --coupled, the position commands")
    e = p.add_argument_group("efforts (default: inverse dynamics of the scenario, the round trip; past the "
                             "scenario's end, the efforts that hold its final pose)")
    e.add_argument("--efforts", metavar="FILE",
                   help="effort table CSV: column t [s] and per actuator <name>.effort_ne (the efforts.csv "
                        "of `handarm scenario`), <name>.effort (efforts_applied.csv) or <name>, in N m "
                        "(servos) or N (linear actuators); held at its first and last rows outside its times")
    e.add_argument("--interp", choices=INTERP_KINDS, metavar="{cubic,linear,previous}",
                   help="interpolation between the rows of --efforts: cubic spline (default), linear, "
                        "or previous (zero-order hold, as a controller applies them)")
    e.add_argument("--coupled", action="store_true",
                   help="coupled mode: the scenario is the position command of the 13 actuator models, "
                        "whose efforts depend on their motion (a too-weak servo lags); starts at rest; past "
                        "the scenario's end the commands hold its last waypoints")
    e.add_argument("--control-rate", type=float, metavar="HZ",
                   help=f"--coupled: rate of the actuators' digital controllers, which read the command and "
                        f"the position at each tick and hold their drive until the next (default: "
                        f"{CONTROL_RATE:g})")
    i = p.add_argument_group("integration")
    i.add_argument("--method", choices=METHODS,
                   help="integrator: a scipy one (error-controlled) or RK4 (fixed step) (default: DOP853; "
                        "RK4 with --coupled, one step per controller tick)")
    i.add_argument("--step", type=float, metavar="SECONDS",
                   help="RK4's fixed step (default: the controller period with --coupled, else 1 ms)")
    i.add_argument("--rtol", type=float, metavar="R",
                   help=f"relative tolerance of a scipy method (default: {RTOL_ROUND_TRIP:g}, {RTOL_COUPLED:g} "
                        f"with --coupled)")
    i.add_argument("--atol", type=float, default=ATOL, metavar="A",
                   help="absolute tolerance in rad, m, rad/s, m/s (default: %(default)g)")
    i.add_argument("--dt", type=float, default=1e-3, metavar="SECONDS",
                   help="output sampling step in seconds (default: %(default)g); the integrator chooses "
                        "its own steps; a dt that does not divide the interval adds its end as a last sample")
    i.add_argument("--t-end", type=float, metavar="T",
                   help="end time in s (default: the scenario's end; beyond it the scenario holds)")
    b = i.add_mutually_exclusive_group()
    b.add_argument("--backend", choices=BACKENDS, default="auto",
                   help="inverse dynamics inside the integrator: numpy (the reference), fast (the compiled "
                        "handarm_ros.core.fast) or auto (fast when importable, else numpy; the default)")
    b.add_argument("--fast", dest="backend", action="store_const", const="fast", help="same as --backend fast")
    _add_load_options(p.add_argument_group("loads (in the inverse dynamics of the round trip and in the "
                                           "direct dynamics alike)"))
    p.add_argument("--no-plots", action="store_true", help="write the CSV files only")
    _add_quiet(p)
    p.set_defaults(func=cmd_simulate)


def _effort_backend(name):
    """(efforts function for the integrator, description) of --backend."""
    from .core.direct import default_efforts_fn, efforts_numpy

    if name == "numpy":
        return efforts_numpy, "numpy (efforts_numpy)"
    if name == "fast":
        try:
            from .core.fast import efforts_fast
        except ImportError as exc:
            raise CliError(f"--backend fast: the compiled backend handarm_ros.core.fast is not available "
                           f"({' '.join(str(exc).split())}); use --backend numpy") from None
        return efforts_fast, "fast (efforts_fast)"
    fn = default_efforts_fn()
    return fn, f"auto -> {'fast' if fn is not efforts_numpy else 'numpy'} ({fn.__name__})"


def _prepare_backend(efforts_fn, model, loads, quiet) -> float:
    """Run the backend once on the shapes the integrator uses, so that a
    first-use compilation of the fast path (numba: ~20-30 s, cached on disk
    for later runs) is announced and not counted as integration time.
    Returns its wall time."""
    import numpy as np

    if getattr(efforts_fn, "__module__", "") != f"{__package__}.core.fast":
        return 0.0
    try:
        from .core import fast

        cached = os.path.exists(fast._dyn_serial._cache._cache_file._index_path)
    except Exception:  # noqa: BLE001 - numba's cache layout is not an API: assume not cached
        cached = False
    if not cached and not quiet:
        print(f"{PROG}: compiling the fast path (numba, first use: about 20-30 s; cached for later runs) ...",
              file=sys.stderr)
    z = np.zeros((14, 13))
    q = np.tile(np.mean(model.admissible_ranges, axis=1), (14, 1))
    w0 = time.perf_counter()
    efforts_fn(model, q, z, z, loads)
    spent = time.perf_counter() - w0
    if spent > 2.0 and not quiet:
        print(f"{PROG}: fast path {'compiled' if not cached else 'loaded'} in {spent:.1f} s (not counted as "
              f"integration time)", file=sys.stderr)
    return spent


def _positive(value, option):
    if value is not None and not (math.isfinite(value) and value > 0.0):
        raise CliError(f"{option} must be a positive number, got {value:g}")
    return value


def _simulation_times(motion, dt, t_end):
    """Output times t0, t0 + dt, ... up to the end (the scenario's, or --t-end):
    the very samples of `handarm scenario` for the same dt, and the end itself."""
    t0 = motion.t_start
    end = motion.t_end
    if t_end is not None:
        if not (math.isfinite(t_end) and t_end > t0):
            raise CliError(f"--t-end must be a time after the scenario's start t = {t0:g} s, got {t_end:g}")
        end = t_end
    elif end <= t0:
        raise CliError(f"the scenario spans no time (t = {t0:g} s only): give --t-end")
    return _grid(t0, end, dt, "" if t_end is None else " (--t-end)")


def _deviation_table(model, mq, mqd):
    """Lines of the largest |sim - imposed| of q and qd per parameter, and the overall max."""
    import numpy as np

    from .core.model import CONTROL_NAMES

    width = max(len(n) for n in CONTROL_NAMES) + 2
    lines = [f"  {'parameter':<{width}}{'max |q_sim - q|':<22}max |qd_sim - qd|"]
    kinds = [a.kind for a in model.actuators]
    for k, name in enumerate(CONTROL_NAMES):
        u, ud = ("rad", "rad/s") if kinds[k] == "servo" else ("m", "m/s")
        lines.append(f"  {name:<{width}}{f'{mq[k]:.3e} {u}':<22}{mqd[k]:.3e} {ud}")
    overall = []
    for kind, u, ud in (("servo", "rad", "rad/s"), ("linear", "m", "m/s")):
        idx = [k for k in range(len(kinds)) if kinds[k] == kind]
        if not idx:
            continue
        kq = idx[int(np.argmax(mq[idx]))]
        kqd = idx[int(np.argmax(mqd[idx]))]
        overall.append(f"{mq[kq]:.3e} {u} ({CONTROL_NAMES[kq]}), {mqd[kqd]:.3e} {ud} ({CONTROL_NAMES[kqd]})")
    lines.append("  overall max: " + "; ".join(overall))
    return lines


def _event_line(model, ev):
    unit, speed = ("rad", "rad/s") if model.actuators[ev.index].kind == "servo" else ("m", "m/s")
    if ev.kind == "stop":
        return (f"  t = {ev.t:.6g} s  {ev.name} stopped at its {ev.end} end {ev.position:.6g} {unit} "
                f"(hit at {ev.speed:+.4g} {speed})")
    return f"  t = {ev.t:.6g} s  {ev.name} released from its {ev.end} end: its effort pulls it back inside"


def cmd_simulate(args) -> int:
    import numpy as np

    from .core import direct
    from .core.direct import EffortInput, coupled_efforts, round_trip_efforts
    from .core.errors import HandarmError
    from .core.kinematics import kinematics
    from .core.model import CONTROL_NAMES
    from .core.motion import check_motion_in_range, load_motion
    from .export import joint_columns, joints_table, read_efforts_csv
    from .plots import concat_rows, plot_indices

    wall0 = time.perf_counter()
    # options first: refuse before any work
    if args.efforts and args.coupled:
        raise CliError("--efforts and --coupled exclude each other: the coupled mode computes the efforts "
                       "from the actuator models")
    if args.interp is not None and not args.efforts:
        raise CliError("--interp applies to an --efforts table only")
    if args.control_rate is not None and not args.coupled:
        raise CliError("--control-rate applies to --coupled only")
    _positive(args.rtol, "--rtol")
    _positive(args.atol, "--atol")
    _positive(args.step, "--step")
    _positive(args.control_rate, "--control-rate")
    method = args.method or ("RK4" if args.coupled else "DOP853")
    if args.step is not None and method != "RK4":
        raise CliError(f"--step is RK4's fixed step; --method {method} chooses its own steps")
    if args.rtol is not None and method == "RK4":
        raise CliError("--rtol applies to an error-controlled --method, not to RK4 (a fixed step: --step)")
    rtol = args.rtol if args.rtol is not None else (RTOL_COUPLED if args.coupled else RTOL_ROUND_TRIP)
    rate = args.control_rate or CONTROL_RATE
    step = args.step or (1.0 / rate if args.coupled else 1e-3)
    efforts_fn, backend = _effort_backend(args.backend)

    model, loads, loads_text = _model_and_loads(args)
    motion = load_motion(args.scenario)
    grid = _simulation_times(motion, args.dt, args.t_end)
    t0, t_end = grid.t0, grid.t_end
    check_motion_in_range(motion, model, dt=min(args.dt, 1e-3))
    q_start, qd_start, _ = (x[0] for x in motion.evaluate(np.array([t0])))
    notes = []

    if args.coupled:
        efforts = coupled_efforts(model, motion, control_rate=rate)
        qd_start = np.zeros_like(qd_start)
        mode = (f"coupled: the actuator models driven by the scenario as position commands, their controllers "
                f"sampled at {rate:g} Hz")
        start = f"q of the scenario at t = {t0:g} s, at rest (qd = 0)"
        imposed_label = "commanded"
        if t_end > motion.t_end:
            notes.append(f"past the scenario's end (t = {motion.t_end:g} s) the commands hold its last waypoints")
    elif args.efforts:
        kind = args.interp or "cubic"
        try:
            table_t, table_values, used = read_efforts_csv(args.efforts)
        except ValueError as exc:
            raise CliError(f"--efforts: {exc}") from None
        efforts = EffortInput.from_table(table_t, table_values, kind=kind)
        suffixes = sorted({c[len(n):] or "<name>" for c, n in zip(used, CONTROL_NAMES)})
        mode = (f"table {args.efforts} ({table_t.size} rows, t = {table_t[0]:g} ... {table_t[-1]:g} s, "
                f"columns {', '.join('*' + x if x != '<name>' else x for x in suffixes)}), {kind} interpolation")
        start = f"q, qd of the scenario at t = {t0:g} s"
        imposed_label = "imposed"
        if table_t[0] > t0 + 1e-12 or table_t[-1] < t_end - 1e-12:
            print(f"{PROG}: warning: --efforts covers t = {table_t[0]:g} ... {table_t[-1]:g} s, the simulation "
                  f"t = {t0:g} ... {t_end:g} s: the end values are held outside the table", file=sys.stderr)
    else:
        efforts = round_trip_efforts(model, motion, loads, efforts_fn=efforts_fn)
        mode = "round trip: the inverse dynamics of the scenario"
        start = f"q, qd of the scenario at t = {t0:g} s"
        imposed_label = "imposed"
        if t_end > motion.t_end:
            notes.append(f"past the scenario's end (t = {motion.t_end:g} s) the efforts are those that hold its "
                         f"final pose; a parameter still moving there coasts on until an end stop holds it")

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)  # fail on an unwritable --out before the long part
    compile_s = _prepare_backend(efforts_fn, model, loads, args.quiet)

    progress = Progress("simulate", t0, t_end, quiet=args.quiet)
    run = direct.DirectRun(model, efforts, (t0, t_end), q_start, qd_start, t_eval=grid, method=method, rtol=rtol,
                           atol=args.atol, efforts_fn=efforts_fn, loads=loads, step=step, chunk=SIMULATE_CHUNK,
                           progress=progress.update)
    columns = {
        "imposed_vs_simulated": [f"{n}.{s}" for n in CONTROL_NAMES
                                 for s in ("q_imposed", "q_sim", "qd_imposed", "qd_sim", "qdd_imposed", "qdd_sim")],
        "efforts_applied": [f"{n}.effort" for n in CONTROL_NAMES],
        "joints": joint_columns(model),
    }
    if args.coupled:
        columns["status"] = [f"{n}.status" for n in CONTROL_NAMES]
    keep = plot_indices(grid.size) if not args.no_plots else np.zeros(0, int)
    kept = []
    problems = []
    mq = np.zeros(len(CONTROL_NAMES))
    mqd = np.zeros(len(CONTROL_NAMES))
    limited = np.zeros(len(CONTROL_NAMES))
    n_out = 0
    last = None
    wall_out = 0.0  # writing the outputs (tables, kinematics of joints.csv), not integrating
    wall_sim0 = time.perf_counter()
    with _Tables(out, columns) as writers:
        for chunk in run.chunks():
            wall_out0 = time.perf_counter()
            ts = chunk.t
            imposed = motion.evaluate(ts)
            simulated = (chunk.q, chunk.qd, chunk.qdd)
            comparison = np.stack([x for pair in zip(imposed, simulated) for x in pair], -1)  # (K, 13, 6)
            writers.append("imposed_vs_simulated", ts, comparison.reshape(ts.size, -1))
            writers.append("efforts_applied", ts, chunk.efforts)
            if args.coupled:
                statuses = direct.actuator_status(model, ts, chunk.q, chunk.qd, motion, held=chunk.held)
                writers.append_labels("status", ts, statuses)
                limited += np.isin(statuses, LIMITED_STATUSES).sum(axis=0)
                last = (imposed[0][-1] - chunk.q[-1], statuses[-1])
            else:
                last = (imposed[0][-1] - chunk.q[-1], None)
            if "joints" in writers.writers:
                try:
                    kin = kinematics(model, chunk.q, chunk.qd, chunk.qdd)
                except (HandarmError, ValueError) as exc:
                    problems.append(f"joints.csv not written: the kinematics of the simulated motion failed at "
                                    f"t = {ts[0]:g} ... {ts[-1]:g} s: {' '.join(str(exc).split())}")
                    writers.writers.pop("joints").abort()
                else:
                    writers.append("joints", ts, joints_table(model, kin)[1])
            mq = np.maximum(mq, np.abs(chunk.q - imposed[0]).max(axis=0))
            mqd = np.maximum(mqd, np.abs(chunk.qd - imposed[1]).max(axis=0))
            sel = keep[(keep >= n_out) & (keep < n_out + ts.size)] - n_out
            if sel.size:
                kept.append([ts[sel]] + [np.array(x[sel]) for x in (*imposed, *simulated)])
            if n_out == 0:
                writers.check_size(grid.size, quiet=args.quiet)
            n_out += ts.size
            wall_out += time.perf_counter() - wall_out0
        progress.close()
        wall_sim = time.perf_counter() - wall_sim0 - wall_out
        written = writers.close()
    written.append(_write_events(out / "events.csv", run.events))
    if kept and not args.no_plots:
        from .plots import save_simulation_plots

        tp, *cols = (np.concatenate(c) for c in zip(*kept))
        written += save_simulation_plots(out, tp, model, tuple(cols[:3]), tuple(cols[3:]), imposed_label)
    wall = time.perf_counter() - wall0

    ts_last = run.t_reached
    span = ts_last - t0
    print(f"scenario: {motion.name}")
    print(f"model:    {model.source}")
    print(f"efforts:  {mode}")
    for note in notes:
        print(f"note:     {note}")
    print(f"initial state: {start}")
    print(f"backend:  {backend}")
    print(f"loads:    {'; '.join(loads_text)}")
    how = f"fixed step {step:g} s" if method == "RK4" else f"rtol {rtol:g}, atol {args.atol:g}"
    print(f"integrator: {method}, {how}; outputs every {args.dt:g} s, t = {t0:g} ... {t_end:g} s "
          f"({grid.size} samples)")
    if grid.t_last is not None:
        print(_last_step_note(grid))
    print(f"solver:   {run.message}" + ("" if run.success else f" (stopped at t = {ts_last:g} s)"))
    print(f"right-hand sides: {run.nfev} (each {len(CONTROL_NAMES) + 1} batched inverse dynamics)")
    sim_rate = span / wall_sim if wall_sim > 0 else float("inf")
    print(f"integration wall time: {wall_sim:.3f} s ({sim_rate:.3g} simulated s per wall s); with the "
          f"outputs {wall_sim + wall_out:.3f} s ({span / max(wall_sim + wall_out, 1e-300):.3g} simulated s per "
          f"wall s)" + (f"; fast path prepared in {compile_s:.1f} s before" if compile_s > 2.0 else ""))
    print(f"largest deviation from the {imposed_label} motion over t = "
          + (f"{t0:g} ... {ts_last:g} s:" if n_out else "(no samples):"))
    for line in _deviation_table(model, mq, mqd):
        print(line)
    if run.events:
        stops = sum(ev.kind == "stop" for ev in run.events)
        print(f"end stops: {stops} stop{'s' if stops != 1 else ''}, {len(run.events) - stops} release"
              f"{'s' if len(run.events) - stops != 1 else ''} (events.csv):")
        for ev in run.events[:EVENTS_SHOWN]:
            print(_event_line(model, ev))
        if len(run.events) > EVENTS_SHOWN:
            print(f"  ... {len(run.events) - EVENTS_SHOWN} more in events.csv")
    else:
        print("end stops: none reached")
    if args.coupled and n_out:
        width = max(len(n) for n in CONTROL_NAMES) + 2
        lag, final = last
        print(f"actuators (coupled): time limited (speed-, torque-limited or stalled) and the lag "
              f"command - position at t = {ts_last:g} s:")
        for k, name in enumerate(CONTROL_NAMES):
            unit = "rad" if model.actuators[k].kind == "servo" else "m"
            print(f"  {name:<{width}}limited {100.0 * limited[k] / n_out:5.1f} %   lag {lag[k]:+.4g} {unit}"
                  f"   final status: {final[k]}")
        print("  (torque-limited: the loop is at full voltage and the motor slower than asked: under load a")
        print("  motor cannot reach its no-load speed, so a motion at exactly that speed keeps it there)")
    for msg in problems:
        print(f"{PROG}: warning: {msg}", file=sys.stderr)
    _print_written(out, written)
    print(f"wall time: {wall:.3f} s (integration {wall_sim:.3f} s, outputs {wall_out:.3f} s)")
    if not run.success:
        print(f"{PROG}: error: {run.message}", file=sys.stderr)
        return EXIT_INTERRUPTED if run.interrupted else EXIT_FAILED
    return EXIT_FAILED if problems else 0


def _write_events(path, events):
    """events.csv: one row per end-stop event (t, parameter, event, end, position, speed)."""
    from .export import FLOAT_FORMAT, write_rows

    return write_rows(path, ("t", "parameter", "event", "end", "position", "speed"),
                      [(FLOAT_FORMAT % ev.t, ev.name, ev.kind, ev.end, FLOAT_FORMAT % ev.position,
                        FLOAT_FORMAT % ev.speed) for ev in events])


# --------------------------------------------------------------------------- urdf


def _add_urdf(sub):
    p = sub.add_parser("urdf", help="print or write the URDF of the model",
                       description="Generate the URDF of the model (the kinematic tree; loop-closing "
                                   "joints are not part of URDF).")
    p.add_argument("--config", metavar="FILE", help="model YAML (default: config/handarm.yaml)")
    p.add_argument("--out", metavar="FILE", help="write to FILE instead of standard output")
    p.set_defaults(func=cmd_urdf)


def cmd_urdf(args) -> int:
    from .core.model import load_model

    model = load_model(args.config)
    try:
        from .core.urdf import urdf_xml
    except ModuleNotFoundError as exc:
        if exc.name == f"{__package__}.core.urdf":
            raise CliError("URDF export is not available in this build (handarm_ros.core.urdf is missing)") \
                from None
        raise
    xml = urdf_xml(model)
    if args.out:
        out = Path(args.out)
        tmp = out.with_name(f".{out.name}.tmp")
        tmp.write_text(xml)
        tmp.replace(out)
        print(f"wrote {out}", file=sys.stderr)
    else:
        sys.stdout.write(xml if xml.endswith("\n") else xml + "\n")
    return 0


# --------------------------------------------------------------------------- main

# name -> function adding the subparser (and setting func). Later: bag tools.
SUBCOMMANDS = {
    "scenario": _add_scenario,
    "simulate": _add_simulate,
    "urdf": _add_urdf,
}


class _Parser(argparse.ArgumentParser):
    """ArgumentParser that reads "-9.81e0" and "-3e-2" as the numbers they are:
    argparse's own test for a negative number misses the exponent form and
    takes them for options ("expected 3 arguments")."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = NEGATIVE_NUMBER


NEGATIVE_NUMBER = re.compile(r"^-(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?$|^-(?:inf|infinity|nan)$", re.IGNORECASE)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog=PROG,
        description="Offline tools for the hand-arm robot: kinematics and dynamics of the thesis "
                    "scenario, direct-dynamics simulation, CSV export, plots, URDF.",
    )
    parser.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for add in SUBCOMMANDS.values():
        add(sub)
    return parser


class _PipeSafe(io.TextIOBase):
    """stdout that a closed pipe (``handarm ... | head -3``) silences instead
    of ending the run with "Broken pipe": the work and its files complete,
    the exit status is the command's. Each write is flushed, so the broken
    pipe shows here and not at interpreter exit."""

    def __init__(self, stream):
        super().__init__()
        self._stream = stream
        self.broken = False

    def write(self, text):
        if not self.broken:
            try:
                self._stream.write(text)
                self._stream.flush()
            except BrokenPipeError:
                self._silence()
        return len(text)

    def flush(self):
        if not self.broken:
            try:
                self._stream.flush()
            except BrokenPipeError:
                self._silence()

    def _silence(self):
        self.broken = True
        try:  # later flushes of the real stdout (at exit) go nowhere, quietly
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, self._stream.fileno())
            os.close(devnull)
        except (OSError, ValueError, io.UnsupportedOperation):
            pass

    def isatty(self):
        return False if self.broken else self._stream.isatty()

    def writable(self):
        return True


def _show_warning(message, category, filename, lineno, file=None, line=None):
    print(f"{PROG}: warning: {message}", file=sys.stderr)


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)  # usage errors: argparse exits 2 itself
    if args.command is None:
        parser.print_help(sys.stderr)
        return EXIT_USAGE
    from .core.errors import HandarmError

    stdout = sys.stdout
    sys.stdout = _PipeSafe(stdout)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("always", UserWarning)
            warnings.showwarning = _show_warning
            return int(args.func(args) or 0)
    except (HandarmError, CliError) as exc:
        return _error(str(exc))
    except BrokenPipeError:  # a pipe closed on stderr too: nothing left to tell
        return 0
    except OSError as exc:
        return _error(_os_message(exc))
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        sys.stdout = stdout


if __name__ == "__main__":
    sys.exit(main())
