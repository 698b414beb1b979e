"""Compile (or load from numba's cache) every compiled kernel once, before it is timed.

    python -m handarm_ros.core.warmup [--jobs N]

numba compiles a kernel on its first call in a fresh environment and caches
it next to the sources; later processes load the cache. tools/test runs this
before the suite, so that no test's deadline and no benchmark's figure pays
for a compilation; a user may run it after installing. It prints what it did
and how long each took. On a cold cache it compiles in two processes where there are two cores
(``--jobs``): the direct dynamics' kernels, about half of the whole, in a second one (numba writes each
cache file whole, by a rename, so two processes compiling a shared kernel leave one good file).
"""
from __future__ import annotations

import argparse
import array
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, TextIO

import numpy as np

if TYPE_CHECKING:
    from .model import Model

# What the first start costs, as the user is told (python -m handarm_ros.core.warmup prints the measured time).
COLD_START = "two or three minutes, more on a busy machine"


def cache_is_cold() -> bool:
    """True when numba has no up-to-date cache of some compiled module, so that the next start compiles.

    Cheap (a directory listing, no numba import): each core module with cached kernels must
    have an index file (``__pycache__/<module>.<function>-<line>.py<ver>.nbi``, or under
    NUMBA_CACHE_DIR) at least as new as its source; numba itself recompiles when the source changed."""
    here = Path(__file__).resolve().parent
    tag = f"py{sys.version_info.major}{sys.version_info.minor}"
    custom = os.environ.get("NUMBA_CACHE_DIR")  # numba then caches there only, in a tree of the source paths
    for src in sorted(here.glob("*.py")):
        if src.name == Path(__file__).name:
            continue
        try:
            if "cache=True" not in src.read_text(encoding="utf-8"):
                continue
            pattern = f"{src.stem}.*.{tag}.nbi"
            found = Path(custom).rglob(pattern) if custom else (here / "__pycache__").glob(pattern)
            newest = max((f.stat().st_mtime for f in found), default=None)
            if newest is None or newest < src.stat().st_mtime:
                return True
        except OSError:
            return True
    return False


def announce_if_cold(prog: str, out: TextIO | None = None) -> bool:
    """Tell the user, before it happens, that this start compiles the kernels and about how long."""
    if not cache_is_cold():
        return False
    print(f"{prog}: first start: compiling the numba kernels ({COLD_START}; cached for later starts; "
          f"`python -m handarm_ros.core.warmup` does it ahead)", file=out or sys.stderr, flush=True)
    return True


DIRECT = "direct dynamics' compiled right-hand side and RK4 (simulate)"  # the half a second process compiles


