"""``handarm simulate``: the direct dynamics of chapter 7, driven by the round
trip's efforts, a recorded effort table or the coupled actuator models, with end
stops; streams its tables and prints the deviation from the scenario."""
from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ._common import EXIT_FAILED, EXIT_INTERRUPTED, PROG, Progress, add_config, add_load_options, \
    add_quiet, input_file, last_step_note, model_and_loads, motion_in_range, output_dir, \
    print_written, time_grid
from .errors import CliError

if TYPE_CHECKING:
    import numpy.typing as npt

    from ..core.direct_run import StopEvent
    from ..core.dynamics import Loads
    from ..core.model import Model
    from ..core.motion import Motion
    from ..core.timegrid import TimeGrid

INTERP_KINDS = ("cubic", "linear", "previous")
RTOL_ROUND_TRIP = 1e-10
# Only for an error-controlled --method in the coupled mode: between the
# controllers' ticks its right-hand side is smooth.
RTOL_COUPLED = 1e-6
METHODS = ("DOP853", "RK45", "RK23", "LSODA", "Radau", "BDF", "RK4")
ATOL = 1e-12
# The actuator controllers of the coupled mode are sampled at this rate (Hz),
# and RK4 steps once per tick: 1 kHz is the rate of a digital servo's loop.
CONTROL_RATE = 1000.0
EVENTS_SHOWN = 12
# What each integrator can do, checked before any work. RK4's fixed step: below
# 1 us a second of motion is millions of steps; above 10 ms it cannot follow the
# scenario's motions (80 steps for the thesis' 0.8 s) and chatters on the end
# stops (at 0.1 s it catches and lets go of arm_joint_7 thousands of times).
STEP_RANGE = (1e-6, 1e-2)  # s
# scipy's error control: below 1e-13 rounding dominates (scipy raises it to
# 100 eps itself), above 1e-2 the solution is no solution (at 10 the steps
# break the mass matrix).
RTOL_RANGE = (1e-13, 1e-2)
ATOL_RANGE = (1e-16, 1e-3)  # rad, m, rad/s, m/s
# The controllers' rate: RK4 takes one step a tick, so it is the step's range
# seen from the other side; below 10 Hz no servo loop runs.
CONTROL_RATE_RANGE = (10.0, 1.0 / STEP_RANGE[0])  # Hz


def register(sub: Any) -> None:  # argparse's subparsers action (its class is private)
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
    add_config(p)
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
    add_load_options(p.add_argument_group("loads (in the inverse dynamics of the round trip and in the "
                                           "direct dynamics alike)"))
    p.add_argument("--no-plots", action="store_true", help="write the CSV files only")
    add_quiet(p)
    p.set_defaults(func=run)


def _prepare_kernels(model: Model, loads: Loads | None, quiet: bool) -> float:
    """Run the efforts and the equations of motion once on the shapes the integrator uses (and the
    compiled right-hand side and coupled stepping), so that a first-use compilation of the kernels
    (numba, cached on disk for later runs) is announced and not counted as integration time. Returns its
    wall time."""
    import numpy as np

    from ..core import direct_kernel
    from ..core.dynamics import efforts
    from ..core.eom import mass_matrix_and_bias, solve_accelerations
    from ..core.fast import efforts_one
    from ..core.warmup import COLD_START, cache_is_cold

    cold = cache_is_cold()
    if cold and not quiet:
        print(f"{PROG}: compiling the kernels (numba, first use: {COLD_START}; cached for later runs) ...",
              file=sys.stderr)
    z = np.zeros((14, 13))
    q = np.tile(np.mean(model.admissible_ranges, axis=1), (14, 1))
    w0 = time.perf_counter()
    efforts(model, q, z, z, loads)
    efforts_one(model, loads)(q[0], z[0], z[0])  # one sample at a time: the round trip's input
    # the equations of motion and their solve, each a kernel of its own
    A, D = mass_matrix_and_bias(model, q[0], z[0], loads)
    solve_accelerations(A, D, z[0])
    direct_kernel.warm(model, loads)  # the compiled right-hand side and the coupled mode's stepping
    spent = time.perf_counter() - w0
    if spent > 2.0 and not quiet:
        print(f"{PROG}: kernels {'compiled' if cold else 'loaded'} in {spent:.1f} s (not counted as "
              f"integration time)", file=sys.stderr)
    return spent


