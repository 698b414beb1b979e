"""``handarm compensate``: design counterweights and/or springs that bring chosen servos within their
ratings over a scenario, print the sizing before and after side by side, and write the compensated model
file. The design itself is :func:`handarm_ros.compensation.optimise`."""
from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from ._common import Subparsers, add_config, add_quiet, motion_in_range, output_file
from .errors import CliError

if TYPE_CHECKING:  # numpy and the model stay out of `handarm --help`
    import numpy as np
    import numpy.typing as npt

    from ..compensation import Bounds
    from ..core.elements import Compensation
    from ..core.model import Model
    from ..sizing import ActuatorReport

DESIGN_DT = 0.005  # s: the scenario's sampling during the search (the final table uses --dt)


def register(sub: Subparsers) -> None:
    p = sub.add_parser("compensate", help="design counterweights or springs for chosen servos and write the model",
                       description="Design gravity compensation (section 6.4's conclusion) for chosen servos: "
                                   "minimise their worst torque-speed load over the scenario, their holding "
                                   "load at rest over each joint's range at most --hold-limit, within bounds; "
                                   "print the sizing before and after and write the compensated model file.")
    add_config(p)
    p.add_argument("--scenario", metavar="FILE", help="scenario YAML (default: config/scenario_thesis.yaml)")
    p.add_argument("--joints", required=True, metavar="LIST",
                   help="comma-separated servo joints to compensate, e.g. arm_joint_2,arm_joint_4")
    p.add_argument("--kind", choices=("counterweight", "spring", "both"), default="spring",
                   help="counterweights on the bodies the joints turn, zero-free-length springs across the "
                        "joints, or both (default: spring)")
    p.add_argument("--bounds", metavar="FILE",
                   help="YAML of bounds: counterweight: {mass: [lo, hi], position: [[lo, hi] x3]}, spring: "
                        "{stiffness: [lo, hi], anchor: [[lo, hi] x3], attach: [[lo, hi] x3]}")
    p.add_argument("--mass-max", type=float, metavar="KG", help="upper bound of each counterweight's mass")
    p.add_argument("--stiffness-max", type=float, metavar="N_PER_M", help="upper bound of each spring's stiffness")
    p.add_argument("--reach", type=float, metavar="M",
                   help="largest |x|, |y|, |z| of every free attachment coordinate (counterweight position, "
                        "spring anchor and attach point), m")
    p.add_argument("--hold-limit", type=float, default=1.0, metavar="FRACTION",
                   help="largest holding torque at rest, as a fraction of the stall torque (default 1)")
    p.add_argument("--starts", type=int, default=4, metavar="N", help="starting points of the search (default 4)")
    p.add_argument("--max-evaluations", type=int, default=1500, metavar="N",
                   help="evaluations per start (default 1500)")
    p.add_argument("--seed", type=int, default=0, help="seed of the random starts")
    p.add_argument("--design-dt", type=float, default=DESIGN_DT, metavar="SECONDS",
                   help=f"scenario sampling during the search (default {DESIGN_DT:g} s)")
    p.add_argument("--dt", type=float, default=1e-3, metavar="SECONDS",
                   help="scenario sampling of the sizing tables (default 0.001 s)")
    p.add_argument("--out", required=True, metavar="FILE", help="the compensated model file to write")
    p.add_argument("--plot", metavar="FILE", help="write the torque-speed figure (PNG) to FILE")
    p.add_argument("--force", action="store_true", help="replace --out and --plot if they exist (regular files only)")
    add_quiet(p)
    p.set_defaults(func=run)


def _target(path: str, option: str, force: bool) -> Path:
    out = output_file(path, option)  # never a device, a FIFO, a directory, or in a missing directory
    if out.exists() and not force:
        raise CliError(f"{option} {path}: exists; not replaced (use --force to replace it)")
    return out


def _positive_int(value: int, option: str) -> int:
    if value < 1:
        raise CliError(f"{option} must be at least 1, got {value}")
    return value


