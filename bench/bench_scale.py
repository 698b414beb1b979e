#!/usr/bin/env python3
"""Peak memory and wall time of the offline tool against the duration.

Each run is a fresh process (``python -m handarm_ros.cli ...``) on a scenario
of the given length: the thesis scenario of section 4.5 there and back again,
0.8 s each way, so every parameter stays in its range however long it lasts.
Peak memory is the process's own high-water mark (VmHWM of /proc/<pid>/status,
read while it runs: ru_maxrss would carry over the parent's), the wall time
includes the start-up; outputs are deleted after each run unless --keep.

    .venv/bin/python bench/bench_scale.py [--durations 8 24 80] [--commands scenario coupled]
        [--dt 0.001] [--no-plots] [--out-dir DIR] [--keep]

Commands: scenario (every table: joints, points, efforts, reactions, and the
plots), coupled (`simulate --coupled`, RK4 at the 1 kHz controller rate, every
output of simulate), round-trip (`simulate`, DOP853: an open-loop replay,
which drifts off a long motion (docs/dynamics.md) but stays bounded).
"""
from __future__ import annotations

import argparse
import os
from pathlib import Path
import shutil
import subprocess
import sys
import tempfile
import time

import yaml

REPO = Path(__file__).resolve().parents[1]
COMMANDS = {
    "scenario": ["scenario"],
    "coupled": ["simulate", "--coupled"],
    "round-trip": ["simulate"],
}


def back_and_forth(path: Path, seconds: float, period: float = 0.8) -> Path:
    data = yaml.safe_load((REPO / "config" / "scenario_thesis.yaml").read_text())
    cycles = max(1, int(round(seconds / period)))
    for law in data["parameters"].values():
        (_, a), (_, b) = law["waypoints"]
        law["waypoints"] = [[i * period, a if i % 2 == 0 else b] for i in range(cycles + 1)]
    data["name"] = f"thesis scenario back and forth, {cycles} x {period} s"
    path.write_text(yaml.safe_dump(data))
    return path


def _hwm_kb(pid: int) -> int:
    try:
        with open(f"/proc/{pid}/status") as fh:
            return int(next(ln for ln in fh if ln.startswith("VmHWM:")).split()[1])
    except (OSError, StopIteration):
        return 0


def run(argv: list[str], cwd: Path) -> tuple[int, float, float, str]:
    """(exit status, wall s, peak MB, last stderr line) of one `handarm` run."""
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "handarm_ros.cli", *argv], cwd=cwd, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    peak = 0
    while proc.poll() is None:  # VmHWM only grows: the last reading before exit is the peak
        peak = max(peak, _hwm_kb(proc.pid))
        time.sleep(0.05)
    wall = time.perf_counter() - t0
    err = proc.stderr.read().strip().splitlines()
    return proc.returncode, wall, peak / 1024.0, err[-1] if err else ""


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--durations", type=float, nargs="+", default=[8.0, 24.0, 80.0], metavar="S")
    ap.add_argument("--commands", nargs="+", choices=sorted(COMMANDS), default=["scenario", "coupled"])
    ap.add_argument("--dt", type=float, default=1e-3, help="output step (default: %(default)g s)")
    ap.add_argument("--no-plots", action="store_true")
    ap.add_argument("--out-dir", type=Path, help="where the outputs go (default: a temporary directory)")
    ap.add_argument("--keep", action="store_true", help="keep the outputs")
    args = ap.parse_args(argv)
    base = args.out_dir or Path(tempfile.mkdtemp(prefix="bench_scale_"))
    base.mkdir(parents=True, exist_ok=True)
    print(f"{'command':<11} {'duration s':>10} {'samples':>9} {'wall s':>8} {'wall / sim s':>12} "
          f"{'peak MB':>8} {'output GB':>9}  status")
    rows = []
    for name in args.commands:
        for seconds in args.durations:
            scenario = back_and_forth(base / f"scenario_{seconds:g}.yaml", seconds)
            out = base / f"{name}_{seconds:g}"
            cmd = [*COMMANDS[name], "--out", str(out), "--scenario", str(scenario), "--dt", f"{args.dt:g}",
                   "--quiet"] + (["--no-plots"] if args.no_plots else [])
            rc, wall, peak, last = run(cmd, base)
            size = sum(p.stat().st_size for p in out.glob("*")) / 1e9 if out.exists() else 0.0
            samples = int(round(seconds / args.dt)) + 1
            rows.append((name, seconds, wall, peak))
            status = "ok" if rc == 0 else f"exit {rc}: {last[:80]}"
            print(f"{name:<11} {seconds:>10g} {samples:>9} {wall:>8.1f} {wall / seconds:>12.3f} {peak:>8.0f} "
                  f"{size:>9.3f}  {status}", flush=True)
            if not args.keep:
                shutil.rmtree(out, ignore_errors=True)
    for name in args.commands:
        pts = [(s, w, p) for n, s, w, p in rows if n == name]
        if len(pts) >= 2:
            (s0, w0, p0), (s1, w1, p1) = pts[0], pts[-1]
            print(f"{name}: {(w1 - w0) / (s1 - s0):.3f} wall s per simulated s (marginal), peak memory "
                  f"{p0:.0f} -> {p1:.0f} MB from {s0:g} to {s1:g} s ({(p1 - p0) / (s1 - s0) * 60:+.1f} MB per "
                  f"simulated minute)")
    if not args.out_dir and not args.keep:
        shutil.rmtree(base, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
