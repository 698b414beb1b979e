"""``handarm modal``: natural frequencies and mode shapes of a finger (or the hand, the arm) from the model."""
from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ._common import Subparsers, add_config, output_dir
from .errors import CliError

if TYPE_CHECKING:
    from ..core.modal import Stiffness

# The factor on the joint stiffnesses: a million either way moves the frequencies a thousandfold, far
# past any fit to a measurement; beyond it the eigenproblem overflows.
SCALE_RANGE = (1e-6, 1e6)


def add_stiffness_options(p: argparse.ArgumentParser) -> None:
    add_config(p)
    p.add_argument("--scale", type=float, default=1.0, metavar="S",
                   help="factor on every joint stiffness (what modal-fit finds; default 1: docs/vibrations.md)")
    p.add_argument("--no-gravity", action="store_true", help="leave out gravity's geometric stiffness")
    p.add_argument("--elastic", action="store_true",
                   help="the phalanges as elastic beams (PyNite frame elements; gravity's part left out)")


def model_options(args: argparse.Namespace) -> dict[str, Any]:
    """The keyword arguments of core.modal's analyses from the shared options."""
    from ..core.modal_beams import ElasticPhalanges

    return {"gravity": not args.no_gravity, "elastic": ElasticPhalanges() if args.elastic else None}


def stiffness_from(args: argparse.Namespace) -> Stiffness:
    from ..core.modal import Stiffness

    if not (math.isfinite(args.scale) and args.scale > 0):
        raise CliError(f"--scale: must be a positive number, got {args.scale:g}")
    lo, hi = SCALE_RANGE
    if not lo <= args.scale <= hi:
        raise CliError(f"--scale: must be within {lo:g} ... {hi:g}, got {args.scale:g}")
    return Stiffness(scale=args.scale)


def register(sub: Subparsers) -> None:
    p = sub.add_parser("modal", help="natural frequencies and mode shapes of a finger, the hand or the arm",
                       description="Linear model about one pose: rigid bodies on elastic joints (section 8.1 with "
                                   "the joints' flexibility, docs/vibrations.md). Prints the first frequencies with "
                                   "each mode in words; --sweep writes tables 8.1-8.2 and fig. 8.2.")
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--finger", type=int, metavar="N", help="finger N (1 = thumb ... 5) on its fixed base")
    g.add_argument("--hand", action="store_true", help="the hand on the wrist joint O7 of a fixed forearm")
    g.add_argument("--arm", action="store_true", help="the whole robot on the ground")
    p.add_argument("--theta", type=float, metavar="DEG",
                   help="--finger: flexion theta_13 in degrees (default 0, extended)")
    p.add_argument("--flexed", action="store_true",
                   help="--hand/--arm: every finger at section 8.1's flexed pose (64 deg thumb, 32 deg others)")
    p.add_argument("--count", type=int, default=6, metavar="K", help="how many modes to print (default 6)")
    p.add_argument("--sweep", action="store_true",
                   help="also the sweep of tables 8.1-8.2 (9 poses, extended to flexed) into --out")
    p.add_argument("--out", metavar="DIR", help="write CSV tables and PNGs here")
    add_stiffness_options(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..core import load_model, modal

    if not 1 <= args.count <= 200:
        raise CliError(f"--count: 1 ... 200 modes, got {args.count}")
    if args.finger is not None and args.finger not in (1, 2, 3, 4, 5):
        raise CliError(f"--finger: 1 ... 5 (1 is the thumb), got {args.finger}")
    if args.theta is not None and not (math.isfinite(args.theta) and abs(args.theta) <= 360.0):
        raise CliError(f"--theta: must be a number of degrees within -360 ... 360, got {args.theta:g}")
    if args.theta is not None and args.finger is None:
        raise CliError("--theta is the flexion of one finger: give --finger N (--hand/--arm take --flexed)")
    if args.flexed and args.finger is not None:
        raise CliError("--flexed is for --hand/--arm: a finger takes --theta DEG")
    if args.sweep and args.finger is None:
        raise CliError("--sweep is for one finger: give --finger N")
    if args.sweep and not args.out:
        raise CliError("--sweep writes tables and plots: give --out DIR")
    if args.out is not None:
        output_dir(args.out)
    st = stiffness_from(args)
    model = load_model(args.config)
    kw = model_options(args)
    out = Path(args.out) if args.out else None
    if out:
        out.mkdir(parents=True, exist_ok=True)
    if args.finger is not None:
        d = args.finger
        theta = math.radians(args.theta or 0.0)
        r = modal.analyse_finger(model, d, theta, st, count=args.count, **kw)
        print(f"finger {d} on its fixed base, theta_13 = {math.degrees(theta):.1f} deg, joint stiffness x {st.scale:g}"
              f"{', elastic phalanges' if args.elastic else ''}:")
    else:
        scope = "hand" if args.hand else "arm"
        r = modal.analyse_pose(model, modal.hand_pose(model, args.flexed), scope, None, st,
                               count=args.count, **kw)
        print(f"{'the hand on the wrist' if args.hand else 'the whole robot'}, fingers "
              f"{'flexed' if args.flexed else 'extended'}, joint stiffness x {st.scale:g}"
              f"{', elastic phalanges' if args.elastic else ''}:")
    for i, m in enumerate(r.modes):
        f = f"{m.frequency:9.2f} Hz" + ("" if m.frequency >= 0 else " (unstable: gravity beats the joints)")
        print(f"  mode {i + 1}: {f}  {m.description}")
    if out is None:
        return 0
    from ..export import write_table
    from ..vibration_plots import mode_shape, sweep_plot

    written = []
    if args.finger is not None:
        d = args.finger
        for flexed in (False, True):
            rr = r if (not flexed and not args.theta) else modal.analyse_finger(
                model, d, modal.FLEXED[d] if flexed else 0.0, st, count=2, **kw)
            for k in range(2):
                written.append(mode_shape(out / f"mode_{k + 1}_finger_{d}_{'flexed' if flexed else 'extended'}.png",
                                          model, rr, k))
    if args.sweep:
        import numpy as np

        thetas, results = modal.sweep(model, args.finger, st, count=4, **kw)
        freqs = np.array([res.frequencies for res in results])
        deg = np.degrees(thetas)
        share = np.array([[res.modes[k].lateral_share for k in range(2)] for res in results])
        table = np.column_stack([deg, freqs, share])
        csv = out / f"sweep_finger_{args.finger}.csv"
        write_table(csv, deg, ["f1_Hz", "f2_Hz", "f3_Hz", "f4_Hz", "mode1_lateral_share", "mode2_lateral_share"],
                    np.column_stack([freqs, share]), time_column="theta_deg")
        written.append(csv)
        written.append(sweep_plot(out / f"sweep_finger_{args.finger}.png", args.finger, deg, freqs))
        print(f"sweep of finger {args.finger} (tables 8.1-8.2):")
        print("  theta_deg      f1_Hz      f2_Hz")
        for row in table:
            print(f"  {row[0]:9.1f}  {row[1]:9.2f}  {row[2]:9.2f}")
    for w in written:
        print(f"wrote {w}")
    return 0
