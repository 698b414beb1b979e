"""``handarm plot BAG_OR_DIR --out DIR``: the thesis-style figure set of a bag or of a scenario's CSV folder."""
from __future__ import annotations

import argparse
import sys

from ._common import EXIT_FAILED, Subparsers, add_config, output_dir, print_written


def register(sub: Subparsers) -> None:
    p = sub.add_parser("plot", help="the figure set (PNG) of a bag of the suite or a CSV folder",
                       description="Draw the figures of `handarm scenario` (arm and finger angles, point "
                                   "paths, velocities, accelerations, efforts, reactions, loads) from a "
                                   "rosbag2 bag of the suite or a folder of its CSV tables; where measured "
                                   "actuator states are there, the commanded motion against them "
                                   "(figs. 7.1-7.13). Exit 2 (nothing drawn) on a bag with no readable "
                                   "message, 1 when the bag is damaged (what could be read is drawn, a note "
                                   "names what was lost).")
    p.add_argument("source", metavar="BAG_OR_DIR", help="bag folder, .mcap file, or folder of CSV tables")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory (created if missing)")
    add_config(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..bags.plot import plot
    from ..core import load_model

    output_dir(args.out)
    notes: list[str] = []
    print_written(args.out, plot(args.source, args.out, load_model(args.config), notes))
    for n in notes:
        print(f"note: {n}", file=sys.stderr)
    if notes:
        print("note: the bag is damaged: the figures show what could be read", file=sys.stderr)
        return EXIT_FAILED
    return 0
