"""``handarm export BAG --csv DIR``: the CSV tables of ``handarm scenario`` from a bag of the suite."""
from __future__ import annotations

import argparse
import sys

from ._common import EXIT_FAILED, Subparsers, add_config, output_dir, print_written


def register(sub: Subparsers) -> None:
    p = sub.add_parser("export", help="the CSV tables of a bag of the suite (joints, points, efforts, ...)",
                       description="Write joints.csv (the kinematics of the recorded set-points), points.csv, "
                                   "efforts.csv, reactions.csv (the recorded clouds and efforts) and "
                                   "actuator_states.csv (the measured states) from a rosbag2 bag of the "
                                   "suite; a bag of `handarm scenario --bag` gives back the scenario's CSVs "
                                   "exactly. Exit 2 (nothing written) on a bag with no readable message, "
                                   "1 when the bag is damaged (what could be read is written, a note "
                                   "names what was lost).")
    p.add_argument("bag", metavar="BAG", help="bag folder, or one .mcap file")
    p.add_argument("--csv", required=True, metavar="DIR", help="output directory (created if missing)")
    add_config(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..bags.export import export_csv
    from ..core import load_model

    output_dir(args.csv, "--csv")
    written, notes, lost = export_csv(args.bag, args.csv, load_model(args.config))
    for n in notes:
        print(f"note: {n}", file=sys.stderr)
    print_written(args.csv, written)
    if lost:
        print("note: the bag is damaged: the tables hold what could be read (handarm info BAG says what was lost)",
              file=sys.stderr)
        return EXIT_FAILED
    return 0
