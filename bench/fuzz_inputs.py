#!/usr/bin/env python3
"""Fuzz the offline tool's inputs: mutate the shipped model and scenario files, an efforts table
and a signal CSV written by the tool itself, run the subcommand that reads each, and check that
no traceback appears (every line on stderr is the tool's own ``handarm: ...``, the exit status is
0, 1 or 2) and that no file outside the output directory changes.

Property-based (hypothesis): a mutation is a list of edits, each one of: a value replaced by a
nasty one (a date of month 13, ``!!int abc``, an alias, 5,000 digits, 1e300, NaN, a flow bracket,
a NUL or 0xff byte ...), a line deleted or repeated, bytes flipped, the file cut short.

    .venv/bin/python bench/fuzz_inputs.py [--examples N] [--seed S]

The suite runs a few examples of each (test/test_fuzz_inputs.py); this script runs many.
"""
from __future__ import annotations

import argparse
import contextlib
import hashlib
import io
import math
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from handarm_ros.cli import main
from handarm_ros.core.model import default_model_path
from handarm_ros.core.motion import default_scenario_path

NASTY = ["2024-13-45", "2024-01-05", "!!int abc", "!!bool maybe", "!!float x", "9" * 5000, "1e300", "-1e300",
         ".nan", ".inf", "nan", "1e999", "&a 1", "*a", "<<: *a", "{", "}", "[", "]", "", "~", "null", "yes",
         "pi/0", "3*pi/4", "-0", "0", "1e-320", "'x'", "\"\\x00\"", "[1, 2, 3]", "{a: 1}", "!!binary AAAA",
         "!!python/object:os.system", "\x00", "\xff", "\t", "#", ",", "abc", "-1", "1e15", "123456789012345678901"]


@st.composite
def mutations(draw, n_lines: int):
    edits = []
    for _ in range(draw(st.integers(1, 4))):
        kind = draw(st.sampled_from(["value", "delete", "repeat", "flip", "cut"]))
        edits.append((kind, draw(st.integers(0, max(0, n_lines - 1))), draw(st.sampled_from(NASTY)),
                      draw(st.integers(0, 10**9))))
    return edits


def apply(text: str, edits) -> bytes:
    lines = text.splitlines(keepends=True)
    data = None
    for kind, line, nasty, r in edits:
        if not lines:
            break
        i = line % len(lines)
        if kind == "value":  # the i-th line's r-th number or word replaced
            words = [w for w in _tokens(lines[i])] or [(0, 0)]
            a, b = words[r % len(words)]
            lines[i] = lines[i][:a] + nasty + lines[i][b:]
        elif kind == "delete":
            del lines[i]
        elif kind == "repeat":
            lines.insert(i, lines[i])
        elif kind == "cut":
            lines = lines[:i]
    data = "".join(lines).encode("utf-8", "surrogateescape")
    for kind, _line, _, r in edits:
        if kind == "flip" and data:
            k = r % len(data)
            data = data[:k] + bytes([data[k] ^ (1 << (r % 8))]) + data[k + 1:]
    return data


def _tokens(line: str):
    out, start = [], None
    for k, c in enumerate(line + " "):
        if c.isalnum() or c in "._-+*/":
            start = k if start is None else start
        elif start is not None:
            out.append((start, k))
            start = None
    return out


def snapshot(root: Path, skip: Path) -> dict:
    """Path -> (kind, size, digest) of every entry under root except the output directory."""
    out = {}
    for p in sorted(root.rglob("*")):
        if p == skip or skip in p.parents:
            continue
        if p.is_file() and not p.is_symlink():
            out[p] = ("file", p.stat().st_size, hashlib.sha1(p.read_bytes()).hexdigest())
        else:
            out[p] = ("dir" if p.is_dir() else "other", 0, "")
    return out