def warm(out: TextIO = sys.stderr, part: str | None = None) -> float:
    """Call each compiled entry point once on the default model; returns the total seconds. ``part``:
    'direct' the direct dynamics' kernels alone, 'rest' all but those, None everything."""
    from . import load_model
    from . import direct_kernel, drive
    from .actuators import actuator_models
    from .admission import SampleLimits
    from .eom import THESIS, mass_matrix_and_bias, solve_accelerations
    from .dynamics import Loads, efforts, inverse_dynamics
    from .eom_kernel import accelerations_fn
    from .fast import efforts_one, velocity_kinematics
    from .kinematics import kinematics
    from .motion import load_motion
    from .model import N_CONTROL
    from .playback import MotionSampler, no_load_speeds
    from .plant import Plant
    from .stream import ActuatorLoad, SampleDynamics, SampleKinematics

    def admission(model: Model) -> object:
        # as the nodes' inputs call it: a message's array.array fields, or numpy zeros for the accelerations,
        # or three aligned float64 views (a message read from its bytes, nodes.messages.RawReader)
        limits = SampleLimits(model.admissible_ranges, no_load_speeds(model))
        d = array.array("d", bytes(8 * N_CONTROL))
        out = np.zeros((3, N_CONTROL))
        order = np.arange(N_CONTROL, dtype=np.intp)
        limits.gather(d, d, d, order, out)
        limits.gather(d, d, np.zeros(N_CONTROL), order, out)
        limits.gather(np.zeros(N_CONTROL), np.zeros(N_CONTROL), np.zeros(N_CONTROL), order, out)
        return ActuatorLoad(model).update(np.zeros(N_CONTROL), np.zeros(N_CONTROL))

    def eom(model: Model, q: np.ndarray, z: np.ndarray) -> np.ndarray:
        A, D = mass_matrix_and_bias(model, q, z)
        return solve_accelerations(A, D, z)

    model = load_model()
    q = np.mean(model.admissible_ranges, axis=1)
    z = np.zeros_like(q)
    steps = [
        ("kinematics", lambda: kinematics(model, q, z, z)),
        ("inverse dynamics", lambda: inverse_dynamics(model, q, z, z, Loads())),
        ("efforts", lambda: efforts(model, q, z, z)),
        ("kinematics without accelerations", lambda: velocity_kinematics(model, q, z)),
        ("kinematics, threaded batch", lambda: kinematics(model, np.tile(q, (64, 1)), parallel=True)),
        ("efforts, threaded batch", lambda: efforts(model, np.tile(q, (64, 1)), parallel=True)),
        ("one-sample dynamics (nodes)", lambda: SampleDynamics(model, Loads())(q, z, z)),
        ("one-sample kinematics (nodes)", lambda: SampleKinematics(model, np.arange(len(model.joints)))(q, z, z)),
        ("one-sample efforts (simulate's round trip)", lambda: efforts_one(model, Loads())(q, z, z)),
        ("input admission and actuator loads (kinematics, inverse_dynamics)", lambda: admission(model)),
        ("motion sampler (trajectory_generator)", lambda: MotionSampler(load_motion()).sample(0.123)),
        ("equations of motion (simulate)", lambda: eom(model, q, z)),
        ("one right-hand side in one call", lambda: accelerations_fn(model)(q, z, z)),
        ("equations of motion, the thesis' check", lambda: mass_matrix_and_bias(model, q, z, method=THESIS)),
        (DIRECT, lambda: direct_kernel.warm(model)),
        ("drive law, envelope, status rule", lambda: (
            [(a.effort(0.0, 0.0, 0.0), a.status_at(0.0, 0.0, 0.0)) for a in actuator_models(model)],
            drive.effort_status_v(True, 1.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0),
            drive.envelope_ratio_v(1.0, 1.0, 0.0, 0.0))),
        ("coupled plant step (hardware_sim)", lambda: Plant(model, dynamics="coupled").step()),
        ("kinematic plant step (hardware_sim)", lambda: Plant(model, dynamics="kinematic").step()),
    ]
    total = 0.0
    for what, fn in steps:
        if part is not None and (what == DIRECT) != (part == "direct"):
            continue
        t0 = time.perf_counter()
        fn()
        dt = time.perf_counter() - t0
        total += dt
        print(f"warmup: {what}: {dt:.1f} s", file=out, flush=True)
    return total


def _jobs(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(f"must be a whole number of processes, 1 or more, got {text!r}")
    return n


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m handarm_ros.core.warmup", description=__doc__.split("\n\n")[0])
    ap.add_argument("--jobs", type=_jobs, default=min(2, os.cpu_count() or 1), metavar="N",
                    help="processes compiling at once on a cold cache (default: 2 where there are 2 cores or more; "
                         "more than 2 is as 2)")
    ap.add_argument("--part", choices=("direct", "rest"), help=argparse.SUPPRESS)  # what a second process does
    args = ap.parse_args(argv)
    if args.part is not None:
        warm(part=args.part)
        return 0
    print("warmup: compiling the numba kernels (several minutes the first time, cached after)", file=sys.stderr,
          flush=True)
    t0 = time.perf_counter()
    second = None
    if args.jobs >= 2 and cache_is_cold():
        second = subprocess.Popen([sys.executable, "-m", "handarm_ros.core.warmup", "--part", "direct"])
    try:
        warm(part=None if second is None else "rest")
        code = 0 if second is None else second.wait()
    finally:
        if second is not None and second.poll() is None:
            second.kill()
            second.wait()
    if code:
        print(f"warmup: error: the second process compiling the direct dynamics exited {code}", file=sys.stderr)
        return 1
    print(f"warmup: done in {time.perf_counter() - t0:.1f} s" + (" (two processes)" if second else ""),
          file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
