"""Speed of the in-process octocopter: the 1 kHz onboard loop (setpoint filter, geometric controller,
allocation, motors, RK4 rigid body, wrench observer), compiled by numba, as sim seconds per wall
second, i.e. the factor over real time, stepped the way the drone SITL steps it (50 Hz acceleration
setpoints). Times are this process's CPU time (time.process_time), so other jobs on a shared machine
inflate them less than wall time; the full loop's wall-clock factor is printed too.

Also measured in the same run: the first call in this process (loading the compiled loop from the
disk cache, or compiling it when the cache is stale), a cold compile in a child process with an
empty numba cache directory (what a fresh clone pays once), and, as the baseline, the same loop with
numba's JIT disabled (NUMBA_DISABLE_JIT=1: the identical source run by the interpreter).

    .venv/bin/python bench/bench_octocopter.py [--seconds 20] [--repeats 3] [--no-cold]
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import tempfile
import time

import numpy as np


def _vehicle():
    from sitl.octocopter.params import DEFAULTS
    from sitl.octocopter.vehicle import Octocopter

    return Octocopter(DEFAULTS, drag=0.1)


def full_loop(seconds: float) -> tuple[float, float]:
    v = _vehicle()
    v.reset([13.0, 12.0, 112.0], [0.0, 0.0, 0.0])
    n = int(round(seconds * 50))
    cmds = [np.array([2.0 * math.sin(0.3 * k / 50), 1.5 * math.cos(0.2 * k / 50), 0.5]) for k in range(n)]
    t0, c0 = time.perf_counter(), time.process_time()
    for k in range(n):
        v.step(cmds[k], 0.1 * k / 50, 0.02)
    return time.process_time() - c0, time.perf_counter() - t0


def _child(args: list[str], env: dict) -> str:
    r = subprocess.run([sys.executable, __file__, *args], env={**os.environ, **env}, capture_output=True,
                       text=True, check=True)
    return r.stdout.strip().splitlines()[-1]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0, help="sim seconds per repeat")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--no-cold", action="store_true", help="skip the cold-cache compile in a child process")
    ap.add_argument("--child", choices=("first-call", "loop"), help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.child == "first-call":
        from sitl.octocopter import loop
        print(loop.compile_seconds(_vehicle))
        return 0
    if a.child == "loop":
        print(full_loop(a.seconds)[0])
        return 0

    from sitl.octocopter import loop

    first = loop.compile_seconds(_vehicle)
    rate = _vehicle().params.rate_hz
    runs = [full_loop(a.seconds) for _ in range(a.repeats)]
    full, wall = min(r[0] for r in runs), min(r[1] for r in runs)
    base_s = min(1.0, a.seconds)
    base = float(_child(["--child", "loop", "--seconds", str(base_s)], {"NUMBA_DISABLE_JIT": "1"}))
    us = lambda x, s=a.seconds: x / (s * rate) * 1e6
    print(f"octocopter, {rate} Hz inner loop, {a.seconds:g} sim s, best of {a.repeats}; load: {os.getloadavg()[0]:.1f}")
    print(f"  full onboard loop, compiled   {us(full):7.1f} µs/step  {a.seconds / full:7.1f}× real time "
          f"(requirement ≥ 100×); wall clock {a.seconds / wall:.1f}×")
    print(f"  same loop, JIT disabled       {us(base, base_s):7.1f} µs/step  {base_s / base:7.1f}× real time   "
          f"compiled is {base / base_s / (full / a.seconds):.0f}× faster")
    print(f"  first call in this process    {first:7.2f} s (compiled loop loaded from the disk cache, or compiled)")
    if not a.no_cold:
        with tempfile.TemporaryDirectory() as d:
            cold = float(_child(["--child", "first-call"], {"NUMBA_CACHE_DIR": d}))
            warm = float(_child(["--child", "first-call"], {"NUMBA_CACHE_DIR": d}))
        print(f"  cold cache: first call        {cold:7.2f} s (compile, once per clone and source change); "
              f"next process {warm:.2f} s (cache load)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