def _bounds(args: argparse.Namespace) -> Bounds:
    import math

    from ..compensation import Bounds, bounds_from_yaml
    from ..core import config_schema as cs
    from ..core.errors import ConfigError

    try:
        bounds = bounds_from_yaml(cs.read_yaml(Path(args.bounds), "bounds file"), "") if args.bounds else Bounds()
    except ConfigError as exc:
        raise CliError(f"--bounds {args.bounds}: {exc}") from None
    for option, value, name, lo_key in (("--mass-max", args.mass_max, "mass", 0), ("--stiffness-max",
                                                                                   args.stiffness_max, "stiffness", 0)):
        if value is None:
            continue
        lo = getattr(bounds, name)[lo_key]
        if not (math.isfinite(value) and value > 0.0 and value >= lo):
            raise CliError(f"{option} must be a positive number not below the lower bound {lo:g}, got {value:g}")
        bounds = Bounds(**{**bounds.__dict__, name: (lo, float(value))})
    if args.reach is not None:
        if not (math.isfinite(args.reach) and args.reach > 0.0):
            raise CliError(f"--reach must be a positive number of metres, got {args.reach:g}")
        try:
            bounds = bounds.within(args.reach)
        except ValueError as exc:
            raise CliError(str(exc)) from None
    return bounds


def _side_by_side(before: Sequence[ActuatorReport], after: Sequence[ActuatorReport], chosen: list[str],
                  hold_before: npt.NDArray[np.float64], hold_after: npt.NDArray[np.float64]) -> str:
    from ..sizing import number_text as _num, percent_text as _pct, table_lines as _table

    header = ("servo", "peak |M| before", "after", "load before", "after", "torque-speed before", "after",
              "holding before", "after", "status before", "after")
    units = ("", "N m", "N m", "", "", "", "", "", "", "", "")
    rows = []
    for b, a in zip(before, after, strict=True):
        if b.kind != "servo":
            continue
        hb = ha = "-"
        if b.name in chosen:
            k = chosen.index(b.name)
            hb, ha = _pct(hold_before[k]), _pct(hold_after[k])
        rows.append((b.name, _num(b.peak), _num(a.peak), _pct(b.ratio), _pct(a.ratio), _pct(b.envelope_ratio),
                     _pct(a.envelope_ratio), hb, ha, b.status, a.status))
    return "\n".join(_table(header, units, rows))


def _envelope(report: ActuatorReport) -> float:
    """The torque-speed load of a servo sized with its speeds: the only reports this command reads it of."""
    if report.envelope_ratio is None:
        raise CliError(f"{report.name}: no torque-speed load (not a servo sized with its speeds)")
    return report.envelope_ratio


def _describe(model: Model, comp: Compensation) -> list[str]:
    out = []
    for c in comp.counterweights:
        p = ", ".join(f"{x:.4g}" for x in c.position)
        out.append(f"  counterweight {c.mass:.4g} kg on {model.body_names[c.body]} at ({p}) m, its frame")
    for s in comp.linear_springs:
        a = ", ".join(f"{x:.4g}" for x in s.a)
        b = ", ".join(f"{x:.4g}" for x in s.b)
        pa = "world" if s.body_a < 0 else model.body_names[s.body_a]
        out.append(f"  spring {s.name}: {s.stiffness:.4g} N/m, zero free length, from ({a}) m on {pa} to "
                   f"({b}) m on {model.body_names[s.body_b]}")
    return out or ["  no element: every counterweight's best mass is zero"]


