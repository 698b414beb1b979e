"""``handarm scenario``: the thesis scenario (or any) through the kinematics of
chapters 4-5 and the inverse dynamics of chapter 6, as CSV tables, plots and
the actuator sizing table. The work itself is :func:`handarm_ros.runs.run_scenario`;
this module parses, chooses the sinks and prints the summary."""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

from ._common import PROG, Progress, Subparsers, add_config, add_load_options, add_quiet, \
    last_step_note, model_and_loads, motion_in_range, output_dir, print_written, time_grid
from .errors import CliError

if TYPE_CHECKING:  # numpy stays out of `handarm --help`
    from ..runs import Sink

SCENARIO_TABLES = ("joints", "points", "efforts", "reactions")  # = runs.SCENARIO_TABLES (no numpy for --help)


def register(sub: Subparsers) -> None:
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
    add_config(p)
    p.add_argument("--scenario", metavar="FILE", help="scenario YAML (default: config/scenario_thesis.yaml)")
    p.add_argument("--dt", type=float, default=1e-3, metavar="SECONDS",
                   help="sampling step in seconds (default: %(default)g)")
    p.add_argument("--no-plots", action="store_true", help="write the CSV files only")
    p.add_argument("--tables", type=_table_list, default=None, metavar="LIST",
                   help=f"comma-separated tables to write, of {', '.join(SCENARIO_TABLES)} (default: all; "
                        "points.csv is 60 %% of the output); the sizing uses every sample whatever is "
                        "written")
    p.add_argument("--bag", metavar="BAGDIR",
                   help="also write the run as a rosbag2 bag (MCAP): the topics and types the node suite "
                        "publishes, stamped on the scenario's clock")
    p.add_argument("--bag-storage", choices=("mcap", "sqlite3"), default="mcap",
                   help="storage of --bag (default: %(default)s)")
    add_quiet(p)
    d = p.add_argument_group("dynamics and sizing")
    add_load_options(d)
    d.add_argument("--no-dynamics", action="store_true",
                   help="kinematics only: no efforts.csv, reactions.csv, sizing table or chapter 6 plots")
    p.set_defaults(func=run)



def _table_list(text: str) -> tuple[str, ...]:
    names = [x.strip().removesuffix(".csv") for x in text.split(",") if x.strip()]
    bad = [x for x in names if x not in SCENARIO_TABLES]
    if bad or not names:
        raise argparse.ArgumentTypeError(f"expected a comma-separated list of {', '.join(SCENARIO_TABLES)}, "
                                         f"got {text!r}")
    return tuple(dict.fromkeys(names))


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from ..core.motion import load_motion
    from ..runs import CsvTables, PlotSamples, run_scenario

    wall0 = time.perf_counter()
    output_dir(args.out)
    if args.tables is not None and args.no_dynamics and set(args.tables) & {"efforts", "reactions"}:
        raise CliError("--tables efforts and reactions need the dynamics: drop --no-dynamics")
    model, loads, loads_text = model_and_loads(args)
    motion = load_motion(args.scenario)
    grid = time_grid(motion.t_start, motion.t_end, args.dt)
    motion_in_range(motion, model, args.scenario)  # exact, whatever --dt is
    dynamics = not args.no_dynamics
    tables = args.tables or (SCENARIO_TABLES if dynamics else SCENARIO_TABLES[:2])

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    announce = None if args.quiet else (lambda text: print(f"{PROG}: {text}", file=sys.stderr))
    sinks: list[Sink] = [CsvTables(out, tables, announce)]
    plots = None if args.no_plots else PlotSamples()
    if plots is not None:
        sinks.append(plots)
    sinks += extra_sinks(args)
    progress = Progress("scenario", grid.t0, grid.t_end, quiet=args.quiet)
    result = run_scenario(model, motion, grid, loads, dynamics=dynamics, sinks=sinks, progress=progress.update)
    progress.close()
    written = result.written
    if plots is not None:
        written += plots.save(out, result.setup)
    wall = time.perf_counter() - wall0

    print(f"scenario: {motion.name}")
    print(f"model:    {model.source}")
    print(f"samples:  {grid.size}, t = {grid.t0:g} ... {grid.t_end:g} s, dt = {args.dt:g} s")
    if grid.t_last is not None:
        print(last_step_note(grid))
    print("finger flexion theta13 (joint O13) start -> end [deg]:")
    for d in range(1, 6):
        j = model.joint_index(f"finger_{d}_joint_O13")
        # + 0.0 after rounding: print 0.000, not -0.000, for a -1e-15 rad start
        a0, a1 = (round(float(np.degrees(x[j])), 3) + 0.0 for x in (result.first_jq, result.last_jq))
        print(f"  finger {d}: {a0:8.3f} -> {a1:8.3f}")
    print(f"max loop-closure residual: {result.loop_residual:.3g} m")
    if dynamics:
        from ..sizing import format_report

        gap = result.ne_vp_gap
        assert gap is not None  # a run with the dynamics compares the two methods
        print(f"loads:    {'; '.join(loads_text)}")
        servo = np.array([a.kind == "servo" for a in model.actuators])
        print(f"max |NE - VP| (Newton-Euler 6.1 vs virtual powers 6.2): "
              f"{gap[servo].max():.2g} N m (servos), {gap[~servo].max():.2g} N (linear)")
        if result.methods_disagree:
            print(f"{PROG}: warning: the two inverse-dynamics methods disagree beyond 1e-9 relative",
                  file=sys.stderr)
        print("actuator sizing (efforts and speeds of the scenario against the model's ratings):")
        print(format_report(result.sizing))
    if plots is not None and plots.keep.size < grid.size:
        print(f"plots:    drawn from {plots.keep.size} of the {grid.size} samples, evenly spaced (the CSVs and "
              f"the sizing have every sample)")
    print_written(out, written)
    timing = f"kinematics {result.wall_kinematics:.3f} s" + (
        "" if not dynamics else f", dynamics {result.wall_dynamics:.3f} s")
    print(f"wall time: {wall:.3f} s ({timing})")
    return 0


def extra_sinks(args: argparse.Namespace) -> list[Sink]:
    """More sinks chosen by options: the bag of ``--bag``."""
    if not getattr(args, "bag", None):
        return []
    from ..bags.scenario import ScenarioBag

    if Path(args.bag).exists():
        raise CliError(f"--bag {args.bag} exists already: a bag is never overwritten")
    return [ScenarioBag(args.bag, storage=args.bag_storage)]
