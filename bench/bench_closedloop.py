"""Speed of the in-process closed loop (harness.closedloop.run): sim seconds per wall second.

Baselines measured in the same run, on the same scenario and machine:
- the drone world alone (sitl.world.DroneWorld.advance with a fixed hover command, no guidance, no
  aircraft): what the physics, sensors and judge cost by themselves;
- the P5 tracking simulation (harness.tracking.simulate): truth + sampled filter + law, no mission logic.
The closed loop's factor is printed against real time (1×) and as a ratio to each baseline, and its
cost per control tick beside the recorded cost before the judge and the point mass got their fast
paths (RECORDED_*: scenario 1 on the same 2-core machine, its load not recorded). On a loaded machine
the absolute figures swell; the ratios to the baselines of the same run do not.

The recorded figures are not a like-for-like comparison: the code they were measured on ran 186x
real time (107 µs a tick) on this machine idle (2026-12-15), against the recorded 44x. ``--against REV``
gives the like-for-like one: it exports git revision REV of this repository to a temporary directory
and times its closed loop on the same scenario and seeds in a subprocess, interleaved with this
tree's, the fastest of --repeat each (REV's own copy of the scenario file, by the same path).

    .venv/bin/python bench/bench_closedloop.py [--scenario scenarios/scenario1.yaml] [--seeds 2] [--repeat 3]
                                               [--against REV]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from harness import closedloop, tracking
from roost import scenario
from roost import circle
from sitl.aircraft_path import CirclePath, LevelPath
from sitl.judge import Judge
from sitl.world import DroneWorld

ROOT = Path(__file__).resolve().parent.parent
RECORDED_TICK_US = 438.0          # closed loop, µs per control tick, before the fast paths
RECORDED_WORLD_X = 64.0           # drone world alone, × real time, before the fast paths


@contextmanager
def before_fast_paths():
    """The judge and the circle as they were: the pad through roost.circle's generic scalar path, and
    both ends of every physics step evaluated (the point mass's and the filter's smaller savings
    stay, so the ratio printed is a lower bound)."""
    saved = CirclePath.state_at, CirclePath.pad_at, Judge.check
    plain_check = Judge.check

    def check(self, *args):
        self._last[0] = None
        return plain_check(self, *args)

    CirclePath.state_at = lambda self, t: circle.state_at(self.q, t)
    CirclePath.pad_at = LevelPath.pad_at
    Judge.check = check
    try:
        yield
    finally:
        CirclePath.state_at, CirclePath.pad_at, Judge.check = saved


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


# Run inside an exported revision (cwd = its root, PYTHONPATH = its root). This environment's own
# checkout is installed editable, and its import hook would answer for any package the revision does
# not have (an old revision has no harness/): remove the hook, and check where every module came from.
_MEASURE = """
import json, os, sys, time
sys.meta_path[:] = [f for f in sys.meta_path if not getattr(f, "__module__", "").startswith("__editable__")]
tree = os.path.realpath(os.getcwd())
if os.path.exists(os.path.join(tree, "harness", "closedloop.py")):
    from harness import closedloop
else:
    from roost import closedloop
from roost import scenario
scn = scenario.load(sys.argv[1])
sim = wall = 0.0
outcomes = []
for s in json.loads(sys.argv[2]):
    start = time.perf_counter()
    res = closedloop.run(scn, s)
    wall += time.perf_counter() - start
    sim += res.verdict.t
    outcomes.append(res.verdict.outcome)
ours = ("roost", "harness", "sitl", "guidance_service", "gcs")
strays = sorted(m.__name__ for m in list(sys.modules.values()) if m.__name__.split(".")[0] in ours
                and getattr(m, "__file__", None) and not os.path.realpath(m.__file__).startswith(tree + os.sep))
if strays:
    sys.exit(f"modules not from the exported revision: {strays[:5]}")
