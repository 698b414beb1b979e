"""``handarm modal-signal``: the first natural frequency of a measured signal (section 8.2)."""
from __future__ import annotations

import argparse
import math
from pathlib import Path

from ._common import Subparsers, output_dir
from .errors import CliError


def register(sub: Subparsers) -> None:
    p = sub.add_parser(
        "modal-signal", help="first natural frequency, damping and next peaks of a vibration record (CSV or bag)",
        description="Read one signal from a CSV (time in column t) or from a bag topic (a field path such as "
                    "position[3]), find the taps, and print the first natural frequency first, as '<number> Hz', "
                    "then its resolution, a confidence, the next peaks, the stationary lines (hum) and the "
                    "damping ratio from the decay. Method: docs/vibrations.md.")
    p.add_argument("file", metavar="FILE",
                   help="a CSV table with a column t, or a bag (a rosbag2 directory, an .mcap file, a ROS 1 .bag)")
    p.add_argument("--column", metavar="NAME",
                   help="CSV: the column (default the first besides t); bag: the field path (default data)")
    p.add_argument("--topic", metavar="TOPIC", help="read FILE as a bag, this topic")
    p.add_argument("--fmin", type=float, default=1.0, metavar="HZ", help="lowest frequency searched (default 1)")
    p.add_argument("--fmax", type=float, metavar="HZ", help="highest frequency searched (default 0.45 x rate)")
    p.add_argument("--out", metavar="DIR", help="write DIR/signal_spectrum.png (fig. 8.39)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..core.errors import SignalError
    from ..core.vibration import LOW_CONFIDENCE, analyse, uniform_record
    from ..errors import PathError
    from ..outputs import input_file_or_dir
    from ..signals import read_bag_signal, read_csv_signal

    for name in ("fmin", "fmax"):
        v = getattr(args, name)
        if v is not None and not (math.isfinite(v) and v >= 0):
            raise CliError(f"--{name}: must be a non-negative number of Hz, got {v:g}")
    if args.out is not None:
        output_dir(args.out)
    try:
        path = input_file_or_dir(args.file, "bag" if args.topic else "signal")
    except PathError as exc:
        raise CliError(str(exc)) from None
    try:
        if args.topic:
            t, x = read_bag_signal(path, args.topic, args.column or "data")
            what, unit = f"{args.topic} {args.column or 'data'}", "message"
        else:
            if path.is_dir():
                raise CliError(f"{path} is a directory: a bag needs --topic")
            t, x, col = read_csv_signal(path, args.column)
            what, unit = col, "data row"
        try:
            t, x, note = uniform_record(t, x, unit)
        except SignalError as exc:
            raise SignalError(f"{'bag' if args.topic else 'signal'} {path}: {exc}") from None
        fs = 1.0 / (t[1] - t[0])
        try:
            r = analyse(x, fs, fmin=args.fmin, fmax=args.fmax)
        except SignalError as exc:
            raise SignalError(f"{'bag' if args.topic else 'signal'} {path}: {exc}") from None
    except SignalError as exc:
        raise CliError(str(exc)) from None
    if r.confidence < LOW_CONFIDENCE:
        print(f"{r.frequency:.3f} Hz  low confidence: {r.confidence:.2f} (below {LOW_CONFIDENCE:g}: the peak stands "
              f"little above the spectrum's floor or the taps disagree; try --fmin above a drift or hum)")
    else:
        print(f"{r.frequency:.3f} Hz")
    if note:
        print(f"note        {note}")
    print(f"resolution  {r.resolution:.4f} Hz (FFT bin of the {t[-1] - t[0] + 1 / fs:.3g} s record at "
          f"{fs:.6g} Hz; the peak interpolated between bins)")
    print(f"confidence  {r.confidence:.3f}")
    nxt = ", ".join(f"{p.frequency:.2f} Hz" for p in r.next_peaks) or "none"
    print(f"next peaks  {nxt}")
    if r.steady_lines:
        print("steady      " + ", ".join(f"{p.frequency:.2f} Hz" for p in r.steady_lines)
              + " (stationary lines: hum, not modes)")
    if math.isfinite(r.damping):
        n = sum(math.isfinite(tp.damping) for tp in r.taps)
        print(f"damping     zeta = {r.damping:.4f} +- {r.damping_spread:.4f} (from the decay of {n} taps)")
    else:
        print("damping     not estimated (no decay of three periods or more)")
    if r.taps:
        print(f"taps        {len(r.taps)}: " + ", ".join(f"{tp.start:.2f} s ({tp.frequency:.2f} Hz)"
                                                          for tp in r.taps[:10])
              + (" ..." if len(r.taps) > 10 else ""))
    else:
        print("taps        none found: analysed as a stationary record (Hann window)")
    if args.out:
        from ..vibration_plots import signal_and_spectrum

        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)  # checked before the work
        png = signal_and_spectrum(out / "signal_spectrum.png", t, x, r, title=f"{path.name}: {what}")
        print(f"wrote {png}")
    return 0