def _positive(value: float | None, option: str) -> float | None:
    if value is not None and not (math.isfinite(value) and value > 0.0):
        raise CliError(f"{option} must be a positive number, got {value:g}")
    return value


def _within(value: float | None, option: str, bounds: tuple[float, float], unit: str = "") -> None:
    lo, hi = bounds
    if value is not None and not lo <= value <= hi:
        raise CliError(f"{option} {value:g}{unit} is outside what the integrator can do: {lo:g} ... {hi:g}{unit}")


def _simulation_times(motion: Motion, dt: float, t_end: float | None) -> TimeGrid:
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
    return time_grid(t0, end, dt, "" if t_end is None else " (--t-end)")


def _deviation_table(model: Model, mq: npt.NDArray[Any], mqd: npt.NDArray[Any]) -> list[str]:
    """Lines of the largest |sim - imposed| of q and qd per parameter, and the overall max."""
    import numpy as np

    from ..core.model import CONTROL_NAMES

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


def _event_line(model: Model, ev: StopEvent) -> str:
    unit, speed = ("rad", "rad/s") if model.actuators[ev.index].kind == "servo" else ("m", "m/s")
    if ev.kind == "stop":
        return (f"  t = {ev.t:.6g} s  {ev.name} stopped at its {ev.end} end {ev.position:.6g} {unit} "
                f"(hit at {ev.speed:+.4g} {speed})")
    return f"  t = {ev.t:.6g} s  {ev.name} released from its {ev.end} end: its effort pulls it back inside"