print(json.dumps({"sim": sim, "wall": wall, "outcomes": outcomes}))
"""


def export(rev: str) -> Path:
    """Revision ``rev`` of this repository as files in a temporary directory (git archive)."""
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev], capture_output=True, check=False)
    if archive.returncode != 0:
        raise SystemExit(f"--against {rev}: {archive.stderr.decode().strip() or 'git archive failed'}")
    out = Path(tempfile.mkdtemp(prefix="roost-bench-"))
    subprocess.run(["tar", "-x", "-C", str(out)], input=archive.stdout, check=True)
    return out


def closed_loop_at(tree: Path, scenario_rel: str, seeds) -> tuple[float, float, list[str]]:
    env = dict(os.environ, PYTHONPATH=str(tree))
    r = subprocess.run([sys.executable, "-c", _MEASURE, scenario_rel, json.dumps(seeds)], cwd=tree, env=env,
                       capture_output=True, text=True, check=False)
    if r.returncode != 0:
        raise SystemExit(f"--against: the exported revision's closed loop failed: {r.stderr.strip().splitlines()[-1:]}")
    got = json.loads(r.stdout.strip().splitlines()[-1])
    return got["sim"], got["wall"], got["outcomes"]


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
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=3, help="interleaved repetitions; the fastest counts")
    ap.add_argument("--against", metavar="REV", help="also time the closed loop of git revision REV, interleaved")
    args = ap.parse_args()
    scn = scenario.load(args.scenario)
    seeds = [scn.seed + k for k in range(args.seeds)]
    tree = export(args.against) if args.against else None
    try:
        measure(args, scn, seeds, tree)
    finally:
        if tree is not None:
            shutil.rmtree(tree, ignore_errors=True)


def measure(args, scn, seeds, tree: Path | None) -> None:
    scenario_rel = os.path.relpath(Path(args.scenario).resolve(), ROOT)
    a_wall, a_sim, a_outcomes = float("inf"), None, None

    print(f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    # Before and after interleaved, the fastest of --repeat each: on a shared machine the minimum is
    # the measurement least disturbed by the others.
    b_wall = bw_wall = wall = w_wall = float("inf")
    for _ in range(args.repeat):
        if tree is not None:
            a_sim, w, a_outcomes = closed_loop_at(tree, scenario_rel, seeds)
            a_wall = min(a_wall, w)
        with before_fast_paths():
            b_sim, w, b_outcomes = closed_loop(scn, seeds)
            b_wall = min(b_wall, w)
            bw_sim, w = world_only(scn, seeds, b_sim / len(seeds))
            bw_wall = min(bw_wall, w)
        sim, w, outcomes = closed_loop(scn, seeds)
        wall = min(wall, w)
        assert outcomes == b_outcomes and sim == b_sim, "the fast paths changed a flight"
        w_sim, w = world_only(scn, seeds, sim / len(seeds))
        w_wall = min(w_wall, w)
    mean_sim = sim / len(seeds)
    t_sim, t_wall = tracking_only(scn, seeds, mean_sim)
    loop, world, track = sim / wall, w_sim / w_wall, t_sim / t_wall
    tick_us = 1e6 * wall / (sim * scn.sim.control_rate_hz)
    world_us = 1e6 * w_wall / (w_sim * scn.sim.control_rate_hz)
    print(f"scenario {scn.name}, seeds {seeds[0]}..{seeds[-1]}, outcomes {outcomes}, "
          f"{sim:.1f} sim s in {wall:.2f} wall s")
    print(f"closed loop (harness.closedloop.run):      {loop:8.1f}x real time")
    print(f"baseline, drone world alone:             {world:8.1f}x real time  -> closed loop / world    = {loop / world:.3f}")
    b_tick_us = 1e6 * b_wall / (b_sim * scn.sim.control_rate_hz)
    bw_us = 1e6 * bw_wall / (bw_sim * scn.sim.control_rate_hz)
    print(f"per control tick, this run: closed loop {tick_us:.0f} µs, before the fast paths {b_tick_us:.0f} µs "
          f"-> {b_tick_us / tick_us:.2f}x faster; drone world alone {world_us:.0f} µs, before {bw_us:.0f} µs "
          f"-> {bw_us / world_us:.2f}x faster")
    print(f"recorded before the fast paths (machine load not recorded): closed loop {RECORDED_TICK_US:.0f} µs per "
          f"tick, world alone {RECORDED_WORLD_X:.0f}x real time (now {tick_us:.0f} µs, {world:.0f}x: "
          f"{RECORDED_TICK_US / tick_us:.2f}x; not like for like, see --against)")
    if tree is not None:
        a_tick_us = 1e6 * a_wall / (a_sim * scn.sim.control_rate_hz)
        print(f"against {args.against}, same run, interleaved: closed loop {a_tick_us:.0f} µs per tick there "
              f"({a_sim / a_wall:.1f}x real time, outcomes {a_outcomes}), {tick_us:.0f} µs here "
              f"-> {a_tick_us / tick_us:.2f}x faster")
    print(f"baseline, P5 tracking (harness.tracking):  {track:8.1f}x real time  -> closed loop / tracking = {loop / track:.3f}")


if __name__ == "__main__":
    main()
