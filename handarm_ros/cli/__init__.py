"""``handarm``: the offline command-line tool (no ROS needed).

Subcommands:
  handarm scenario --out DIR [--config FILE] [--scenario FILE] [--dt S] [--no-plots] [--tables LIST]
                   [--tip-force FINGER FX FY FZ]... [--tip-moment FINGER MX MY MZ]... [--gravity GX GY GZ]
                   [--payload MASS X Y Z] [--no-dynamics] [--quiet]
      sample a scenario, compute the kinematics of chapters 4-5 and the
      inverse dynamics of chapter 6 by both methods, chunk by chunk, write
      DIR/joints.csv, DIR/points.csv, DIR/efforts.csv, DIR/reactions.csv as
      they are computed and the thesis-style PNGs, and print the actuator
      sizing table.
  handarm simulate --out DIR [--config FILE] [--scenario FILE] [--efforts FILE]
                   [--interp cubic|linear|previous] [--coupled] [--control-rate HZ] [--method M]
                   [--step S] [--rtol R] [--atol A] [--dt S] [--t-end T]
                   [LOADS] [--no-plots] [--quiet]
      direct dynamics of chapter 7: integrate the equations of motion under
      the inverse-dynamics efforts of the scenario (the round trip), a
      recorded effort table, or the actuator models driven by the scenario
      (--coupled), with end stops; stream DIR/joints.csv,
      DIR/imposed_vs_simulated.csv, DIR/efforts_applied.csv (and
      DIR/status.csv when coupled), write DIR/events.csv, figs. 7.1-7.13, and
      print the deviation from the scenario.
  handarm compensate --joints LIST --out FILE [--kind counterweight|spring|both] [--bounds FILE] [--plot FILE]
                     [--hold-limit FRACTION] [--starts N] [--force] ...
      design counterweights and/or springs for the named servos (section 6.4's conclusion) within bounds,
      print the sizing before and after side by side, write the compensated model file (and the figure).
  handarm urdf [--config FILE] [--out FILE]
      print (or write) the URDF of the model.
  handarm info BAG | handarm export BAG --csv DIR | handarm plot BAG_OR_DIR --out DIR | handarm reindex BAG
      a bag's topics, counts, rates and whether it was cut short; the scenario's CSV tables from any bag of
      the suite; the figure set from a bag or a CSV folder (handarm scenario --bag BAGDIR writes one); a
      killed recorder's bag made whole (summaries, journal, metadata.yaml).
  handarm modal-signal FILE [--column NAME] [--topic TOPIC] [--fmin HZ] [--fmax HZ] [--out DIR]
      first natural frequency ('<number> Hz' first), resolution, confidence,
      next peaks, damping of a tapped record from a CSV or a bag (section 8.2).
  handarm modal (--finger N [--theta DEG] [--sweep] | --hand | --arm) [--flexed] [--out DIR] [--scale S]
      natural frequencies and modes of rigid bodies on elastic joints (8.1).
  handarm modal-fit --target HZ [--finger N] [--theta DEG]
      the joint stiffness scale that matches a measured first frequency.

Any length runs in bounded memory: the work goes in chunks of samples
(runs.SCENARIO_CHUNK, runs.SIMULATE_CHUNK), each table is streamed to a temporary file
renamed into place at the end (export.TableWriter), the sizing is carried
from chunk to chunk (sizing.Sizer) and the plots are drawn from at most
plots.PLOT_SAMPLES samples. The output size is estimated from the first
chunk: announced on stderr above export.Tables.ANNOUNCE_BYTES, refused when the disk
cannot hold it. Progress goes to stderr (Progress: a line rewritten in place
on a terminal, a plain line every 15 s otherwise, nothing with --quiet).

Errors the user can fix (a refused model or scenario, a loop that does not
assemble, a file that cannot be written, an absurd sample count, an output
path that is a device, a FIFO, a socket or empty: handarm_ros.outputs checks
every path before any work) end with one line ``handarm: error: <message>``
on stderr naming the file and its role, and exit code 2; valid but
implausible values give ``handarm: warning: ...`` lines and go on. Heavy
imports (numpy-based core, matplotlib) happen inside the subcommands, so
``handarm --help`` stays fast. A simulation whose integrator fails or stalls,
or whose motion leaves an assembly range or turns non-finite, writes what it
has, prints the cause (the time, the finger) and exits with code 1 (130 on
Ctrl-C, 143 on SIGTERM, which unwinds the same way: temporary files removed,
the outputs computed kept).
A closed stdout pipe (``handarm ... | head``) silences the summary and
changes nothing else.

Layout: one module per subcommand in this package, each with ``register(sub)``
(adds its parser and sets ``func=run``) and ``run(args) -> int``, raising
:class:`CliError` (or a core ``HandarmError``) for what the user can fix; what
they share is in ``_common``; the work itself is in library functions
(:mod:`handarm_ros.runs`, :mod:`handarm_ros.core`) that the nodes call too. A new
subcommand is a new module listed in ``SUBCOMMANDS``.
"""
from __future__ import annotations