def run(args: argparse.Namespace) -> int:
    from ..core.model import CONTROL_NAMES
    from ..core.motion import load_motion
    from ..export import read_efforts_csv, write_events
    from ..runs import SimulationPlotSamples, SimulationSpec, SimulationTables, prepare_simulation, run_simulation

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
    _within(args.rtol, "--rtol", RTOL_RANGE)
    _within(args.atol, "--atol", ATOL_RANGE)
    _within(args.step, "--step", STEP_RANGE, " s")
    _within(args.control_rate, "--control-rate", CONTROL_RATE_RANGE, " Hz")
    rtol = args.rtol if args.rtol is not None else (RTOL_COUPLED if args.coupled else RTOL_ROUND_TRIP)
    rate = args.control_rate or CONTROL_RATE
    step = args.step or (1.0 / rate if args.coupled else 1e-3)
    output_dir(args.out)
    if args.efforts is not None:
        input_file(args.efforts, "efforts table", "--efforts")

    model, loads, loads_text = model_and_loads(args)
    motion = load_motion(args.scenario)
    grid = _simulation_times(motion, args.dt, args.t_end)
    t0, t_end = grid.t0, grid.t_end
    motion_in_range(motion, model, args.scenario)  # exact, whatever --dt is
    spec = SimulationSpec(mode="coupled" if args.coupled else "table" if args.efforts else "round-trip",
                          interp=args.interp or "cubic", control_rate=rate, method=method, rtol=rtol,
                          atol=args.atol, step=step)
    if args.efforts:
        notes: list[str] = []
        try:
            table_t, table_values, used = read_efforts_csv(args.efforts, notes)
        except ValueError as exc:
            raise CliError(f"--efforts: {exc}") from None
        for text in notes:
            print(f"{PROG}: note: {text}", file=sys.stderr)
        suffixes = sorted({c[len(n):] or "<name>" for c, n in zip(used, CONTROL_NAMES, strict=True)})
        spec = dataclasses.replace(spec, table=(table_t, table_values), table_name=str(args.efforts),
                                   table_columns=", ".join("*" + x if x != "<name>" else x for x in suffixes))
    setup = prepare_simulation(model, motion, grid, loads, spec)
    for text in setup.warnings:
        print(f"{PROG}: warning: {text}", file=sys.stderr)

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)  # fail on an unwritable --out before the long part
    announce = None if args.quiet else (lambda text: print(f"{PROG}: {text}", file=sys.stderr))
    compile_s = _prepare_kernels(model, loads, args.quiet)

    progress = Progress("simulate", t0, t_end, quiet=args.quiet)
    plots = None if args.no_plots else SimulationPlotSamples()
    sinks = [SimulationTables(out, announce)] + ([plots] if plots is not None else [])
    result = run_simulation(setup, sinks, progress=progress.update)
    progress.close()
    run, n_out = result.run, result.samples
    written = result.written
    written.append(write_events(out / "events.csv", run.events))
    if plots is not None:
        written += plots.save(out, setup)
    wall = time.perf_counter() - wall0
    wall_sim, wall_out = result.wall_integration, result.wall_outputs

    ts_last = run.t_reached
    span = ts_last - t0
    print(f"scenario: {motion.name}")
    print(f"model:    {model.source}")
    print(f"efforts:  {setup.description}")
    for note in setup.notes:
        print(f"note:     {note}")
    print(f"initial state: {setup.start}")
    print(f"loads:    {'; '.join(loads_text)}")
    how = f"fixed step {step:g} s" if method == "RK4" else f"rtol {rtol:g}, atol {args.atol:g}"
    print(f"integrator: {method}, {how}; outputs every {args.dt:g} s, t = {t0:g} ... {t_end:g} s "
          f"({grid.size} samples)")
    if grid.t_last is not None:
        print(last_step_note(grid))
    print(f"solver:   {run.message}" + ("" if run.success else f" (stopped at t = {ts_last:g} s)"))
    print(f"right-hand sides: {run.nfev} (each A from the body Jacobians and D by one inverse dynamics)")
    sim_rate = span / wall_sim if wall_sim > 0 else float("inf")
    print(f"integration wall time: {wall_sim:.3f} s ({sim_rate:.3g} simulated s per wall s); with the "
          f"outputs {wall_sim + wall_out:.3f} s ({span / max(wall_sim + wall_out, 1e-300):.3g} simulated s per "
          f"wall s)" + (f"; kernels prepared in {compile_s:.1f} s before" if compile_s > 2.0 else ""))
    print(f"largest deviation from the {setup.imposed_label} motion over t = "
          + (f"{t0:g} ... {ts_last:g} s:" if n_out else "(no samples):"))
    for line in _deviation_table(model, result.max_dq, result.max_dqd):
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
        lag, final = result.last_lag, result.last_status
        assert lag is not None and final is not None
        print(f"actuators (coupled): time limited (speed-, torque-limited or stalled) and the lag "
              f"command - position at t = {ts_last:g} s:")
        for k, name in enumerate(CONTROL_NAMES):
            unit = "rad" if model.actuators[k].kind == "servo" else "m"
            print(f"  {name:<{width}}limited {100.0 * result.limited[k] / n_out:5.1f} %   lag {lag[k]:+.4g} {unit}"
                  f"   final status: {final[k]}")
        print("  (torque-limited: the loop is at full voltage and the motor slower than asked: under load a")
        print("  motor cannot reach its no-load speed, so a motion at exactly that speed keeps it there)")
    if result.kinematics_failure:
        print(f"{PROG}: warning: joints.csv not written: {result.kinematics_failure}", file=sys.stderr)
    print_written(out, written)
    print(f"wall time: {wall:.3f} s (integration {wall_sim:.3f} s, outputs {wall_out:.3f} s)")
    if not run.success:
        print(f"{PROG}: error: {run.message}", file=sys.stderr)
        return EXIT_INTERRUPTED if run.interrupted else EXIT_FAILED
    return EXIT_FAILED if result.kinematics_failure else 0
