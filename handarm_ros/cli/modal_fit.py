"""``handarm modal-fit``: the joint stiffness scale that makes the model's finger 1 ring at a measured
frequency (section 8.2's set-up), and what it predicts for the other fingers and the hand."""
from __future__ import annotations

import argparse
import math

from ._common import Subparsers, add_config
from .errors import CliError


def register(sub: Subparsers) -> None:
    p = sub.add_parser("modal-fit", help="fit the joint stiffness to a measured first frequency of finger 1",
                       description="Find the factor on every joint stiffness (docs/vibrations.md) that makes the "
                                   "first natural frequency of finger 1 on its fixed support, extended (the test "
                                   "set-up of section 8.2), equal to --target; print the fitted stiffnesses and "
                                   "what they predict for fingers 2-5 and the hand, extended and flexed.")
    p.add_argument("--target", type=float, required=True, metavar="HZ", help="measured first frequency (24.2 in 8.2)")
    p.add_argument("--finger", type=int, default=1, metavar="N", help="the finger measured (default 1)")
    p.add_argument("--theta", type=float, default=0.0, metavar="DEG", help="its flexion when measured (default 0)")
    add_config(p)
    p.add_argument("--no-gravity", action="store_true", help="leave out gravity's geometric stiffness")
    p.add_argument("--elastic", action="store_true",
                   help="the phalanges as elastic beams (their stiffness is not scaled: only the joints')")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..core import load_model, modal

    if not (math.isfinite(args.target) and args.target > 0):
        raise CliError(f"--target: a positive frequency in Hz, got {args.target:g}")
    if args.finger not in (1, 2, 3, 4, 5):
        raise CliError(f"--finger: 1 ... 5 (1 is the thumb), got {args.finger}")
    if not math.isfinite(args.theta):
        raise CliError(f"--theta: must be a number of degrees, got {args.theta}")
    model = load_model(args.config)
    from .modal import model_options

    kw = model_options(args)
    base = modal.Stiffness()
    theta = math.radians(args.theta)
    s = modal.fit_scale(model, args.target, base, finger=args.finger, theta=theta, **kw)
    st = base.scaled(s)
    drives = modal.drive_stiffness(model, st)
    kt, kr = next(iter(st.per_type.values()))
    print(f"scale {s:.6g} on every joint stiffness (finger {args.finger} at theta_13 = {args.theta:g} deg: "
          f"{args.target:g} Hz)")
    print(f"  locked translations  {kt * s:.4g} N/m      (default {kt:.4g})")
    print(f"  locked rotations     {kr * s:.4g} N m/rad  (default {kr:.4g})")
    print(f"  servo drives         {drives[0]:.4g} N m/rad  (default {drives[0] / s:.4g})")
    print(f"  linear actuators     {drives[8]:.4g} N/m      (default {drives[8] / s:.4g})")
    print("predictions (Hz):          extended f1     f2    flexed f1     f2")
    for d in range(1, 6):
        e = modal.analyse_finger(model, d, 0.0, st, count=2, **kw).frequencies
        f = modal.analyse_finger(model, d, modal.FLEXED[d], st, count=2, **kw).frequencies
        print(f"  finger {d}{' (fitted)' if d == args.finger else '         '}        {e[0]:8.2f} {e[1]:6.2f}"
              f"    {f[0]:9.2f} {f[1]:6.2f}")
    for flexed in (False, True):
        h = modal.analyse_pose(model, modal.hand_pose(model, flexed), "hand", None, st, count=4, **kw)
        print(f"  hand on the wrist, {'flexed ' if flexed else 'extended'}: "
              + ", ".join(f"{x:.2f}" for x in h.frequencies))
        print(f"    mode 1: {h.modes[0].description}")
    return 0