class Target:
    """One input file of the tool, the command that reads it, and its shipped text."""

    def __init__(self, name: str, text: str, command):
        self.name, self.text, self.command = name, text, command

    def run(self, work: Path, edits) -> tuple[int, str]:
        path = work / self.name
        path.write_bytes(apply(self.text, edits))
        out = work / "out"
        before = snapshot(work, out) | snapshot(default_model_path().parent, out)
        err = io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            try:
                rc = main([str(a) for a in self.command(path, out)])
            except BaseException as exc:  # noqa: BLE001 - what escapes main() is a traceback for the user
                raise AssertionError(f"{self.name}: {type(exc).__name__} escaped: {exc}; edits {edits}") from exc
        after = snapshot(work, out) | snapshot(default_model_path().parent, out)
        text = err.getvalue()
        stray = [ln for ln in text.splitlines() if ln.strip() and not ln.startswith("handarm: ")]
        assert rc in (0, 1, 2), (self.name, rc, text, edits)
        assert not stray, (self.name, stray[:3], edits)
        assert before == after, (self.name, sorted(set(before.items()) ^ set(after.items()))[:3], edits)
        shutil.rmtree(out, ignore_errors=True)
        return rc, text


def targets(work: Path) -> list[Target]:
    """The model, the scenario, an efforts table and a signal, each with its command."""
    scenario_out = work / "scenario_out"
    with contextlib.redirect_stdout(io.StringIO()):
        assert main(["scenario", "--out", str(scenario_out), "--dt", "0.1", "--no-plots", "--tables", "efforts",
                     "-q"]) == 0
    efforts = (scenario_out / "efforts.csv").read_text()
    shutil.rmtree(scenario_out)
    t = np.arange(0.0, 2.0, 1e-3)
    x = np.where(t >= 0.3, np.exp(-0.02 * 2 * math.pi * 24.2 * (t - 0.3)) * np.sin(2 * math.pi * 24.2 * (t - 0.3)),
                 0.0)
    signal = "t,velocity\n" + "".join(f"{a!r},{b!r}\n" for a, b in zip(t.tolist(), x.tolist(), strict=True))
    fast = ["--dt", "0.4", "--no-plots", "-q"]
    return [
        Target("model.yaml", default_model_path().read_text(),
               lambda p, out: ["scenario", "--out", out, "--config", p, *fast]),
        Target("scenario.yaml", default_scenario_path().read_text(),
               lambda p, out: ["scenario", "--out", out, "--scenario", p, *fast]),
        Target("efforts.csv", efforts,
               lambda p, out: ["simulate", "--out", out, "--efforts", p, "--t-end", "0.02", "--dt", "0.01",
                               "--no-plots", "-q"]),
        Target("signal.csv", signal, lambda p, out: ["modal-signal", p]),
    ]


def fuzz(target: Target, work: Path, examples: int, seed: int | None = None) -> dict:
    """Run ``examples`` mutations of one target; returns the exit statuses counted."""
    counts: dict[int, int] = {}
    n_lines = max(1, target.text.count("\n"))

    @settings(max_examples=examples, deadline=None, database=None, derandomize=seed is None,
              suppress_health_check=list(HealthCheck))
    @given(mutations(n_lines))
    def check(edits):
        rc, _ = target.run(work, edits)
        counts[rc] = counts.get(rc, 0) + 1

    if seed is not None:
        check = __import__("hypothesis").seed(seed)(check)
    check()
    return counts


def main_(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--examples", type=int, default=200, help="mutations per input file (default 200)")
    ap.add_argument("--seed", type=int, help="random seed (default: hypothesis' derandomized run)")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        for target in targets(work):
            w0 = time.perf_counter()
            counts = fuzz(target, work, args.examples, args.seed)
            print(f"{target.name:14s} {sum(counts.values()):5d} mutations, exit statuses "
                  f"{dict(sorted(counts.items()))}, {time.perf_counter() - w0:.1f} s: no traceback, nothing "
                  f"outside the output changed")
    return 0


if __name__ == "__main__":
    os.environ.setdefault("PYTHONHASHSEED", "0")
    sys.exit(main_())