def run(args: argparse.Namespace) -> int:
    import numpy as np
    import yaml

    from ..compensation import Problem, optimise
    from ..core.compensation import to_yaml
    from ..core.dynamics import Loads, efforts
    from ..core.loader import load_model
    from ..core.model import CONTROL_NAMES, default_model_path
    from ..core.motion import load_motion
    from ..sizing import size_actuators

    joints = [j.strip() for j in args.joints.split(",") if j.strip()]
    _positive_int(args.starts, "--starts")
    _positive_int(args.max_evaluations, "--max-evaluations")
    for option, value in (("--dt", args.dt), ("--design-dt", args.design_dt)):
        if not (np.isfinite(value) and 0.0 < value <= 1.0):
            raise CliError(f"{option} must be a positive number of seconds up to 1, got {value:g}")
    out = _target(args.out, "--out", args.force)
    plot = _target(args.plot, "--plot", args.force) if args.plot else None
    if plot is not None and plot.resolve() == out.resolve():
        raise CliError("--plot and --out name the same file")
    bounds = _bounds(args)
    source = Path(args.config) if args.config else default_model_path()
    model = load_model(source)
    if model.compensation:
        raise CliError(f"{source}: already has a compensation section; design from a model without one")
    motion = load_motion(args.scenario)
    motion_in_range(motion, model, args.scenario)
    t = motion.sample_times(args.design_dt)
    try:
        problem = Problem(model, joints, args.kind, bounds, t, *motion.evaluate(t), hold_limit=args.hold_limit)
    except ValueError as exc:
        raise CliError(f"--joints/--kind/--hold-limit: {exc}") from None
    free = problem.free
    if not args.quiet:
        print(f"compensate: {len(free)} variables over {len(joints)} joint(s), {args.starts} start(s), "
              f"scenario sampled every {args.design_dt:g} s", file=sys.stderr)

    def progress(text: str) -> None:
        if not args.quiet:
            print(f"compensate: {text}", file=sys.stderr, flush=True)

    result = optimise(problem, starts=args.starts, seed=args.seed, maxfev=args.max_evaluations, progress=progress)

    # the tables at the fine sampling, both models
    tf = motion.sample_times(args.dt)
    q, qd, qdd = motion.evaluate(tf)
    e_before, e_after = efforts(model, q, qd, qdd), efforts(result.model, q, qd, qdd)
    before, after = size_actuators(model, tf, e_before, qd), size_actuators(result.model, tf, e_after, qd)
    hold_before, hold_after = result.before[1], result.after[1]
    print(f"scenario: {motion.name}; design of {args.kind} for {', '.join(joints)}")
    print(*_describe(model, result.compensation), sep="\n")
    print()
    print("actuator sizing before and after (torque-speed = worst |M| / (stall M (1 - |w| / no-load w)); "
          "holding = worst |M| at rest over the joint's range / stall M):")
    print(_side_by_side(before, after, joints, hold_before, hold_after))
    print()
    idx = [CONTROL_NAMES.index(j) for j in joints]
    worst = max(_envelope(after[i]) for i in idx)
    # what no gravity compensation can remove: the same motion without gravity
    e_free = efforts(model, q, qd, qdd, Loads(gravity=np.zeros(3)))
    floor = size_actuators(model, tf, e_free, qd)
    held = float(np.max(hold_after))
    if result.met:
        print(f"met: every compensated servo is within its torque-speed line (worst {100 * worst:.0f} %) and "
              f"holds at rest (worst {100 * held:.0f} % of its stall torque, limit {100 * args.hold_limit:.0f} %)")
    else:
        print(f"not met within the bounds: the best design reaches {100 * worst:.0f} % torque-speed load and "
              f"{100 * held:.0f} % holding load (limit {100 * args.hold_limit:.0f} %)")
        if result.active:
            print("active bounds (widen them to do better):")
            print(*(f"  {a}" for a in result.active), sep="\n")
        else:
            print("no bound is active: the best design trades the scenario's load against the holding limit")
    print("without gravity at all the same motion loads " + ", ".join(
        f"{CONTROL_NAMES[i]} {100 * _envelope(floor[i]):.0f} %" for i in idx)
        + " (torque-speed): what compensating gravity cannot remove")
    text = source.read_text()
    section = yaml.safe_dump({"compensation": to_yaml(model, result.compensation)}, sort_keys=False,
                             default_flow_style=None, width=110)
    header = (f"\n# gravity compensation designed by `handarm compensate --joints {','.join(joints)} "
              f"--kind {args.kind}`\n")
    from ..outputs import replacing

    with replacing(out) as tmp:
        tmp.write_text(text.rstrip("\n") + "\n" + header + section)
        load_model(tmp)  # the file reads back as the model designed
    print(f"wrote {out}", file=sys.stderr)
    if plot is not None:
        from ..compensation_plots import torque_speed

        torque_speed(plot, model, joints, qd, e_before, e_after)
        print(f"wrote {plot}", file=sys.stderr)
    return 0

