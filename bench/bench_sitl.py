"""Speed of the SITL as processes: `roost up SCENARIO --speedup max` real-time factor, per-tick costs.

Baseline measured in the same run, on the same scenario, seed and machine: the in-process closed loop
(harness.closedloop.run), which does the same maths without sockets. The processes' factor is printed
against real time (required: ≥ 40 for scenario 1) beside that baseline and as a ratio to it, with
each process's own cost per control tick (from its stats/<process>: busy = working, not waiting;
cpu = process CPU time including Zenoh's threads), the round trips the batched lockstep saved
(setpoint requests per tick), and how far the verdict is from the in-process one (the lockstep is
meant to give it bit for bit). Several scenarios may be given; the default is scenarios 1, 2, 3 and
octocopter1. The machine's load average is printed: on a shared machine wall-clock factors move
with it, the ratio to the baseline much less.

    .venv/bin/python bench/bench_sitl.py [SCENARIO ...] [--runs 2]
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

from guidance_service.core import GuidanceConfig, GuidanceCore
from harness import closedloop
from roost import scenario
from sitl.world import DroneWorld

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


def bench(path: Path, runs: int) -> tuple[float, float]:
    scn = scenario.load(path)
    # The compiled kernels (an octocopter's onboard loop, the world's, the guidance's) are loaded or
    # compiled here, not in the timed run: one control period of a throwaway world and guidance.
    DroneWorld(scn, scn.seed).advance()
    GuidanceCore(GuidanceConfig.from_scenario(scn))
    start = time.perf_counter()
    ref = closedloop.run(scn)
    base_wall = time.perf_counter() - start
    base_rtf = ref.verdict.t / base_wall
    ticks = round(ref.verdict.t * scn.sim.control_rate_hz)
    print(f"scenario {scn.name}, seed {scn.seed}; load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    print(f"baseline  in-process closed loop: {ref.verdict.outcome}, {ref.verdict.t:.2f} s sim in {base_wall:.2f} s: "
          f"RTF {base_rtf:.1f}, {1e6 * base_wall / ticks:.0f} µs per tick")
    rtfs = []
    for i in range(runs):
        with tempfile.TemporaryDirectory() as tmp:
            s = roost_up(path, Path(tmp))
        rtfs.append(s["realtime_factor"])
        print(f"run {i + 1}     roost up --speedup max: {s['outcome']}, {s['sim_time']:.2f} s sim in {s['wall_time']:.2f} s "
              f"lockstep ({s['total_wall_time']:.1f} s with start-up): RTF {s['realtime_factor']:.1f} "
              f"(in-process {base_rtf:.1f}, ratio {s['realtime_factor'] / base_rtf:.2f}), "
              f"{1e6 * s['wall_time'] / max(1, s['processes']['drone']['ticks']):.0f} µs per tick")
        for name, p in sorted(s["processes"].items()):
            print(f"          {name:<9} {p['ticks']:>6} ticks handled, busy {p['busy_us_per_tick']:6.0f} µs/tick, "
                  f"cpu {p['cpu_us_per_tick']:6.0f} µs/tick")
        if s.get("round_trips"):
            print(f"          {s['round_trips']} setpoint requests for {s['processes']['drone']['ticks']} ticks "
                  f"({s['processes']['drone']['ticks'] / s['round_trips']:.2f} ticks per round trip)")
        if s.get("aircraft_waits"):
            print(f"          {s['aircraft_waits']} waits for the aircraft's ack, {s['aircraft_waited']:.3f} s of wall in all "
                  f"({1e3 * s['aircraft_waited'] / s['aircraft_waits']:.2f} ms each, "
                  f"{100 * s['aircraft_waited'] / s['wall_time']:.1f} % of the lockstep)")
        v = ref.verdict
        dt = None if s["touchdown_time"] is None or v.miss_distance is None else s["touchdown_time"] - v.t
        dm = None if s["miss_distance"] is None or v.miss_distance is None else s["miss_distance"] - v.miss_distance
        exact = s["outcome"] == v.outcome and dt == 0 and dm == 0
        print(f"          verdict vs in-process: outcome {s['outcome']} / {v.outcome}, Δtouchdown "
              f"{'n/a' if dt is None else f'{dt:+.3f} s'}, Δmiss {'n/a' if dm is None else f'{dm:+.2e} m'}"
              f"{' (identical)' if exact else ''}")
    best, worst = max(rtfs), min(rtfs)
    print(f"{scn.name}: real-time factor at --speedup max: best {best:.1f}, worst {worst:.1f}; in-process {base_rtf:.1f}; "
          f"ratio {best / base_rtf:.2f}\n")
    return best, base_rtf


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenarios", nargs="*", default=[str(ROOT / "scenarios" / f"{n}.yaml") for n in
                                                     ("scenario1", "scenario2", "scenario3", "octocopter1")])
    ap.add_argument("--runs", type=int, default=2)
    args = ap.parse_args()
    rows = [(Path(p).stem, *bench(Path(p), args.runs)) for p in args.scenarios]
    print("summary (best roost up RTF, in-process RTF, ratio):")
    for name, best, base in rows:
        print(f"  {name:<14} {best:6.1f}  {base:6.1f}  {best / base:5.2f}")


if __name__ == "__main__":
    main()
