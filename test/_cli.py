"""What the tests of the `handarm` tool share: the sampling they run it at and how they read its output."""
from __future__ import annotations

import contextlib
import io
from pathlib import Path

from handarm_ros.cli import main

DT = 0.01
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def run_main(*argv: str) -> tuple[int, str]:
    """main(argv) in process with stdout captured: (exit code, what it printed)."""
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        rc = main(list(argv))
    return rc, printed.getvalue()


def scenario_run(out: Path, *options: str) -> tuple[Path, str]:
    """`handarm scenario` at DT into out (not existing yet: the CLI creates it): (out, summary)."""
    rc, summary = run_main("scenario", "--out", str(out), "--dt", str(DT), *options)
    assert rc == 0, summary
    return out, summary


def one_line_error(err: str) -> str:
    """The one line of a refusal on stderr, checked to be one line, prefixed, without a traceback."""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("handarm: error: "), err
    assert "Traceback" not in err
    return lines[0]
