"""`roost campaign`: the in-process landing mission over many seeds, on any engine, into a directory
that survives being killed, optionally over a grid of scenario values.

Run k of a grid point uses seed ``point.seed + k`` (the same seeds at every point: a sweep compares
like with like). What one run computes is :func:`run_seed`, a pure function of (scenario, seed);
harness.engine maps it over the seeds locally or on a Dask cluster, and whatever ran it the record is
the same, bar its wall-clock fields (``TIMING_FIELDS``).

The campaign directory:

| file            | what                                                                         |
|-----------------|------------------------------------------------------------------------------|
| scenario.yaml   | the scenario file's tree as given (before any ``--set``)                      |
| options.json    | where it came from, runs per point, the ``--set`` axes                        |
| results.jsonl   | one record per (point, seed), appended and fsync'd as each run completes      |
| summary.json    | the statistics per grid point, written when every run is in                   |

``--resume DIR`` reads the records back (a torn last line is dropped), runs only the (point, seed)
pairs that have none and writes the summary from all of them. The statistics sort the records by
seed first, so they do not depend on completion order or on how many times the campaign was
interrupted.

Statistics per point: outcome counts; the landed fraction with its Wilson 95 % interval; over runs
that made contact with the aircraft (landed, or missed at contact) the RMS miss, the RMS of the
guidance's own predicted σ at touchdown and their ratio ``miss_ratio`` (≈ 1 when the guidance's
uncertainty explains its misses); touchdown time after t_w (median, 90th percentile, max); the
reasons of the misses; touchdown speeds.
"""

from __future__ import annotations

import json
import os
import sys
import time
from collections import Counter
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from harness import closedloop
from roost import jsonlog, scenario
from harness import engine, proportion, sweep
from roost.errors import InputError
from harness.progress import Progress

RESULTS, OPTIONS, SCENARIO, SUMMARY = "results.jsonl", "options.json", "scenario.yaml", "summary.json"
TIMING_FIELDS = ("wall_time", "realtime_factor")
DEFAULT_RUNS = 100


def run_seed(scn: scenario.Scenario, seed: int) -> dict:
    """One landing mission, its summary record (what the campaign keeps of a run)."""
    return closedloop.run(scn, seed).summary()


def _task(scenarios: tuple[scenario.Scenario, ...], item: tuple[int, int]) -> dict:
    point, seed = item
    return {"point": point, **run_seed(scenarios[point], seed)}


# --------------------------------------------------------------------------------------------------
# Statistics
# --------------------------------------------------------------------------------------------------


def statistics(records: list[dict], t_battery_low: float) -> dict:
    """The statistics of one grid point's records (any order; sorted by seed here)."""
    records = sorted(records, key=lambda r: r["seed"])
    n = len(records)
    outcomes = {"landed": 0, "missed": 0, "timeout": 0}
    for s in records:
        outcomes[s["outcome"]] += 1
    contact = [s for s in records if s["miss_distance"] is not None]
    miss = np.array([s["miss_distance"] for s in contact], float)
    pred = np.array([s["predicted_miss_sigma"] for s in contact if s["predicted_miss_sigma"] is not None], float)
    after = np.array([s["touchdown_time"] - t_battery_low for s in contact], float)
    speed = np.array([s["touchdown_relative_speed"] for s in contact], float)
    miss_rms = _rms(miss)
    pred_rms = _rms(pred)
    lo, hi = proportion.wilson(outcomes["landed"], n)
    extra = {} if not any("precision" in s for s in records) else {"precision": _precision_stats(records)}
    return {
        "runs": n,
        "landed_fraction": outcomes["landed"] / n if n else 0.0,
        "landed_interval": [lo, hi],
        "outcomes": outcomes,
        "miss_rms": miss_rms,
        "predicted_sigma_rms": pred_rms,
        "miss_ratio": miss_rms / pred_rms if miss_rms is not None and pred_rms else None,
        "touchdown_after_tw": {"median": _q(after, 0.5), "p90": _q(after, 0.9),
                               "max": float(np.max(after)) if after.size else None},
        "miss_reasons": dict(sorted(Counter(s["reason"] for s in records if s["outcome"] != "landed").items())),
        "touchdown_speed_max": float(np.max(speed)) if speed.size else None,
        "touchdown_speed_rms": _rms(speed),
        **extra,
    }


def _precision_stats(records: list[dict]) -> dict:
    """With a relative sensor: the final states, the tracks, and the misses after a false fix was flown on."""
    prec = [s for s in records if "precision" in s]
    return {
        "final_state": dict(sorted(Counter(s["precision"]["state"] for s in prec).items())),
        "searched": sum(1 for s in prec if s["precision"]["searched"]),
        "prior_rejected": sum(1 for s in prec if s["precision"]["prior_rejected"]),
        "false_fused": sum(s["precision"]["false_fused"] for s in prec),
        "runs_with_false_fused": sum(1 for s in prec if s["precision"]["false_fused"]),
        "off_pad_with_false_fused": sum(1 for s in prec if s["precision"]["false_fused"]
                                        and s["outcome"] == "missed" and s["reason"] == "off the pad"),
    }


