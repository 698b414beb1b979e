"""``handarm info BAG``: topics, types, counts, duration, rates, storage, and whether the bag was cut short."""
from __future__ import annotations

import argparse

from ._common import Subparsers


def register(sub: Subparsers) -> None:
    p = sub.add_parser("info", help="what a rosbag2 bag holds (MCAP or sqlite3), and whether it was cut short",
                       description="Show a rosbag2 bag's storage, files, duration, and per topic its type, "
                                   "message count and rate, counted by reading every message; a bag whose "
                                   "recorder was killed is reported as CUT SHORT with what could be read.")
    p.add_argument("bag", metavar="BAG", help="bag folder, or one .mcap file")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..bags import bag_info, format_info

    print(format_info(bag_info(args.bag)))
    return 0
