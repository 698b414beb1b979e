"""What the subcommands share: exit codes, the one-line errors and warnings,
the load options (tips, gravity, payload) with their checks, the time grid,
the progress line and the summary of the files written."""
from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, TextIO, TypeAlias

from .errors import CliError

if TYPE_CHECKING:  # the heavy modules stay out of `handarm --help`
    from ..core.timegrid import TimeGrid
    from ..core.dynamics import Loads
    from ..core.model import Model
    from ..core.motion import Motion
    from ..outputs import PathArg

# What every subcommand's register(sub) adds its parser to (argparse's own name for it is private).
Subparsers: TypeAlias = "argparse._SubParsersAction[argparse.ArgumentParser]"
# What the options are added to: a parser or one of its groups.
Options: TypeAlias = "argparse.ArgumentParser | argparse._ArgumentGroup"

# What parse_loads gives: tip forces and moments (5 fingers x 3) or None, the gravity (3) or None,
# and the payload (mass, centre of mass (3)) or None.
TipLoads = list[list[float]] | None

PROG = "handarm"
EXIT_USAGE = 2
EXIT_FAILED = 1  # the work ran but did not complete (solver failure)
EXIT_INTERRUPTED = 130  # Ctrl-C, as a shell reports SIGINT
EXIT_TERMINATED = 143  # SIGTERM, as a shell reports it
# A run of more samples is refused before any work: at ~25 kB of CSV a sample,
# it could not be written anyway (and --dt 1e-300 would ask for 1e299).
MAX_SAMPLES = 100_000_000


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where the program is, so that it unwinds as from Ctrl-C
    (temporary files removed, a simulation's outputs kept)."""

    received = False

    def __init__(self, *args: object) -> None:
        super().__init__(*args)
        Terminated.received = True


def error(message: str) -> int:
    print(f"{PROG}: error: {message}", file=sys.stderr)
    return EXIT_USAGE


def os_message(exc: OSError) -> str:
    what = exc.strerror or str(exc)
    return f"{exc.filename}: {what}" if exc.filename else what


def output_dir(path: PathArg | None, option: str = "--out") -> Path:
    """An output directory checked before any work (outputs.output_dir), as a CliError."""
    from ..errors import PathError
    from ..outputs import output_dir as checked

    try:
        return checked(path, option)
    except PathError as exc:
        raise CliError(str(exc)) from None


def output_file(path: PathArg | None, option: str = "--out") -> Path:
    from ..errors import PathError
    from ..outputs import output_file as checked

    try:
        return checked(path, option)
    except PathError as exc:
        raise CliError(str(exc)) from None


def input_file(path: PathArg | None, role: str, option: str | None = None) -> Path:
    """A regular file to read (outputs.input_file), as a CliError naming it and its role."""
    from ..errors import PathError
    from ..outputs import input_file as checked

    try:
        return checked(path, role)
    except PathError as exc:
        raise CliError(f"{option}: {exc}" if option else str(exc)) from None


def add_config(p: Options) -> None:
    p.add_argument("--config", metavar="FILE", help="model YAML (default: config/handarm.yaml)")


def add_quiet(p: Options) -> None:
    p.add_argument("--quiet", "-q", action="store_true",
                   help="no progress line and no output-size notice on stderr (warnings and errors stay)")


def add_load_options(d: Options) -> None:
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


def numbers(values: Sequence[str], option: str, what: str) -> list[float]:
    """Finite floats from the strings of an option, or a one-line CliError."""
    try:
        out = [float(v) for v in values]
    except ValueError:
        raise CliError(f"{option}: {what} must be numbers, got {' '.join(values)!r}") from None
    if not all(math.isfinite(x) for x in out):
        raise CliError(f"{option}: {what} must be finite, got {' '.join(values)!r}")
    if any(abs(x) > MAX_MAGNITUDE for x in out):
        raise CliError(f"{option}: {what} must be at most {MAX_MAGNITUDE:g} in magnitude, got {' '.join(values)!r}")
    return out


MAX_MAGNITUDE = 1e15  # = core.config_schema.MAX_MAGNITUDE: the bound of every number of a model file


# Plausibility of the load options: warned about, never refused (see core.loader.implausible).
PLAUSIBLE_GRAVITY = 100.0  # m/s^2
PLAUSIBLE_PAYLOAD = 20.0  # kg
PLAUSIBLE_REACH = 2.0  # m from the plate's origin
PLAUSIBLE_TIP_FORCE = 1000.0  # N (the linear actuators stall at ~100 N)


def warn(message: str) -> None:
    print(f"{PROG}: warning: {message}", file=sys.stderr)


def parse_loads(args: argparse.Namespace) -> tuple[TipLoads, TipLoads, list[float] | None,
                                                 tuple[float, list[float]] | None]:
    """(tip_force (5, 3) or None, tip_moment (5, 3) or None, gravity (3,) or None,
    payload (mass, com) or None) from the options, checked before any work is done."""
    dynamic = [o for o, v in (("--tip-force", args.tip_force), ("--tip-moment", args.tip_moment),
                              ("--gravity", args.gravity), ("--payload", args.payload)) if v]
    if getattr(args, "no_dynamics", False) and dynamic:
        raise CliError(f"{', '.join(dynamic)} need the dynamics: drop --no-dynamics")
    tips: list[TipLoads] = []
    for option, entries, what in (("--tip-force", args.tip_force, "force FX FY FZ"),
                                  ("--tip-moment", args.tip_moment, "moment MX MY MZ")):
        tip: TipLoads = None
        for finger, *vec in entries:
            if finger.strip() not in {"1", "2", "3", "4", "5"}:
                raise CliError(f"{option}: FINGER must be 1, 2, 3, 4 or 5 (1 is the thumb), got {finger!r}")
            f = numbers(vec, option, f"the {what} of finger {finger.strip()}")
            if math.hypot(*f) > PLAUSIBLE_TIP_FORCE:
                size = vector_text(f, "")[:-1].strip()
                warn(f"{option} on finger {finger.strip()}: |{size}| = {math.hypot(*f):g} is "
                     f"over {PLAUSIBLE_TIP_FORCE:g} (N or N m)")
            tip = [[0.0] * 3 for _ in range(5)] if tip is None else tip
            d = int(finger) - 1
            tip[d] = [a + b for a, b in zip(tip[d], f, strict=True)]
        tips.append(tip)
    gravity = None if args.gravity is None else numbers(args.gravity, "--gravity", "GX GY GZ")
    if gravity is not None and math.hypot(*gravity) > PLAUSIBLE_GRAVITY:
        warn(f"--gravity: {math.hypot(*gravity):g} m/s^2 is over {PLAUSIBLE_GRAVITY:g} m/s^2, "
              f"ten times the Earth's")
    payload = None
    if args.payload is not None:
        mass, *com = numbers(args.payload, "--payload", "MASS X Y Z")
        if mass <= 0.0:
            raise CliError(f"--payload: MASS must be positive (kg), got {args.payload[0]!r}")
        if mass > PLAUSIBLE_PAYLOAD:
            warn(f"--payload: {mass:g} kg is over {PLAUSIBLE_PAYLOAD:g} kg (grams written as kg?)")
        if math.hypot(*com) > PLAUSIBLE_REACH:
            warn(f"--payload: ({', '.join(f'{x:g}' for x in com)}) is {math.hypot(*com):g} m from the "
                  f"plate origin, over {PLAUSIBLE_REACH:g} m (millimetres written as metres?)")
        payload = (mass, com)
    return tips[0], tips[1], gravity, payload


def model_and_loads(args: argparse.Namespace) -> tuple[Model, Loads, list[str]]:
    """The model (with the payload, if any), the Loads, and their description."""
    import numpy as np

    from ..core.dynamics import Loads, with_payload
    from ..core.loader import load_model

    tip_force, tip_moment, gravity, payload = parse_loads(args)
    model = load_model(args.config)
    if payload is not None:
        model = with_payload(model, payload[0], payload[1])
    loads = Loads(gravity=None if gravity is None else np.array(gravity),
                  tip_force=None if tip_force is None else np.array(tip_force),
                  tip_moment=None if tip_moment is None else np.array(tip_moment))
    text = [f"gravity {vector_text(model.gravity if gravity is None else gravity, 'm/s^2')}"]
    if tip_force is not None:
        text += [f"tip force finger {d + 1} {vector_text(f, 'N')}" for d, f in enumerate(tip_force) if any(f)]
    if tip_moment is not None:
        text += [f"tip moment finger {d + 1} {vector_text(f, 'N m')}" for d, f in enumerate(tip_moment) if any(f)]
    if payload is not None:
        text.append(f"payload {payload[0]:g} kg at {vector_text(payload[1], 'm')} in frame 7")
    return model, loads, text


def motion_in_range(motion: Motion, model: Model, scenario_path: PathArg | None) -> None:
    """The scenario checked against the model's ranges (exactly, at its waypoints), a refusal
    naming the scenario file and the model's."""
    from ..core.errors import ConfigError
    from ..core.motion import check_motion_in_range, default_scenario_path

    try:
        check_motion_in_range(motion, model)
    except ConfigError as exc:
        path = scenario_path if scenario_path is not None else default_scenario_path()
        raise CliError(f"scenario file {path}: {exc} (the ranges of model file {model.source})") from None


def time_grid(t0: float, t1: float, dt: float, end_option: str | None = None) -> TimeGrid:
    """The output times t0, t0 + dt, ... ending on t1 (TimeGrid), or a CliError
    for a dt that is not a positive number or gives more than MAX_SAMPLES."""
    from ..core.timegrid import TimeGrid

    if not (math.isfinite(dt) and dt > 0.0):
        raise CliError(f"--dt must be a positive number of seconds, got {dt:g}")
    count = TimeGrid.count(t0, t1, dt)
    if count > MAX_SAMPLES:
        raise CliError(f"--dt {dt:g} s over t = {t0:g} ... {t1:g} s{end_option or ''} makes {count:.3g} samples, "
                       f"more than {MAX_SAMPLES:,}: choose a larger --dt")
    return TimeGrid.spanning(t0, t1, dt)


def last_step_note(grid: TimeGrid) -> str:
    """The note of a grid whose end is off the regular grid (grid.t_last is set)."""
    assert grid.t_last is not None
    short = grid.t_last - (grid.t0 + grid.dt * (grid.n_regular - 1))
    return (f"note:     dt = {grid.dt:g} s does not divide the interval: the last step is {short:.6g} s, "
            f"so the last sample is the end, t = {grid.t_last:g} s")



def vector_text(v: Iterable[float], unit: str) -> str:
    return "(" + ", ".join(f"{x:g}" for x in v) + f") {unit}"


def print_written(out: PathArg, written: Sequence[Path]) -> None:
    from ..export import size_text

    print(f"files written ({len(written)}) in {out}:")
    pngs = [p for p in written if p.suffix == ".png"]
    for p in written:
        if p.suffix != ".png":
            print(f"  {p.name}  ({size_text(p.stat().st_size)})")
    if pngs:  # one line for the plots keeps the summary short
        print(f"  {len(pngs)} plots: {pngs[0].name} ... {pngs[-1].name}" if len(pngs) > 1 else f"  {pngs[0].name}")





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

    def __init__(self, what: str, t0: float, t1: float, quiet: bool = False, stream: TextIO | None = None) -> None:
        self.what, self.t0, self.t1 = what, float(t0), float(t1)
        self.stream = stream or sys.stderr
        self.quiet = quiet
        try:
            self.tty = bool(self.stream.isatty())
        except (AttributeError, ValueError):
            self.tty = False
        self.start()
        self.shown = False

    def start(self) -> None:
        self.wall0 = time.perf_counter()
        self.next = self.wall0 + (self.TTY_INTERVAL if self.tty else self.PLAIN_INTERVAL)

    def line(self, t: float, now: float | None = None) -> str:
        now = time.perf_counter() if now is None else now
        span = max(self.t1 - self.t0, 1e-300)
        done = min(max((t - self.t0) / span, 0.0), 1.0)
        wall = now - self.wall0
        rate = (t - self.t0) / wall if wall > 0 else 0.0
        eta = (self.t1 - t) / rate if rate > 0 else float("inf")
        text = (f"t = {t:.4g} of {self.t1:.4g} s ({100 * done:.0f} %), {rate:.3g} simulated s per wall s, "
                f"{clock(wall)} elapsed, {clock(eta)} left")
        if self.tty:
            bar = "#" * int(round(done * self.WIDTH))
            return f"{self.what} [{bar:<{self.WIDTH}}] {text}"
        return f"{PROG}: {self.what}: {text}"

    def update(self, t: float) -> None:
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

    def close(self) -> None:
        if self.shown and self.tty and not self.quiet:
            try:
                self.stream.write("\r\033[K")
                self.stream.flush()
            except (OSError, ValueError):
                pass
        self.shown = False


def clock(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "?"
    seconds = int(round(seconds))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"
