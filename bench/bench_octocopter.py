"""Speed of the in-process octocopter: the 1 kHz onboard loop (setpoint filter, geometric controller,
allocation, motors, RK4 rigid body, wrench observer) as sim seconds per wall second, i.e. the factor
over real time, stepped the way the drone SITL steps it (50 Hz acceleration setpoints). Baselines
measured in the same run: the rigid-body RK4 step alone and the controller alone, per 1 ms step.
Times are this process's CPU time (time.process_time), so other jobs on a shared machine inflate
them less than wall time; the full loop's wall-clock factor is printed too.

    .venv/bin/python bench/bench_octocopter.py [--seconds 20] [--repeats 3]
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from sitl.octocopter import rigidbody, so3
from sitl.octocopter.params import DEFAULTS
from sitl.octocopter.vehicle import Octocopter


def full_loop(seconds: float) -> float:
    v = Octocopter(DEFAULTS, drag=0.1)
    v.reset([13.0, 12.0, 112.0], [0.0, 0.0, 0.0])
    n = int(round(seconds * 50))
    cmds = [np.array([2.0 * math.sin(0.3 * k / 50), 1.5 * math.cos(0.2 * k / 50), 0.5]) for k in range(n)]
    t0, c0 = time.perf_counter(), time.process_time()
    for k in range(n):
        v.step(cmds[k], 0.1 * k / 50, 0.02)
    return time.process_time() - c0, time.perf_counter() - t0


def rigid_body_only(steps: int) -> float:
    s = rigidbody.initial_state(w=(0.1, 0.2, 0.3))
    w = (14.7, (0.01, -0.02, 0.001))
    t0 = time.process_time()
    for _ in range(steps):
        s = rigidbody.rk4_step(s, 1e-3, lambda k: w, (0.0, 0.0, 0.0), 1.5, DEFAULTS.inertia, 0.1)
    return time.process_time() - t0


def controller_only(steps: int) -> float:
    v = Octocopter(DEFAULTS, drag=0.1)
    c = v.controller
    R = so3.quat_to_rot((0.99, 0.05, -0.08, 0.1))
    W = (0.1, -0.2, 0.05)
    t0 = time.process_time()
    for _ in range(steps):
        c.accel(R, W, (1.0, 0.5, -0.2), (0.1, 0.0, 0.0), (0.0, 0.1, 0.0), 0.3, 0.1, 0.0)
    return time.process_time() - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0, help="sim seconds per repeat")
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args(argv)
    steps = int(round(a.seconds * DEFAULTS.rate_hz))
    runs = [full_loop(a.seconds) for _ in range(a.repeats)]
    full, wall = min(r[0] for r in runs), min(r[1] for r in runs)
    body = min(rigid_body_only(steps) for _ in range(a.repeats))
    ctrl = min(controller_only(steps) for _ in range(a.repeats))
    us = lambda x: x / steps * 1e6  # noqa: E731
    print(f"octocopter, {DEFAULTS.rate_hz} Hz inner loop, {a.seconds:g} sim s, best of {a.repeats}")
    print(f"  full onboard loop   {us(full):7.1f} µs/step   {a.seconds / full:6.1f}× real time "
          f"(requirement ≥ 10×, aim 50×); wall clock {a.seconds / wall:.1f}×")
    print(f"  rigid body RK4 only {us(body):7.1f} µs/step   {a.seconds / body:6.1f}× real time   "
          f"{body / full:5.2f} of the full loop")
    print(f"  controller only     {us(ctrl):7.1f} µs/step   {a.seconds / ctrl:6.1f}× real time   "
          f"{ctrl / full:5.2f} of the full loop")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
