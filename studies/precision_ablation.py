"""What a real pad sensor must reach: the camera's settings, one at a time, in moderate turbulence.

Around the scenario's own camera (max range 30 m, fov 60°, detection probability 0.9, latency 50 ms,
noise ×1, no outliers) each setting is varied alone: max range 15/30/60 m, fov 30°/60°, detection
probability 0.5/0.9, latency 0/50/150 ms, noise ×1/×3, outliers 0 and 1 per second. Every point is
a campaign of the same seeds in-process (harness.ablation: the scenario's own point is flown once
and shared by every factor's row), and the table gives the landed fraction with its Wilson 95 %
interval, the miss RMS against the guidance's predicted σ, the misses' reasons, the touchdown speed,
and the runs that searched and the false fixes fused (runs off the pad with one). The caption names
the seeds and the revision measured (``git rev-parse HEAD`` of this checkout, "+ local changes" when
its tracked files differ from it).

    .venv/bin/python studies/precision_ablation.py --runs 30 --jobs 1 --out runs/ablation
    .venv/bin/python studies/precision_ablation.py --out runs/ablation --table   # the table so far
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from harness import ablation
from roost import scenario
from roost.errors import InputError

SENSOR = "drone.target_sensor."
FACTORS = [
    ablation.Factor(SENSOR + "max_range", (15, 30, 60), "m"),
    ablation.Factor(SENSOR + "fov", (30, 60), "°"),
    ablation.Factor(SENSOR + "detection_probability", (0.5, 0.9)),
    ablation.Factor(SENSOR + "latency", (0, 0.05, 0.15), "s"),
    ablation.Factor(SENSOR + "noise_scale", (1, 3), "×"),
    ablation.Factor(SENSOR + "outlier_rate", (0, 1), "/s"),
]


def revision() -> str:
    """This checkout's commit, and whether its tracked files differ from it."""
    git = ["git", "-C", str(ROOT)]
    head = subprocess.run(git + ["rev-parse", "HEAD"], capture_output=True, text=True, check=True).stdout.strip()
    dirty = subprocess.run(git + ["status", "--porcelain", "--untracked-files=no"],
                           capture_output=True, text=True, check=True).stdout.strip()
    return head + (" + local changes" if dirty else "")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="?", default="scenarios/jsbsim_turbulent_camera.yaml")
    ap.add_argument("--runs", type=int, default=30, help="seeds per point (default 30)")
    ap.add_argument("--jobs", type=int, default=1, help="local worker processes (default 1)")
    ap.add_argument("--scheduler", help="a Dask scheduler, tcp://HOST:8786, instead of local workers")
    ap.add_argument("--out", default="runs/ablation", help="the ablation's directory (resumed when it exists)")
    ap.add_argument("--table", action="store_true", help="only print the table of the runs done so far")
    ap.add_argument("--quiet", action="store_true", help="no progress line")
    args = ap.parse_args(argv)
    try:
        if args.runs < 1:
            raise InputError(f"--runs: must be >= 1, got {args.runs}")
        out = Path(args.out)
        if args.table:                   # the directory's own design, whatever the other options say
            doc = ablation.recorded(out)
            cases = ablation.design(doc["scenario"], scenario.read_raw(doc["scenario"]), doc["runs"], FACTORS)
            rev = doc["revision"]
            summaries = ablation.partial_summaries(cases, out)
        else:
            cases = ablation.design(args.scenario, scenario.read_raw(args.scenario), args.runs, FACTORS)
            rev = revision()
            ablation.prepare(cases, out, rev)
            summaries = ablation.execute(cases, out, workers=args.jobs, scheduler=args.scheduler,
                                         show_progress=not args.quiet)
    except InputError as exc:
        print(f"precision_ablation: {exc}", file=sys.stderr)
        return 2
    print(ablation.table(cases, summaries, FACTORS, rev))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
