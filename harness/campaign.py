"""`roost campaign`: the in-process landing mission over many seeds, and its statistics (README, "Campaigns").

Run k uses seed ``scenario.seed + k``. The miss statistics are over runs that made contact with the
aircraft (landed, or missed at contact); ``miss_ratio`` = RMS miss ÷ RMS predicted σ checks that the
guidance's own uncertainty (G P_q Gᵀ at touchdown) explains the misses it makes.
"""

from __future__ import annotations

import math
import os
import time
from collections import Counter
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from harness import closedloop
from roost.scenario import Scenario


def _one(args: tuple[Scenario, int]) -> dict:
    scn, seed = args
    return closedloop.run(scn, seed).summary()


def run_many(scn: Scenario, runs: int, jobs: int | None = None) -> list[dict]:
    seeds = [(scn, scn.seed + k) for k in range(runs)]
    jobs = max(1, min(jobs or os.cpu_count() or 1, runs))
    if jobs == 1:
        return [_one(a) for a in seeds]
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        return list(pool.map(_one, seeds, chunksize=max(1, runs // (4 * jobs))))


def statistics(summaries: list[dict], t_battery_low: float, wall_time: float) -> dict:
    n = len(summaries)
    outcomes = {"landed": 0, "missed": 0, "timeout": 0}
    for s in summaries:
        outcomes[s["outcome"]] += 1
    contact = [s for s in summaries if s["miss_distance"] is not None]
    miss = np.array([s["miss_distance"] for s in contact], float)
    pred = np.array([s["predicted_miss_sigma"] for s in contact if s["predicted_miss_sigma"] is not None], float)
    after = np.array([s["touchdown_time"] - t_battery_low for s in contact], float)
    miss_rms = float(np.sqrt(np.mean(miss ** 2))) if miss.size else None
    pred_rms = float(np.sqrt(np.mean(pred ** 2))) if pred.size else None
    sim = sum(s["sim_time"] for s in summaries)
    return {
        "runs": n,
        "landed_fraction": outcomes["landed"] / n if n else 0.0,
        "outcomes": outcomes,
        "miss_rms": miss_rms,
        "predicted_sigma_rms": pred_rms,
        "miss_ratio": miss_rms / pred_rms if miss_rms is not None and pred_rms else None,
        "touchdown_after_tw": {"median": float(np.median(after)) if after.size else None,
                               "max": float(np.max(after)) if after.size else None},
        "miss_reasons": dict(Counter(s["reason"] for s in summaries if s["outcome"] == "missed")),
        "touchdown_speed_max": max((s["touchdown_relative_speed"] for s in contact), default=None),
        "touchdown_speed_rms": (float(np.sqrt(np.mean([s["touchdown_relative_speed"] ** 2 for s in contact])))
                                if contact else None),
        "sim_seconds_per_wall_second": sim / wall_time if wall_time > 0 else math.inf,
    }


def campaign(scn: Scenario, runs: int, jobs: int | None = None) -> dict:
    start = time.perf_counter()
    summaries = run_many(scn, runs, jobs)
    return statistics(summaries, scn.mission.t_battery_low, time.perf_counter() - start)
