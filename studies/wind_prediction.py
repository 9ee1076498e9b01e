"""How far the predicted aircraft is off 30 s after comms loss, in wind: the circle model against the
automatic model choice, for both kinematic loiters (docs/wind.md prints this script's table).

For each mean wind speed (blowing towards the scenario's direction, default that of
scenarios/wind_orbit.yaml) and each loiter (orbit, drift), ``--histories`` noisy histories of
scenario 1's circle are drawn; each is fitted with the circle model and with ``auto``, and the
predicted horizontal position at t_comms_loss + ``--ahead`` is compared with the truth. Printed per
row: the RMS horizontal error, the RMS predicted σ (√trace of the horizontal block of G P Gᵀ) and
their ratio, and how often ``auto`` chose each model.

    .venv/bin/python studies/wind_prediction.py [--histories 200] [--ahead 30] [--winds 0,3,6,10]
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from guidance_service import estimation, loiter_fit
from roost import scenario
from sitl import aircraft_path, history


def _scenario(base, model: str, speed: float, direction: float):
    w = speed * np.array([math.cos(direction), math.sin(direction), 0.0])
    wind = scenario.Wind(mean=w, gust_std=np.zeros(3), gust_tau=1.0) if speed > 0 else None
    return dataclasses.replace(base, aircraft=dataclasses.replace(base.aircraft, model=model), wind=wind)


def _error_and_sigma(f, truth: np.ndarray, t: float) -> tuple[float, float]:
    pos = f.state_at(t)[0]
    P = f.position_cov([t])[0]
    return float(np.hypot(*(pos[:2] - truth[:2]))), math.sqrt(max(P[0, 0] + P[1, 1], 0.0))


def row(base, model: str, speed: float, direction: float, histories: int, ahead: float) -> dict:
    scn = _scenario(base, model, speed, direction)
    t_pred = scn.history.t_comms_loss + ahead
    truth = aircraft_path.from_scenario(scn).state_at(t_pred)[0]
    sigma = scn.history.noise_std.vector
    out = {"circle": ([], []), "auto": ([], [])}
    chosen: dict[str, int] = {}
    for k in range(histories):
        t, Y = history.measurements(scn, seed=scn.seed * 1_000_003 + k)
        for name in ("circle", "auto"):
            try:
                f, sel = loiter_fit.estimate(t, Y, sigma, name)
            except estimation.EstimationError:
                chosen["failed"] = chosen.get("failed", 0) + (name == "auto")
                continue
            if sel is not None:
                chosen[sel.chosen] = chosen.get(sel.chosen, 0) + 1
            e, s = _error_and_sigma(f, truth, t_pred)
            out[name][0].append(e)
            out[name][1].append(s)
    rms = {k: (math.sqrt(np.mean(np.square(e))), math.sqrt(np.mean(np.square(s)))) for k, (e, s) in out.items()}
    return {"model": model, "wind": speed, "rms": rms, "chosen": chosen}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--histories", type=int, default=200)
    ap.add_argument("--ahead", type=float, default=30.0, help="s after comms loss")
    ap.add_argument("--winds", default="0,3,6,10", help="mean wind speeds, m/s")
    ap.add_argument("--direction", type=float, default=135.0, help="deg, where the wind blows to (from north)")
    args = ap.parse_args(argv)
    base = scenario.load(Path(__file__).resolve().parent.parent / "scenarios" / "scenario1.yaml")
    start = time.perf_counter()
    print(f"horizontal prediction error at t_comms_loss + {args.ahead:g} s, RMS over {args.histories} histories "
          f"of scenario 1's circle, wind blowing towards {args.direction:g} deg")
    print()
    print("| loiter | wind m/s | circle: RMS error m | circle: RMS σ m | auto: RMS error m | auto: RMS σ m "
          "| auto: error ÷ σ | auto chose |")
    print("|---|---|---|---|---|---|---|---|")
    for model in ("orbit", "drift"):
        for speed in (float(w) for w in args.winds.split(",")):
            r = row(base, model, speed, math.radians(args.direction), args.histories, args.ahead)
            (ec, sc), (ea, sa) = r["rms"]["circle"], r["rms"]["auto"]
            chose = ", ".join(f"{k} {n}" for k, n in sorted(r["chosen"].items()))
            print(f"| {model} | {speed:g} | {ec:.2f} | {sc:.2f} | {ea:.2f} | {sa:.2f} | {ea / sa:.3f} | {chose} |",
                  flush=True)
    print(f"\n({time.perf_counter() - start:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
