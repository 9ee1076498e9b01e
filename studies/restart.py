"""SIGKILL/restart trials: `roost up` runs in which the guidance service is killed with SIGKILL at a
seeded random sim time after comms loss (detected), restarted by the launcher from its journal; each
trial must land with the history intact and the estimate of the uninterrupted in-process run.
The landing delay is reported against the same seed's uninterrupted run measured in this run.

    .venv/bin/python studies/restart.py [--trials 20] [--scenario tests/scenarios/sitl_short.yaml] [--speedup N|max]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from harness import closedloop
from roost import scenario, wire
from sitl import history
from tests.reliability_support import journal_samples, kill_guidance_at
from tests.sitl_support import RoostUp


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenario", default=str(ROOT / "tests" / "scenarios" / "sitl_short.yaml"))
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--speedup", default="max",
                    help="pace the runs (e.g. 5) so that on a busy machine the kill lands near its sim time")
    args = ap.parse_args()
    scn = scenario.load(args.scenario)
    ref = closedloop.run(scn)
    expected = [wire.time_ms(t) for t in history.sample_times(scn)]
    g = np.random.default_rng(args.seed)
    lo, hi = scn.history.t_comms_loss + 3.5, ref.verdict.t - 1.0
    ok = landed = intact = same = 0
    delays = []
    for k in range(args.trials):
        t_kill = float(g.uniform(lo, hi))
        with tempfile.TemporaryDirectory() as d:
            t0 = time.perf_counter()
            with RoostUp(Path(d), args.scenario, "--speedup", args.speedup) as up:
                killed = kill_guidance_at(up.run, up.run_dir, t_kill, lambda: up.proc.poll() is None)
                try:
                    up.wait(timeout=300)
                except subprocess.TimeoutExpired:
                    pass
                s = up.summary if up.summary_path.exists() else {}
                times = journal_samples(up.run_dir)
        q = (s.get("estimate") or {}).get("q") or {}
        est = np.array([q.get(n, np.nan) for n in ("x0", "y0", "z0", "psi0", "v", "rho")])
        is_landed = s.get("outcome") == "landed"
        is_intact = sorted(times) == expected
        is_same = bool(np.all(np.abs(est - ref.core.fit.q) <= 1e-9))
        restarted = len(s.get("guidance_restarts") or []) == 1
        landed += is_landed
        intact += is_intact
        same += is_same
        ok += is_landed and is_intact and is_same and restarted and killed is not None
        if is_landed:
            delays.append(s["touchdown_time"] - ref.verdict.t)
        print(f"  trial {k}: kill at t={killed if killed is None else round(killed, 2)} s (asked {t_kill:.2f}), "
              f"restarted {restarted}, {s.get('outcome')}, miss {s.get('miss_distance')}, history intact {is_intact}, "
              f"estimate equal {is_same}, {time.perf_counter() - t0:.1f} s wall", flush=True)
    print(f"{scn.name}: {ok}/{args.trials} SIGKILL/restart trials after comms loss landed with history intact and "
          f"the uninterrupted estimate (landed {landed}, intact {intact}, estimate equal {same})")
    if delays:
        print(f"  touchdown later than the uninterrupted run (t={ref.verdict.t:.2f} s) by median "
              f"{np.median(delays):.2f} s, max {np.max(delays):.2f} s")
    return 0 if ok == args.trials else 1


if __name__ == "__main__":
    sys.exit(main())
