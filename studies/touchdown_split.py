"""Where the relative velocity at contact comes from: the filter, the drone's tracking, the pad's prediction.

At contact the judge measures v − v_pad (true drone, true pad). With v̂ the filter's velocity, v_p̂
the predicted pad's and v_ref = v_p̂ − s ẑ the descent's reference (s its sink at that tick):

    v − v_pad = (v − v̂)            the filter's estimation error (with its sign: x − x̂)
              + (v̂ − v_ref)        the tracking error the guidance sees
              + (v_ref − v_p̂)      the commanded sink, −s ẑ
              + (v_p̂ − v_pad)      the pad's prediction error

(the true tracking error v − v_ref is the first two; s is the reference's sink at the last control
tick before contact, which the final metre's rule lowers, guidance_service/landing.py). Each term is split into horizontal (its norm)
and vertical (signed, up > 0), over the runs that miss "too fast" and those that land.

    .venv/bin/python studies/touchdown_split.py scenarios/jsbsim_windy_scheduled.yaml \
        --set aircraft.jsbsim.turbulence=none --seeds 1-100
"""

from __future__ import annotations

import argparse
import sys

import numpy as np
import yaml

from harness import closedloop
from harness import sweep

TERMS = ("relative", "estimation", "tracking_seen", "sink", "pad_prediction", "tracking_true")
# the same split of the position at contact (the miss): filter, tracking (the predicted pad is the
# reference horizontally), the pad's prediction; and the filter's own position σ
MISS = ("miss", "miss_estimation", "miss_tracking", "miss_prediction", "sigma_r")


def split(res) -> dict:
    """The terms at the last control tick before contact, each a 3-vector."""
    tr = res.trace.arrays()
    k = len(tr["t"]) - 1
    x, xh, pad, pp = tr["x"][k], tr["xhat"][k], tr["pad"][k], tr["pad_pred"][k]
    lander = res.core.lander
    sink = 0.0 if lander._held else lander._sink   # the final metre's rule may have lowered it
    v_ref = pp[3:] - np.array([0.0, 0.0, sink])
    return {"relative": x[3:] - pad[3:], "estimation": x[3:] - xh[3:], "tracking_seen": xh[3:] - v_ref,
            "sink": v_ref - pp[3:], "pad_prediction": pp[3:] - pad[3:], "tracking_true": x[3:] - v_ref,
            "sigma_v": np.sqrt(np.diag(res.core.kf.P)[3:6]),
            "miss": x[:3] - pad[:3], "miss_estimation": x[:3] - xh[:3], "miss_tracking": xh[:3] - pp[:3],
            "miss_prediction": pp[:3] - pad[:3], "sigma_r": np.sqrt(np.diag(res.core.kf.P)[:3])}


def _rms(a) -> float:
    a = np.asarray(a, float)
    return float(np.sqrt(np.mean(a ** 2))) if a.size else float("nan")


def report(groups: dict[str, list[dict]]) -> str:
    lines = ["| runs | n | term | horizontal RMS | vertical mean | vertical RMS |", "|---|---|---|---|---|---|"]
    for name, rows in groups.items():
        if not rows:
            continue
        for term in TERMS + ("sigma_v",) + MISS:
            a = np.array([r[term] for r in rows])
            h = np.hypot(a[:, 0], a[:, 1])
            lines.append(f"| {name} | {len(rows)} | {term} | {_rms(h):.3f} | {a[:, 2].mean():+.3f} | {_rms(a[:, 2]):.3f} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario")
    ap.add_argument("--set", dest="sets", action="append", default=[])
    ap.add_argument("--seeds", default="1-20", help="first-last")
    args = ap.parse_args(argv)
    raw = yaml.safe_load(open(args.scenario))
    scn = sweep.grid(raw, args.scenario, [sweep.parse_set(s) for s in args.sets])[0].scenario
    lo, hi = (int(s) for s in args.seeds.split("-"))
    groups: dict[str, list[dict]] = {"too fast": [], "landed": [], "other miss": []}
    for seed in range(lo, hi + 1):
        res = closedloop.run(scn, seed, record=True)
        v = res.verdict
        if v.miss_distance is None:
            continue
        row = split(res)
        row["speed"] = v.relative_speed
        key = "landed" if v.outcome == "landed" else ("too fast" if v.reason == "too fast" else "other miss")
        groups[key].append(row)
        rel = row["relative"]
        print(f"seed {seed}: {v.outcome} {v.reason or ''} judge {v.relative_speed:.3f} trace |rel| "
              f"{np.linalg.norm(rel):.3f} h {np.hypot(*rel[:2]):.3f} z {rel[2]:+.3f} est {row['estimation'].round(2)} "
              f"trk {row['tracking_seen'].round(2)} pad {row['pad_prediction'].round(2)}", file=sys.stderr, flush=True)
    print(report(groups))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
