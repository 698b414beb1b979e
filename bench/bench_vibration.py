#!/usr/bin/env python3
"""Cost of the vibration analyses: a tapped record's first frequency (the thesis' 10 s at 1 kHz, and an
hour of taps for the memory bound), one finger's modes (rigid and elastic phalanges), a monitor window.

    .venv/bin/python bench/bench_vibration.py [--repeat N] [--hours H]
"""
from __future__ import annotations

import argparse
import platform
import time
import tracemalloc

import numpy as np

from handarm_ros.core import load_model
from handarm_ros.core import modal
from handarm_ros.core.vibration import analyse, dominant

from _timing import best_time


def tapped(seconds, fs=1000.0, every=2.1, f=24.2, zeta=0.02, seed=0):
    """Taps every ``every`` s of a 24.2 Hz mode, built in 10 s blocks (bounded scratch), with noise."""
    t = np.arange(0.0, seconds, 1.0 / fs)
    x = 0.01 * np.random.default_rng(seed).standard_normal(t.size)
    wd = 2 * np.pi * f
    sigma = zeta * wd
    ring = np.arange(0.0, 5.0 / sigma, 1.0 / fs)
    pulse = np.exp(-sigma * ring) * np.sin(wd * ring)
    for t0 in np.arange(0.3, seconds - 1.0, every):
        i = int(t0 * fs)
        n = min(pulse.size, t.size - i)
        x[i:i + n] += pulse[:n]
    return x


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--hours", type=float, default=1.0, help="length of the long record (default 1 h)")
    args = ap.parse_args(argv)
    print(f"python {platform.python_version()}, numpy {np.__version__}, {platform.machine()}")
    x = tapped(10.0)
    t = best_time(lambda: analyse(x, 1000.0), args.repeat)
    print(f"analyse, 10 s at 1 kHz, 5 taps:               {t * 1e3:8.1f} ms")
    w = x[:2000]
    t = best_time(lambda: dominant(w, 1000.0), args.repeat)
    print(f"dominant, a 2 s monitor window:               {t * 1e3:8.2f} ms")
    long = tapped(3600.0 * args.hours)
    tracemalloc.start()
    t0 = time.perf_counter()
    r = analyse(long, 1000.0)
    dt = time.perf_counter() - t0
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    print(f"analyse, {args.hours:g} h at 1 kHz, {len(r.taps)} taps:   {dt:8.2f} s, peak {peak / 2**20:.0f} MiB "
          f"(the record itself {long.nbytes / 2**20:.0f} MiB), {r.frequency:.3f} Hz")
    model = load_model()
    t = best_time(lambda: modal.analyse_finger(model, 1, 0.0, count=10), args.repeat)
    print(f"modes of finger 1, rigid phalanges:           {t * 1e3:8.1f} ms")
    el = modal.ElasticPhalanges()
    modal.analyse_finger(model, 1, 0.0, count=10, elastic=el)  # PyNite's element matrices, once per body
    t = best_time(lambda: modal.analyse_finger(model, 1, 0.0, count=10, elastic=el), args.repeat)
    print(f"modes of finger 1, elastic phalanges:         {t * 1e3:8.1f} ms")
    t = best_time(lambda: modal.analyse_pose(model, modal.hand_pose(model, False), "arm", count=10), args.repeat)
    print(f"modes of the whole robot (270 coordinates):   {t * 1e3:8.1f} ms")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
