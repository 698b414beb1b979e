"""``handarm urdf``: the URDF of the model, printed or written."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ._common import Subparsers, add_config, output_file
from .errors import CliError


def register(sub: Subparsers) -> None:
    p = sub.add_parser("urdf", help="print or write the URDF of the model",
                       description="Generate the URDF of the model (the kinematic tree; loop-closing "
                                   "joints are not part of URDF).")
    add_config(p)
    p.add_argument("--out", metavar="FILE", help="write to FILE instead of standard output")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..core.loader import load_model

    if args.out is not None:
        output_file(args.out)  # a device, FIFO, directory or '' refused before any work
    model = load_model(args.config)
    try:
        from ..core.urdf import urdf_xml
    except ModuleNotFoundError as exc:
        if exc.name == f"{__package__.rpartition('.')[0]}.core.urdf":
            raise CliError("URDF export is not available in this build (handarm_ros.core.urdf is missing)") \
                from None
        raise
    xml = urdf_xml(model)
    if args.out is not None:
        from ..outputs import write_text

        out = write_text(Path(args.out), xml if xml.endswith("\n") else xml + "\n")
        print(f"wrote {out}", file=sys.stderr)
    else:
        sys.stdout.write(xml if xml.endswith("\n") else xml + "\n")
    return 0