import argparse
import importlib
import io
import os
import re
import signal
import sys
import warnings
from collections.abc import Sequence
from types import FrameType
from typing import Any, NoReturn, TextIO

from .. import __version__
from ._common import EXIT_INTERRUPTED, EXIT_TERMINATED, EXIT_USAGE, MAX_SAMPLES, PROG, Progress, \
    Terminated, error, os_message
from .errors import CliError

__all__ = ["main", "build_parser", "CliError", "Progress", "MAX_SAMPLES", "SUBCOMMANDS"]


# The modules of the subcommands, in the order of `handarm --help`.
SUBCOMMANDS = ("scenario", "simulate", "compensate", "urdf", "info", "export", "plot", "reindex", "modal_signal",
               "modal", "modal_fit")


class _Parser(argparse.ArgumentParser):
    """ArgumentParser that reads "-9.81e0" and "-3e-2" as the numbers they are:
    argparse's own test for a negative number misses the exponent form and
    takes them for options ("expected 3 arguments")."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = NEGATIVE_NUMBER


NEGATIVE_NUMBER = re.compile(r"^-(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?$|^-(?:inf|infinity|nan)$", re.IGNORECASE)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog=PROG,
        description="Offline tools for the hand-arm robot: kinematics and dynamics of the thesis "
                    "scenario, direct-dynamics simulation, CSV export, plots, URDF, natural frequencies "
                    "from signals and from the model.",
    )
    parser.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in SUBCOMMANDS:
        importlib.import_module(f"{__name__}.{name}").register(sub)
    return parser


class _PipeSafe(io.TextIOBase):
    """stdout that a closed pipe (``handarm ... | head -3``) silences instead
    of ending the run with "Broken pipe": the work and its files complete,
    the exit status is the command's. Each write is flushed, so the broken
    pipe shows here and not at interpreter exit."""

    def __init__(self, stream: TextIO) -> None:
        super().__init__()
        self._stream = stream
        self.broken = False

    def write(self, text: str) -> int:
        if not self.broken:
            try:
                self._stream.write(text)
                self._stream.flush()
            except BrokenPipeError:
                self._silence()
        return len(text)

    def flush(self) -> None:
        if not self.broken:
            try:
                self._stream.flush()
            except BrokenPipeError:
                self._silence()

    def _silence(self) -> None:
        self.broken = True
        try:  # later flushes of the real stdout (at exit) go nowhere, quietly
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, self._stream.fileno())
            os.close(devnull)
        except (OSError, ValueError, io.UnsupportedOperation):
            pass

    def isatty(self) -> bool:
        return False if self.broken else self._stream.isatty()

    def writable(self) -> bool:
        return True


def _show_warning(message: Warning | str, category: type[Warning], filename: str, lineno: int,
                  file: TextIO | None = None, line: str | None = None) -> None:
    print(f"{PROG}: warning: {message}", file=sys.stderr)


def _on_sigterm(signum: int, frame: FrameType | None) -> NoReturn:
    # SIGTERM unwinds like Ctrl-C: every temporary file is removed on the way out and a
    # simulation keeps what it computed. A second SIGTERM kills at once.
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    raise Terminated()


def main(argv: Sequence[str] | None = None) -> int:
    Terminated.received = False
    try:  # before any heavy import: a SIGTERM while numpy loads leaves nothing behind either
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
    except ValueError:  # not the main thread (main() called from a test's thread)
        previous = None
    try:
        return _main(argv)
    finally:
        # whatever was interrupted where (even between a file's creation and the code
        # that would remember it), no temporary file outlives the command
        from ..outputs import remove_temporaries
        remove_temporaries()
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _main(argv: Sequence[str] | None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)  # usage errors: argparse exits 2 itself
    if args.command is None:
        parser.print_help(sys.stderr)
        return EXIT_USAGE
    from ..core.errors import HandarmError

    stdout = sys.stdout
    sys.stdout = _PipeSafe(stdout)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("always", UserWarning)
            warnings.showwarning = _show_warning
            rc = int(args.func(args) or 0)
        return EXIT_TERMINATED if Terminated.received else rc
    except (HandarmError, CliError) as exc:
        return error(str(exc))
    except BrokenPipeError:  # a pipe closed on stderr too: nothing left to tell
        return 0
    except OSError as exc:
        return error(os_message(exc))
    except KeyboardInterrupt:
        print(f"{PROG}: {'terminated' if Terminated.received else 'interrupted'}", file=sys.stderr)
        return EXIT_TERMINATED if Terminated.received else EXIT_INTERRUPTED
    finally:
        sys.stdout = stdout
