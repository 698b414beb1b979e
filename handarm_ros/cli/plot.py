"""``handarm plot BAG_OR_DIR --out DIR``: the thesis-style figure set of a bag or of a scenario's CSV folder."""
from __future__ import annotations

from ._common import add_config, output_dir, print_written


def register(sub):
    p = sub.add_parser("plot", help="the figure set (PNG) of a bag of the suite or a CSV folder",
                       description="Draw the figures of `handarm scenario` (arm and finger angles, point "
                                   "paths, velocities, accelerations, efforts, reactions, loads) from a "
                                   "rosbag2 bag of the suite or a folder of its CSV tables; where measured "
                                   "actuator states are there, the commanded motion against them "
                                   "(figs. 7.1-7.13).")
    p.add_argument("source", metavar="BAG_OR_DIR", help="bag folder, .mcap file, or folder of CSV tables")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory (created if missing)")
    add_config(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from ..bags.plot import plot
    from ..core import load_model

    output_dir(args.out)
    print_written(args.out, plot(args.source, args.out, load_model(args.config)))
    return 0
