"""How the pad's velocity wanders off its coordinated turn in turbulence, and whether its recent past
predicts it: what bounds the contact speed of a landing that tracks the pad.

For each seed the in-process loop is flown (``harness.closedloop.run(record=True)``) and the judge's true
pad track is taken from comms loss to a second before contact, at the control rate. Its acceleration off
the coordinated turn, a − Ω(ω) v with ω the fitted loiter's turn rate at t (what the relative filter
models: guidance_service.target_filter), is integrated over the next D seconds: that is the change of
relative velocity a drone flying the turn exactly would meet over a drop lasting D. Printed per seed
and horizon: the RMS of that change per horizontal axis, and how much of it the mean acceleration of the
past W seconds, held over the D seconds, explains (its correlation, and the RMS left with the best
gain): near zero means no filter of the pad's recent motion can time a contact on it.

    .venv/bin/python studies/pad_wander.py scenarios/jsbsim_light_camera.yaml --seeds 6,17
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from guidance_service import target_filter
from harness import closedloop
from roost import scenario
from roost.errors import InputError

WINDOWS = (0.25, 0.5, 1.0)    # s of past mean acceleration
HORIZONS = (0.5, 1.0)         # s of drop ahead


def off_turn(result) -> tuple[np.ndarray, np.ndarray]:
    """(t, horizontal acceleration of the true pad off the fitted turn) from comms loss to 1 s before contact."""
    arr = result.trace.arrays()
    t, pad = arr["t"], arr["pad"]
    keep = (t >= result.core.t_comms_lost) & (t <= result.verdict.t - 1.0)
    t, v = t[keep], pad[keep, 3:6]
    a = np.gradient(v, t, axis=0)
    turn = np.array([target_filter.turn_matrix(target_filter.turn_rate(result.core.fit, tk)) @ vk
                     for tk, vk in zip(t, v)])
    return t, (a - turn)[:, :2]


def predictability(t: np.ndarray, acc: np.ndarray, window: float, horizon: float) -> tuple[float, float, float]:
    """(RMS of the velocity change over ``horizon``, corr with the past ``window``'s mean acceleration × horizon,
    RMS left after the best gain on it), over both horizontal axes."""
    dt = float(np.median(np.diff(t)))
    nw, nh = int(round(window / dt)), int(round(horizon / dt))
    csum = np.vstack([np.zeros((1, 2)), np.cumsum(acc, axis=0)])
    k = np.arange(nw, len(acc) - nh)
    past = (csum[k] - csum[k - nw]) / nw * horizon
    ahead = (csum[k + nh] - csum[k]) * dt
    x, y = past.ravel(), ahead.ravel()
    gain = float(x @ y / (x @ x))
    return float(np.sqrt(np.mean(y * y))), float(np.corrcoef(x, y)[0, 1]), float(np.sqrt(np.mean((y - gain * x) ** 2)))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario")
    ap.add_argument("--seeds", default="1,2,3", help="comma-separated seeds (default 1,2,3)")
    args = ap.parse_args(argv)
    try:
        scn = scenario.load(args.scenario)
        seeds = [int(s) for s in args.seeds.split(",")]
    except (InputError, scenario.ScenarioError, ValueError) as exc:
        print(f"pad_wander: {exc}", file=sys.stderr)
        return 2
    print("| seed | acceleration off the turn, RMS x, y | past W | drop D | RMS Δv per axis | corr | RMS left |")
    print("|---|---|---|---|---|---|---|")
    for seed in seeds:
        result = closedloop.run(scn, seed, record=True)
        if result.core.fit is None or result.core.t_comms_lost is None:
            print(f"pad_wander: seed {seed}: no comms loss or no fit in the run", file=sys.stderr)
            return 1
        t, acc = off_turn(result)
        rms = np.sqrt(np.mean(acc ** 2, axis=0))
        for w in WINDOWS:
            for h in HORIZONS:
                total, corr, left = predictability(t, acc, w, h)
                print(f"| {seed} | {rms[0]:.2f}, {rms[1]:.2f} m/s² | {w:g} s | {h:g} s | {total:.3f} m/s | "
                      f"{corr:+.2f} | {left:.3f} m/s |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
