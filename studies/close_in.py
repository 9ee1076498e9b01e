"""The final 1.5 m of a tracked landing: where the pad is in the camera's view, what the relative filter
knows of the relative velocity, and what the contact is made of.

For each seed the in-process loop is flown (``harness.closedloop.run(record=True)``) and, on the last
descent through 1.5 m, at the first tick at or below each height, printed: the true horizontal offset
of the pad from the drone against the relative filter's |ŝ_h|, the radius R(h) = h tan(fov/2) the
camera sees about its axis there, the true horizontal relative velocity against |ĉ_h|, the filter's
σ of both (√(P_xx + P_yy)), and the precision state; then the contact's relative velocity split into
its horizontal and vertical parts, and when and at what height the last fix was fused.

    .venv/bin/python studies/close_in.py scenarios/jsbsim_light_camera.yaml --seeds 19,21 --no-view-hold
    .venv/bin/python studies/close_in.py scenarios/jsbsim_turbulent_camera.yaml --seeds 2,10,11,18,20,21 --no-view-hold
    .venv/bin/python studies/close_in.py scenarios/jsbsim_light_camera.yaml --seeds 1,13 --fov 90 --no-view-hold

With ``--budget`` (no scenario): the contact's budget on paper. The judge's 1 m/s is 3-D; the
vertical part is the sink v plus the pad's own vertical wander (σ 0.28 m/s, its measured velocity
increments over 0.5-1.5 s, docs/precision_landing.md), the horizontal part the filter's error at the
last fix (σ 0.2 m/s per axis) grown over the blind drop h/v by a Singer acceleration of light
turbulence's strength (σ_b = 0.6 m/s², τ = 0.15 s). Printed: P(|c| > 1 m/s) by a seeded Monte Carlo,
for drops from the nested fiducial's 0.225 m and from 0.5 m (the pad lost close in).

    .venv/bin/python studies/close_in.py --budget
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from guidance_service import view_hold
from harness import closedloop
from roost import scenario
from roost.errors import InputError

HEIGHTS = (1.5, 1.0, 0.6, 0.4, 0.225)   # m above the pad (0.225 m: the nested fiducial's blind zone)
SIGMA_Z = 0.28      # m/s: the pad's vertical velocity increments over 0.5-1.5 s (measured, moderate)
SIGMA_LAST = 0.2    # m/s per horizontal axis: the relative filter's velocity error while tracking
SIGMA_B, TAU = 0.6, 0.15   # m/s², s: light turbulence's Singer strength off the turn, its time constant


def contact_budget(drops=(0.225, 0.5), sinks=(0.2, 0.3, 0.4, 0.5), limit=1.0, n=200_000, seed=1):
    """{(drop, sink): (T, σ_h per axis at contact, P(|c| > limit))} on the assumptions of the module's
    docstring, by Monte Carlo of n contacts (numpy's generator seeded with ``seed``)."""
    g = np.random.default_rng(seed)
    out = {}
    for h in drops:
        for v in sinks:
            T = h / v
            grown = 2.0 * SIGMA_B ** 2 * TAU * (T - TAU * (1.0 - math.exp(-T / TAU)))
            sigma_h = math.sqrt(SIGMA_LAST ** 2 + grown)
            c = np.c_[g.normal(0.0, sigma_h, (n, 2)), g.normal(v, SIGMA_Z, n)]
            out[(h, v)] = (T, sigma_h, float(np.mean(np.linalg.norm(c, axis=1) > limit)))
    return out


def final_metres(result, top: float = HEIGHTS[0]):
    """(rows at HEIGHTS, contact) of the last descent through ``top``: each row (height, t, true offset,
    |ŝ_h|, R(h), true |c_h|, |ĉ_h|, σ of ŝ_h, σ of ĉ_h, state); the contact (|c_h|, c_z, height and time
    before contact of the last fused fix, or None)."""
    a = result.trace.arrays()
    t, x, pad, rel, P = a["t"], a["x"], a["pad"], a["rel"], a["rel_P"]
    s, c = pad[:, :3] - x[:, :3], pad[:, 3:6] - x[:, 3:6]
    h = -s[:, 2]
    end = int(np.searchsorted(t, result.verdict.t, side="right")) - 1
    above = np.nonzero(h[:end] > top)[0]
    start = int(above[-1]) + 1 if len(above) else 0
    fov = math.radians(result.core.cfg.target_sensor.fov)
    rows = []
    for level in HEIGHTS:
        below = np.nonzero(h[start:end + 1] <= level)[0]
        if not len(below):
            continue
        k = start + int(below[0])
        rows.append((h[k], t[k], math.hypot(*s[k, :2]), math.hypot(*rel[k, :2]), h[k] * math.tan(fov / 2.0),
                     math.hypot(*c[k, :2]), math.hypot(*rel[k, 3:5]), math.sqrt(P[k, 0, 0] + P[k, 1, 1]),
                     math.sqrt(P[k, 3, 3] + P[k, 4, 4]), a["precision"][k]))
    fused = [f for f in result.core.precision.fused_times if f <= result.verdict.t]
    last = None
    if fused:
        k = min(int(np.searchsorted(t, max(fused))), end)
        last = (h[k], result.verdict.t - max(fused))
    return rows, (math.hypot(*c[end, :2]), c[end, 2], last)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="?")
    ap.add_argument("--seeds", default="1", help="comma-separated seeds (default 1)")
    ap.add_argument("--fov", type=float, help="the camera's full cone (deg) instead of the scenario's")
    ap.add_argument("--no-view-hold", action="store_true",
                    help="fly without the view hold (guidance_service.view_hold): its budget 0, so it never acts")
    ap.add_argument("--budget", action="store_true", help="the contact's budget on paper instead of a flight")
    args = ap.parse_args(argv)
    if args.budget:
        table = contact_budget()
        sinks = sorted({v for _, v in table})
        print("| blind drop | " + " | ".join(f"sink {v:g} m/s: T, σ_h, P(too fast)" for v in sinks) + " |")
        print("|---|" + "---|" * len(sinks))
        for h in sorted({h for h, _ in table}):
            print(f"| {h:g} m | " + " | ".join("{:.2f} s, {:.2f} m/s, {:.3f}".format(*table[(h, v)]) for v in sinks) + " |")
        return 0
    if args.scenario is None:
        print("close_in: a scenario, or --budget", file=sys.stderr)
        return 2
    try:
        scn = scenario.load(args.scenario)
        seeds = [int(s) for s in args.seeds.split(",")]
    except (InputError, scenario.ScenarioError, ValueError) as exc:
        print(f"close_in: {exc}", file=sys.stderr)
        return 2
    if scn.drone.target_sensor is None or scn.drone.target_sensor.kind != "camera":
        print(f"close_in: {args.scenario}: no camera (drone.target_sensor.kind camera)", file=sys.stderr)
        return 2
    if args.fov is not None:
        if not 0.0 < args.fov < 180.0:
            print(f"close_in: --fov {args.fov:g}: must be in (0, 180) deg", file=sys.stderr)
            return 2
        sensor = dataclasses.replace(scn.drone.target_sensor, fov=args.fov)
        scn = dataclasses.replace(scn, drone=dataclasses.replace(scn.drone, target_sensor=sensor))
    if args.no_view_hold:
        view_hold.HOLD_BUDGET = 0.0   # read at every step: the rule returns SINK, the lander its own descent
    for seed in seeds:
        r = closedloop.run(scn, seed, record=True)
        v = r.verdict
        if v.relative_speed is None or r.core.precision.filter is None:
            print(f"seed {seed}: {v.outcome} {v.reason}, no contact on a tracked pad\n")
            continue
        rows, (c_h, c_z, last) = final_metres(r)
        fix = "no fix" if last is None else f"last fix fused at {last[0]:.2f} m, {last[1]:.2f} s before contact"
        print(f"seed {seed}: {v.outcome} {v.reason or ''} at {v.relative_speed:.2f} m/s (horizontal {c_h:.2f}, "
              f"vertical {c_z:.2f}), miss {v.miss_distance:.2f} m; {fix}")
        print("| h (m) | t (s) | offset true / filter (m) | R(h) (m) | \\|c_h\\| true / filter (m/s) | σ of ŝ_h, ĉ_h | state |")
        print("|---|---|---|---|---|---|---|")
        for hk, tk, off, off_f, radius, ch, ch_f, sig_s, sig_c, state in rows:
            print(f"| {hk:.2f} | {tk:.2f} | {off:.2f} / {off_f:.2f} | {radius:.2f} | {ch:.2f} / {ch_f:.2f} | "
                  f"{sig_s:.3f}, {sig_c:.2f} | {state} |")
        print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
