"""Scenario 3 through faulty links: how many seeds land, and what the faults cost, against the same
seeds without faults measured in this run.

In-process (harness.faultloop: the processes' datagram protocol through the relay's seeded FaultQueue on
a virtual wall clock) for the seed sweep; ``--real N`` also flies N seeds as `roost up --link-faults`
through the real UDP relays (slow: every tick pays the relay's delay in wall time).

    .venv/bin/python studies/link_faults.py [--seeds 20] [--faults FAULTS] [--real 0]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from harness import closedloop, faultloop
from roost import scenario
from harness.relay import FaultSpec

ROOT = Path(__file__).resolve().parent.parent
DEFAULT = "loss=0.2,dup=0.05,reorder=0.1,delay=0.01,jitter=0.005"


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenario", default=str(ROOT / "scenarios" / "scenario3.yaml"))
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--first-seed", type=int, default=3)
    ap.add_argument("--faults", default=DEFAULT)
    ap.add_argument("--real", type=int, default=0, help="also fly this many seeds through real relays")
    ap.add_argument("--real-only", action="store_true", help="skip the in-process sweep (a soak through the relays)")
    args = ap.parse_args()
    scn = scenario.load(args.scenario)
    spec = FaultSpec.parse(args.faults)
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    base_miss, miss, waited, landed, base_landed = [], [], [], 0, 0
    t_base = t_faulty = 0.0
    for seed in ([] if args.real_only else seeds):
        t0 = time.perf_counter()
        ref = closedloop.run(scn, seed)
        t1 = time.perf_counter()
        r = faultloop.run(scn, spec, seed)
        t2 = time.perf_counter()
        t_base += t1 - t0
        t_faulty += t2 - t1
        base_landed += ref.verdict.outcome == "landed"
        landed += r.verdict.outcome == "landed"
        if ref.verdict.miss_distance is not None:
            base_miss.append(ref.verdict.miss_distance)
        if r.verdict.miss_distance is not None:
            miss.append(r.verdict.miss_distance)
        waited.append(r.wall_waited / r.ticks)
        print(f"  seed {seed}: {r.verdict.outcome:<7} miss {r.verdict.miss_distance or float('nan'):.3f} m "
              f"(no faults: {ref.verdict.outcome}, {ref.verdict.miss_distance or float('nan'):.3f} m), "
              f"history {len(r.core.samples)}/{scn.history.samples} samples, "
              f"{r.ticks_without_setpoint} ticks without setpoint", flush=True)
    rms = lambda v: float(np.sqrt(np.mean(np.square(v)))) if v else float("nan")
    if args.real_only:
        seeds_real = list(seeds)[: args.real]
        print(f"{scn.name}, faults {spec.as_text()} through the real relays, {len(seeds_real)} seeds:")
        return _real(args, seeds_real)
    print(f"{scn.name}, faults {spec.as_text()} on every link, in-process protocol model:")
    print(f"  landed {landed}/{len(seeds)} (without faults {base_landed}/{len(seeds)})")
    print(f"  miss rms {rms(miss):.3f} m vs {rms(base_miss):.3f} m without faults: ratio {rms(miss) / rms(base_miss):.3f}")
    print(f"  wall time the lockstep waits per tick: {1e3 * np.mean(waited):.2f} ms (virtual); "
          f"in-process cost ratio faulty/clean {t_faulty / t_base:.2f}")
    if args.real:
        _real(args, list(seeds)[: args.real])
    return 0 if landed >= 0.95 * len(seeds) else 1


def _real(args, seeds) -> int:
    real_landed = 0
    for seed in seeds:
        with tempfile.TemporaryDirectory() as d:
            summary = Path(d) / "s.json"
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-m", "harness.cli", "up", args.scenario, "--seed", str(seed),
                            "--link-faults", args.faults, "--summary", str(summary), "--run-dir", d,
                            "--free-ports"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            s = json.loads(summary.read_text()) if summary.exists() else {}
            real_landed += s.get("outcome") == "landed"
            print(f"  real relays, seed {seed}: {s.get('outcome')} miss {s.get('miss_distance')} m, "
                  f"{time.perf_counter() - t0:.0f} s wall", flush=True)
    print(f"  real relays: landed {real_landed}/{len(seeds)}")
    return 0 if real_landed >= 0.95 * len(seeds) else 1


if __name__ == "__main__":
    sys.exit(main())
