"""Speed of the SITL as processes: `roost up SCENARIO --speedup max` real-time factor, per-tick costs.

Baseline measured in the same run, on the same scenario, seed and machine: the in-process closed loop
(harness.closedloop.run), which does the same maths without sockets. The processes' factor is printed
against real time (1×; done-when: ≥ 20, aim 50) and as a ratio to that baseline, with each process's
own cost per control tick (from its stats/<process>: busy = working, not waiting; cpu = process
CPU time including Zenoh's threads).

    .venv/bin/python bench/bench_sitl.py [--scenario scenarios/scenario1.yaml] [--runs 2]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from harness import closedloop
from roost import scenario

ROOT = Path(__file__).resolve().parent.parent


def roost_up(path: Path, out: Path) -> dict:
    exe = Path(sys.executable).with_name("roost")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "harness.cli"]
    cmd += ["up", str(path), "--speedup", "max", "--free-ports", "--summary", str(out / "summary.json"),
            "--run-dir", str(out / "run")]
    res = subprocess.run(cmd, capture_output=True, text=True, env=dict(os.environ, ROOST_RUN=f"bench-{os.getpid()}"))
    if res.returncode not in (0, 1):
        raise SystemExit(f"roost up failed ({res.returncode}): {res.stderr.strip()}")
    return json.loads((out / "summary.json").read_text())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default=str(ROOT / "scenarios" / "scenario1.yaml"))
    ap.add_argument("--runs", type=int, default=2)
    args = ap.parse_args()
    path = Path(args.scenario)
    scn = scenario.load(path)

    start = time.perf_counter()
    ref = closedloop.run(scn)
    base_wall = time.perf_counter() - start
    base_rtf = ref.verdict.t / base_wall
    ticks = round(ref.verdict.t * scn.sim.control_rate_hz)
    print(f"scenario {scn.name}, seed {scn.seed}; load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    print(f"baseline  in-process closed loop: {ref.verdict.outcome}, {ref.verdict.t:.1f} s sim in {base_wall:.2f} s: "
          f"RTF {base_rtf:.1f}, {1e6 * base_wall / ticks:.0f} µs per tick")

    rtfs = []
    for i in range(args.runs):
        with tempfile.TemporaryDirectory() as tmp:
            s = roost_up(path, Path(tmp))
        rtfs.append(s["realtime_factor"])
        print(f"run {i + 1}     roost up --speedup max: {s['outcome']}, {s['sim_time']:.1f} s sim in {s['wall_time']:.2f} s "
              f"lockstep ({s['total_wall_time']:.1f} s with start-up): RTF {s['realtime_factor']:.1f}, "
              f"{1e6 * s['wall_time'] / max(1, s['processes']['drone']['ticks']):.0f} µs per tick")
        for name, p in sorted(s["processes"].items()):
            print(f"          {name:<9} {p['ticks']:>6} ticks handled, busy {p['busy_us_per_tick']:6.0f} µs/tick, "
                  f"cpu {p['cpu_us_per_tick']:6.0f} µs/tick")
        same = (s["outcome"] == ref.verdict.outcome and abs(s["touchdown_time"] - ref.verdict.t) <= 1 / scn.sim.control_rate_hz
                and abs(s["miss_distance"] - ref.verdict.miss_distance) <= 0.05)
        print(f"          same verdict as in-process (touchdown within a tick, miss within 5 cm): {same}")
    best, worst = max(rtfs), min(rtfs)
    print(f"real-time factor at --speedup max: best {best:.1f}, worst {worst:.1f} (done-when ≥ 20, aim 50); "
          f"ratio to the in-process baseline: {best / base_rtf:.2f}")


if __name__ == "__main__":
    main()
