"""Speed of the in-process closed loop (harness.closedloop.run): sim seconds per wall second, and its
cost per control tick against an earlier revision of this repository measured in the same run.

Measured in the same run, on the same scenario, seeds and machine:
- this tree's closed loop and its drone world alone (sitl.world.DroneWorld.advance with a fixed
  hover command, no guidance, no aircraft: what the physics, sensors and judge cost by themselves);
- the same two for git revision ``--against REV`` (default 8668f32, the tree of 2026-12-12 whose
  closed loop was first recorded at 438 µs a tick): exported with git archive to a temporary
  directory and timed in a subprocess, interleaved with this tree's, the fastest of --repeat each
  (REV's own copy of the scenario file, by the same path). Its flights must end as this tree's do;
  the bench says whether they do to the last digit;
- the P5 tracking simulation (harness.tracking.simulate): truth + sampled filter + law, no mission logic.

The recorded figures (RECORDED_*: scenario 1 on the same kind of 2-core machine, its load not
recorded) are printed beside them; they are not like for like. On a loaded machine the absolute
figures swell; the ratios of the same run much less.

    .venv/bin/python bench/bench_closedloop.py [--scenario scenarios/scenario1.yaml] [--seeds 2] [--repeat 3]
                                               [--against REV | --against none]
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
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
RECORDED_TICK_US = 438.0          # closed loop, µs per control tick, at 8668f32
RECORDED_WORLD_X = 64.0           # drone world alone, × real time, at 8668f32
BASELINE = "8668f32"


# The two timings below take the code they time as arguments: the exported revision's subprocess
# loads this file and times its own tree's closed loop and world with them.

def closed_loop(run, scn, seeds) -> tuple[float, float, list]:
    """(sim s, wall s, [outcome, t, miss] per seed) of ``run(scn, seed)`` (harness.closedloop.run)."""
    sim = wall = 0.0
    outcomes = []
    for s in seeds:
        start = time.perf_counter()
        res = run(scn, s)
        wall += time.perf_counter() - start
        sim += res.verdict.t
        v = res.verdict
        outcomes.append([v.outcome, float(v.t), v.miss_distance])
    return sim, wall, outcomes


def world_only(world_class, scn, seeds, duration: float) -> tuple[float, float]:
    """(sim s, wall s) of the drone world alone (sitl.world.DroneWorld) hovering for ``duration`` per seed."""
    sim = wall = 0.0
    for s in seeds:
        world = world_class(scn, s)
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
import importlib.util, json, os, sys
sys.meta_path[:] = [f for f in sys.meta_path if not getattr(f, "__module__", "").startswith("__editable__")]
tree = os.path.realpath(os.getcwd())
if os.path.exists(os.path.join(tree, "harness", "closedloop.py")):
    from harness import closedloop
else:
    from roost import closedloop
from roost import scenario
from sitl.world import DroneWorld
spec = importlib.util.spec_from_file_location("bench_closedloop", sys.argv[3])
bench = importlib.util.module_from_spec(spec)
spec.loader.exec_module(bench)
scn, seeds = scenario.load(sys.argv[1]), json.loads(sys.argv[2])
sim, wall, outcomes = bench.closed_loop(closedloop.run, scn, seeds)
w_sim, w_wall = bench.world_only(DroneWorld, scn, seeds, sim / len(seeds))
ours = ("roost", "harness", "sitl", "guidance_service", "gcs")
strays = sorted(m.__name__ for m in list(sys.modules.values()) if m.__name__.split(".")[0] in ours
                and getattr(m, "__file__", None) and not os.path.realpath(m.__file__).startswith(tree + os.sep))
if strays:
    sys.exit(f"modules not from the exported revision: {strays[:5]}")
print(json.dumps({"sim": sim, "wall": wall, "outcomes": outcomes, "w_sim": w_sim, "w_wall": w_wall}))
"""


def export(rev: str) -> Path:
    """Revision ``rev`` of this repository as files in a temporary directory (git archive)."""
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev], capture_output=True, check=False)
    if archive.returncode != 0:
        raise SystemExit(f"--against {rev}: {archive.stderr.decode().strip() or 'git archive failed'}")
    out = Path(tempfile.mkdtemp(prefix="roost-bench-"))
    subprocess.run(["tar", "-x", "-C", str(out)], input=archive.stdout, check=True)
    return out


def at_revision(tree: Path, scenario_rel: str, seeds) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree))
    r = subprocess.run([sys.executable, "-c", _MEASURE, scenario_rel, json.dumps(seeds), __file__], cwd=tree, env=env,
                       capture_output=True, text=True, check=False)
    if r.returncode != 0:
        raise SystemExit(f"--against: the exported revision's closed loop failed: {r.stderr.strip().splitlines()[-1:]}")
    return json.loads(r.stdout.strip().splitlines()[-1])


