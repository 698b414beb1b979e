"""``handarm reindex BAG``: rebuild what a killed recorder did not write (MCAP summary, sqlite3 log, metadata.yaml)."""
from __future__ import annotations

import argparse
import sys

from ._common import EXIT_FAILED, Subparsers


def register(sub: Subparsers) -> None:
    p = sub.add_parser("reindex", help="repair a bag whose recorder was killed, as `ros2 bag reindex` does",
                       description="Rebuild the summary and footer of each MCAP file that lacks them (every "
                                   "message of every chunk that reads is kept), take a killed sqlite3 "
                                   "writer's journal or write-ahead log into its database, and write "
                                   "metadata.yaml anew from what the files hold, so that rosbag2, rosbags "
                                   "and the Foxglove readers open the bag. Exit 1 if a damaged chunk had "
                                   "to be left out.")
    p.add_argument("bag", metavar="BAG", help="bag folder")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..bags.reindex import reindex

    meta, notes = reindex(args.bag)
    for n in notes:
        print(f"note: {n}", file=sys.stderr)
    print(f"reindexed {args.bag}: {meta.storage}, {len(meta.files)} file{'s' if len(meta.files) != 1 else ''}, "
          f"{meta.count} messages on {len(meta.topics)} topics")
    return EXIT_FAILED if any("left out" in n or "damaged record" in n for n in notes) else 0
