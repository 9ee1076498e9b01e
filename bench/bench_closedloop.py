"""Speed of the in-process closed loop (harness.closedloop.run): sim seconds per wall second.

Baselines measured in the same run, on the same scenario and machine:
- the drone world alone (sitl.world.DroneWorld.advance with a fixed hover command, no guidance, no
  aircraft): what the physics, sensors and judge cost by themselves;
- the P5 tracking simulation (harness.tracking.simulate): truth + sampled filter + law, no mission logic.
The closed loop's factor is printed against real time (1×) and as a ratio to each baseline.

    .venv/bin/python bench/bench_closedloop.py [--scenario scenarios/scenario1.yaml] [--seeds 3]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from harness import closedloop, tracking
from roost import scenario
from sitl.world import DroneWorld

ROOT = Path(__file__).resolve().parent.parent


def closed_loop(scn, seeds) -> tuple[float, float, list[str]]:
    sim = wall = 0.0
    outcomes = []
    for s in seeds:
        start = time.perf_counter()
        res = closedloop.run(scn, s)
        wall += time.perf_counter() - start
        sim += res.verdict.t
        outcomes.append(res.verdict.outcome)
    return sim, wall, outcomes


def world_only(scn, seeds, duration: float) -> tuple[float, float]:
    sim = wall = 0.0
    for s in seeds:
        world = DroneWorld(scn, s)
        hover = np.zeros(3)
        start = time.perf_counter()
        while world.t < duration:
            world.gps_fix()
            world.command(hover, world.t)
            if world.advance() is not None:
                break
        wall += time.perf_counter() - start
        sim += world.t
    return sim, wall


def tracking_only(scn, seeds, duration: float) -> tuple[float, float]:
    wall = 0.0
    for s in seeds:
        start = time.perf_counter()
        tracking.simulate(scn, duration=duration, seed=s)
        wall += time.perf_counter() - start
    return duration * len(seeds), wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default=str(ROOT / "scenarios" / "scenario1.yaml"))
    ap.add_argument("--seeds", type=int, default=3)
    args = ap.parse_args()
    scn = scenario.load(args.scenario)
    seeds = [scn.seed + k for k in range(args.seeds)]

    sim, wall, outcomes = closed_loop(scn, seeds)
    mean_sim = sim / len(seeds)
    w_sim, w_wall = world_only(scn, seeds, mean_sim)
    t_sim, t_wall = tracking_only(scn, seeds, mean_sim)
    loop, world, track = sim / wall, w_sim / w_wall, t_sim / t_wall
    print(f"scenario {scn.name}, seeds {seeds[0]}..{seeds[-1]}, outcomes {outcomes}, "
          f"{sim:.1f} sim s in {wall:.2f} wall s")
    print(f"closed loop (harness.closedloop.run):      {loop:8.1f}x real time")
    print(f"baseline, drone world alone:             {world:8.1f}x real time  -> closed loop / world    = {loop / world:.3f}")
    print(f"baseline, P5 tracking (harness.tracking):  {track:8.1f}x real time  -> closed loop / tracking = {loop / track:.3f}")


if __name__ == "__main__":
    main()