def tracking_only(scn, seeds, duration: float) -> tuple[float, float]:
    from harness import tracking
    wall = 0.0
    for s in seeds:
        start = time.perf_counter()
        tracking.simulate(scn, duration=duration, seed=s)
        wall += time.perf_counter() - start
    return duration * len(seeds), wall


def _compare(there: list, here: list) -> str:
    """How the flights of two revisions ended, seed by seed: the same outcomes, and how far apart."""
    if [o[0] for o in there] != [o[0] for o in here]:
        return f"OTHER OUTCOMES there: {[o[0] for o in there]}"
    if there == here:
        return "the same flights to the last digit"
    gap = max(max(abs(a[1] - b[1]), abs((a[2] or 0.0) - (b[2] or 0.0))) for a, b in zip(there, here))
    return f"the same outcomes; touchdown times and misses within {gap:.1e}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default=str(ROOT / "scenarios" / "scenario1.yaml"))
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=3,
                    help="interleaved repetitions; the fastest counts (the first loads the compiled kernels)")
    ap.add_argument("--against", metavar="REV", default=BASELINE,
                    help=f"time git revision REV's closed loop too, interleaved (default {BASELINE}; 'none' for none)")
    args = ap.parse_args()
    from roost import scenario
    scn = scenario.load(args.scenario)
    seeds = [scn.seed + k for k in range(args.seeds)]
    tree = None if args.against == "none" else export(args.against)
    try:
        measure(args, scn, seeds, tree)
    finally:
        if tree is not None:
            shutil.rmtree(tree, ignore_errors=True)


def measure(args, scn, seeds, tree: Path | None) -> None:
    from harness import closedloop
    from sitl.world import DroneWorld
    scenario_rel = os.path.relpath(Path(args.scenario).resolve(), ROOT)
    rate = scn.sim.control_rate_hz

    def per_tick(wall: float, sim: float) -> float:
        return 1e6 * wall / (sim * rate)

    print(f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    # The revisions interleaved, the fastest of --repeat each: on a shared machine the minimum is the
    # measurement least disturbed by the others.
    wall = w_wall = a_wall = aw_wall = float("inf")
    there = None
    for _ in range(args.repeat):
        if tree is not None:
            got = at_revision(tree, scenario_rel, seeds)
            if got["wall"] < a_wall:
                there, a_wall = got, got["wall"]
            aw_wall = min(aw_wall, got["w_wall"])
        sim, w, outcomes = closed_loop(closedloop.run, scn, seeds)
        wall = min(wall, w)
        w_sim, w = world_only(DroneWorld, scn, seeds, sim / len(seeds))
        w_wall = min(w_wall, w)
    mean_sim = sim / len(seeds)
    t_sim, t_wall = tracking_only(scn, seeds, mean_sim)
    loop, world, track = sim / wall, w_sim / w_wall, t_sim / t_wall
    tick_us, world_us = per_tick(wall, sim), per_tick(w_wall, w_sim)
    print(f"scenario {scn.name}, seeds {seeds[0]}..{seeds[-1]}, outcomes {[o[0] for o in outcomes]}, "
          f"{sim:.1f} sim s in {wall:.2f} wall s")
    print(f"closed loop (harness.closedloop.run):      {loop:8.1f}x real time, {tick_us:.1f} µs per control tick")
    print(f"baseline, drone world alone:             {world:8.1f}x real time, {world_us:.1f} µs per control tick "
          f"-> closed loop / world = {loop / world:.3f}")
    print(f"baseline, P5 tracking (harness.tracking):  {track:8.1f}x real time  -> closed loop / tracking = {loop / track:.3f}")
    if there is not None:
        a_us, aw_us = per_tick(a_wall, there["sim"]), per_tick(aw_wall, there["w_sim"])
        ends = _compare(there["outcomes"], outcomes)
        print(f"against {args.against}, same run, interleaved ({ends}):")
        print(f"  closed loop per control tick: {a_us:.1f} µs there, {tick_us:.1f} µs here -> {a_us / tick_us:.2f}x faster")
        print(f"  drone world alone per tick:   {aw_us:.1f} µs there, {world_us:.1f} µs here -> {aw_us / world_us:.2f}x faster")
    print(f"recorded at {BASELINE} (machine load not recorded): closed loop {RECORDED_TICK_US:.0f} µs per tick, world "
          f"alone {RECORDED_WORLD_X:.0f}x real time (now {tick_us:.0f} µs: {RECORDED_TICK_US / tick_us:.2f}x, "
          f"{world:.0f}x; not like for like)")


if __name__ == "__main__":
    main()