def _rms(a: np.ndarray) -> float | None:
    return float(np.sqrt(np.mean(a ** 2))) if a.size else None


def _q(a: np.ndarray, q: float) -> float | None:
    return float(np.quantile(a, q)) if a.size else None


def campaign(scn: scenario.Scenario, runs: int, jobs: int | None = None, scheduler: str | None = None) -> dict:
    """The statistics of ``runs`` seeds of one scenario, in memory (no directory)."""
    start = time.perf_counter()
    task = partial(_task, (scn,))
    records = [r for _, r in engine.imap_unordered(task, [(0, scn.seed + k) for k in range(runs)],
                                                   scheduler=scheduler, workers=jobs)]
    stats = statistics(records, scn.mission.t_battery_low)
    stats["sim_seconds_per_wall_second"] = sum(r["sim_time"] for r in records) / (time.perf_counter() - start)
    return stats


# --------------------------------------------------------------------------------------------------
# The plan of a campaign and its directory
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Plan:
    source: str                       # the scenario file as named on the command line
    raw: Any                          # its YAML tree
    runs: int                         # seeds per grid point
    axes: tuple[sweep.Axis, ...]
    points: tuple[sweep.Point, ...]

    @classmethod
    def build(cls, source: str, raw: Any, runs: int, sets: list[str]) -> "Plan":
        axes = tuple(sweep.parse_set(s) for s in sets)
        return cls(source, raw, runs, axes, tuple(sweep.grid(raw, source, list(axes))))

    def items(self) -> list[tuple[int, int]]:
        """(point, seed) for every run, seed-major so that a partial campaign covers every point."""
        return [(i, p.scenario.seed + k) for k in range(self.runs) for i, p in enumerate(self.points)]

    def options(self) -> dict:
        return {"scenario": self.source, "name": self.points[0].scenario.name, "runs": self.runs,
                "set": [a.text for a in self.axes], "keys": [a.key for a in self.axes]}


def default_dir(plan: Plan) -> Path:
    stamp = time.strftime("%Y%m%d-%H%M%S")
    return Path("runs") / f"campaign-{plan.points[0].scenario.name}-{stamp}-{os.getpid()}"


def create(plan: Plan, out: Path) -> Path:
    if (out / OPTIONS).exists() or (out / RESULTS).exists():
        raise InputError(f"--out {out}: already holds a campaign (continue it with --resume {out})")
    out.mkdir(parents=True, exist_ok=True)
    _write_atomic(out / SCENARIO, yaml.safe_dump(plan.raw, sort_keys=False))
    _write_atomic(out / OPTIONS, json.dumps(plan.options(), indent=2) + "\n")
    return out


def load_plan(directory: Path) -> Plan:
    """The plan of an existing campaign directory."""
    try:
        options = json.loads((directory / OPTIONS).read_text())
        raw = yaml.safe_load((directory / SCENARIO).read_text())
    except FileNotFoundError as exc:
        raise InputError(f"{directory}: not a campaign directory (no {Path(exc.filename).name})") from None
    except (ValueError, yaml.YAMLError) as exc:
        raise InputError(f"{directory}: damaged campaign files ({str(exc).splitlines()[0]})") from None
    return Plan.build(options["scenario"], raw, int(options["runs"]), list(options["set"]))


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def completed(directory: Path, plan: Plan) -> dict[tuple[int, int], dict]:
    """The records already in the directory, by (point, seed); the first of any duplicate counts."""
    records, _ = jsonlog.read(directory / RESULTS)
    wanted = set(plan.items())
    out: dict[tuple[int, int], dict] = {}
    for rec in records:
        key = (rec.get("point"), rec.get("seed"))
        if key not in wanted:
            raise InputError(f"{directory / RESULTS}: record for point {key[0]} seed {key[1]} "
                             f"is not in this campaign's plan")
        out.setdefault(key, rec)
    return out


