"""Campaign throughput: seeds per second with 1 and 2 local workers and through a 2-worker Dask
cluster on loopback (real `dask scheduler` / `dask worker` processes), in one run, on the same seeds.

Prints each configuration's seeds/s, the parallel efficiency rate(2) / (2 × rate(1)) of the local
pool and of the cluster, and checks that all three gave the same per-seed records. The three are
timed interleaved, --repeat times each, and the fastest of each counts: on a shared machine the
minimum is the measurement least disturbed by the others. The cluster is timed on one connected
client, so its start-up and the connection (printed apart) are not counted: what is measured is how
the work spreads. The efficiency is only meaningful on an otherwise idle machine with at least 2 free
cores: the load average is printed beside it.

    .venv/bin/python bench/bench_campaign.py [--scenario tests/scenarios/sitl_short.yaml] [--seeds 16] [--repeat 3]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from functools import partial
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from harness import campaign
from roost import scenario
from harness import engine
from tests.dask_support import LoopbackCluster


def timed(task, items, **where) -> tuple[float, dict]:
    start = time.perf_counter()
    out = {item: rec for item, rec in engine.imap_unordered(task, items, **where)}
    return time.perf_counter() - start, out


def strip(records: dict) -> dict:
    return {k: {f: v for f, v in r.items() if f not in campaign.TIMING_FIELDS} for k, r in records.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default=str(ROOT / "tests" / "scenarios" / "sitl_short.yaml"))
    ap.add_argument("--seeds", type=int, default=16)
    ap.add_argument("--repeat", type=int, default=3, help="interleaved repetitions; the fastest of each counts")
    args = ap.parse_args()
    scn = scenario.load(args.scenario)
    task = partial(campaign._task, (scn,))
    items = [(0, scn.seed + k) for k in range(args.seeds)]
    print(f"{scn.name}: {args.seeds} seeds per configuration, fastest of {args.repeat}; load average before: "
          f"{' '.join(f'{x:.2f}' for x in os.getloadavg())}, {engine.default_workers()} CPUs")

    walls: dict[str, float] = {}
    records: dict[str, dict] = {}
    with tempfile.TemporaryDirectory() as tmp, LoopbackCluster(2, Path(tmp)) as cluster:
        start = time.perf_counter()
        client = engine.connect(cluster.address)
        connect_s = time.perf_counter() - start
        try:
            for _ in range(args.repeat):
                for name, where in (("1", {"workers": 1}), ("2", {"workers": 2}), ("dask", {"scheduler": client})):
                    w, r = timed(task, items, **where)
                    walls[name] = min(walls.get(name, float("inf")), w)
                    records[name] = r
        finally:
            client.close()
    same = strip(records["1"]) == strip(records["2"]) == strip(records["dask"])
    n, w1, w2, wd = args.seeds, walls["1"], walls["2"], walls["dask"]
    print(f"local, 1 worker:          {n / w1:7.3f} seeds/s  ({w1:.2f} s)")
    print(f"local, 2 workers:         {n / w2:7.3f} seeds/s  ({w2:.2f} s)  parallel efficiency {w1 / (2 * w2):.3f}")
    print(f"Dask, 2 workers loopback: {n / wd:7.3f} seeds/s  ({wd:.2f} s)  parallel efficiency {w1 / (2 * wd):.3f}"
          f"  (connecting took {connect_s:.2f} s, not counted)")
    print(f"per-seed records identical across the three: {same}")
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
