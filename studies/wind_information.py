"""What the history can tell at best: the Cramér–Rao σ of the predicted pad at the planned touchdown,
by loiter model and wind direction, with and without the broadcast velocity (docs/wind.md,
"What the information allows").

    .venv/bin/python studies/wind_information.py [--touchdown 162] [--speed 6] [--sigma-v 0.3]
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from guidance_service import loiter_fit
from guidance_service.error_analysis import predicted_miss_sigma
from roost import scenario
from sitl import history


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--touchdown", type=float, default=162.0, help="s: where the pad is predicted")
    ap.add_argument("--speed", type=float, default=6.0, help="m/s of mean wind")
    ap.add_argument("--sigma-v", type=float, default=0.3, help="m/s: σ of the broadcast velocity")
    args = ap.parse_args(argv)
    root = Path(__file__).resolve().parent.parent / "scenarios"
    for name in ("scenario1", "scenario2", "scenario3"):
        scn = scenario.load(root / f"{name}.yaml")
        t, _ = history.measurements(scn)
        s4 = scn.history.noise_std.vector
        s7 = np.r_[s4, [args.sigma_v] * 3]
        q = scn.aircraft.q
        print(f"{name}, circle, calm: predicted miss σ {predicted_miss_sigma(q, loiter_fit.crlb('circle', q, t, s4), args.touchdown):.3f} m, "
              f"with the velocity {predicted_miss_sigma(q, loiter_fit.crlb('circle', q, t, s7), args.touchdown):.3f} m")
    scn = scenario.load(root / "scenario1.yaml")
    t, _ = history.measurements(scn)
    s4 = scn.history.noise_std.vector
    s7 = np.r_[s4, [args.sigma_v] * 3]
    print(f"\nscenario 1's circle in {args.speed:g} m/s; the wind blows towards (deg):")
    print("| model | " + " | ".join(str(a) for a in range(0, 360, 45)) + " |")
    print("|---|" + "---|" * 8)
    for model in ("orbit", "drift"):
        for sig, label in ((s4, ""), (s7, f" + velocity σ {args.sigma_v:g}")):
            cells = []
            for ang in range(0, 360, 45):
                w = args.speed * np.array([math.cos(math.radians(ang)), math.sin(math.radians(ang))])
                qm = np.r_[scn.aircraft.q, w]
                cells.append(f"{predicted_miss_sigma(qm, loiter_fit.crlb(model, qm, t, sig), args.touchdown, model):.2f}")
            print(f"| {model}{label} | " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