def execute(plan: Plan, directory: Path, *, scheduler: str | None = None, workers: int | None = None,
            progress: Progress | None = None, show_progress: bool = True) -> dict:
    """Run every (point, seed) of ``plan`` not yet in ``directory``, then write and return the summary."""
    done = completed(directory, plan)
    todo = [item for item in plan.items() if item not in done]
    total = len(plan.items())
    if progress is None and show_progress:
        progress = Progress(total, done=len(done), landed=sum(r["outcome"] == "landed" for r in done.values()),
                            label=plan.points[0].scenario.name)
    task = partial(_task, tuple(p.scenario for p in plan.points))
    start = time.perf_counter()
    sim = 0.0
    with jsonlog.Writer(directory / RESULTS) as log:
        for item, rec in engine.imap_unordered(task, todo, scheduler=scheduler, workers=workers):
            log.append(rec)
            done[item] = rec
            sim += rec["sim_time"]
            if progress is not None:
                progress.update(landed=rec["outcome"] == "landed")
    if progress is not None:
        progress.close()
    wall = time.perf_counter() - start
    summary = summarize(plan, list(done.values()))
    summary["timing"] = {"runs_this_session": len(todo), "wall_seconds": wall,
                         "runs_per_second": len(todo) / wall if wall > 0 and todo else None,
                         "sim_seconds_per_wall_second": sim / wall if wall > 0 and todo else None,
                         "engine": scheduler or f"local ({workers or engine.default_workers()} workers)"}
    _write_atomic(directory / SUMMARY, json.dumps(summary, indent=2) + "\n")
    return summary


def summarize(plan: Plan, records: list[dict]) -> dict:
    """The summary of a whole campaign: one row of statistics per grid point (no timing)."""
    by_point: dict[int, list[dict]] = {i: [] for i in range(len(plan.points))}
    for rec in records:
        by_point[rec["point"]].append(rec)
    rows = []
    for i, p in enumerate(plan.points):
        rows.append({"point": i, "set": p.values,
                     **statistics(by_point[i], p.scenario.mission.t_battery_low)})
    seed0 = plan.points[0].scenario.seed
    return {"scenario": plan.points[0].scenario.name, "source": plan.source, "runs_per_point": plan.runs,
            "seeds": [seed0, seed0 + plan.runs - 1], "keys": [a.key for a in plan.axes], "points": rows}


# --------------------------------------------------------------------------------------------------
# The command
# --------------------------------------------------------------------------------------------------


def _fmt(v, spec: str) -> str:
    return "n/a" if v is None else format(v, spec)


def table(summary: dict) -> str:
    """The summary as a terminal table, one row per grid point."""
    keys = summary["keys"]
    head = [*keys, "runs", "landed", "95 % interval", "miss rms", "pred σ rms", "ratio", "td med", "td max",
            "misses"]
    rows = []
    for p in summary["points"]:
        td = p["touchdown_after_tw"]
        lo, hi = p["landed_interval"]
        reasons = ", ".join(f"{k or 'n/a'} {n}" for k, n in p["miss_reasons"].items()) or "-"
        rows.append([*(str(p["set"][k]) for k in keys), str(p["runs"]), f"{p['landed_fraction']:.3f}",
                     f"[{lo:.3f}, {hi:.3f}]", _fmt(p["miss_rms"], ".3f"), _fmt(p["predicted_sigma_rms"], ".3f"),
                     _fmt(p["miss_ratio"], ".2f"), _fmt(td["median"], ".1f"), _fmt(td["max"], ".1f"), reasons])
    widths = [max(len(h), *(len(r[j]) for r in rows)) for j, h in enumerate(head)]
    line = lambda cells: "  ".join(c.rjust(w) if j < len(head) - 1 else c
                                   for j, (c, w) in enumerate(zip(cells, widths)))
    return "\n".join([line(head), line(["-" * w for w in widths]), *(line(r) for r in rows)])


def cmd_campaign(args) -> int:
    if args.scheduler:
        engine.connect(args.scheduler).close()      # an unreachable scheduler fails before any work
    if args.resume:
        if args.scenario or args.sets or args.out or args.runs is not None:
            raise InputError("--resume: takes the scenario, --runs and --set of the campaign itself; "
                             "give none of them")
        directory = Path(args.resume)
        plan = load_plan(directory)
    else:
        if not args.scenario:
            raise InputError("a scenario file is required (or --resume DIR)")
        plan = Plan.build(args.scenario, scenario.read_raw(args.scenario), args.runs or DEFAULT_RUNS,
                          args.sets or [])
        directory = create(plan, Path(args.out) if args.out else default_dir(plan))
    summary = execute(plan, directory, scheduler=args.scheduler, workers=args.jobs,
                      show_progress=not args.quiet)
    if args.json:
        print(json.dumps(summary))
        return 0
    seeds = summary["seeds"]
    print(f"{summary['scenario']}: {summary['runs_per_point']} runs per point (seeds {seeds[0]}..{seeds[1]}) "
          f"in {directory}")
    print(table(summary))
    t = summary["timing"]
    if t["runs_per_second"]:
        print(f"{t['runs_this_session']} runs this session at {t['runs_per_second']:.2f} runs/s "
              f"({t['sim_seconds_per_wall_second']:.0f} sim s per wall s) on {t['engine']}")
    sys.stdout.flush()
    return 0
