"""The last drop through the camera's blind zone on paper: P(|v_rel| > limit) at contact against the drop's
height and sink, on the relative filter's own model (guidance_service.contact.drop_risk over
target_filter.RelativeTargetFilter.spread).

A drop of height h at sink v lasts h / v without a fix. Over it the pad's velocity wanders off its
coordinated turn as the filter's Singer acceleration says, on top of what the filter does not know at
the drop's start; the vertical part of the 1 m/s takes v. Faster is shorter (less wander) and leaves
less of the limit to the horizontal: the table shows where that trade-off has its optimum, for the
Singer strength the filter flies in turbulence (σ_b = 1.2, 1.2, 0.6 m/s²) and for half of it (light
turbulence's velocity increments, docs/precision_landing.md), from a tracked state with ĉ = 0 and
the P at the drop's start given by --sigma-c (m/s per axis).

    .venv/bin/python studies/contact_drop.py
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from guidance_service import contact, precision
from guidance_service import target_filter as tf

HEIGHTS = (0.15, 0.225, 0.45, 0.75)     # m: blind below 1.5 × min_range = 0.1, 0.15, 0.3, 0.5 m
SINKS = (0.3, 0.4, 0.5, 0.6, 0.7, 0.8)  # m/s relative to the pad
OMEGA = 33.0 / 500.0                    # the scheduled loiter's turn rate


def risk(h: float, v: float, scale: float, sigma_c: float, limit: float = 1.0) -> float:
    """P(too fast) of a drop of ``h`` m at ``v`` m/s with the filter's Singer σ_b × ``scale``."""
    model = tf.Model(tau=precision.TAU, sigma_b=precision.SIGMA_B_TURBULENT * scale, q_c=0.05 ** 2)
    P0 = np.diag([0.03] * 3 + [sigma_c] * 3 + list(precision.SIGMA_B_TURBULENT * scale) + [0.1] * 3) ** 2
    f = tf.RelativeTargetFilter(model, tf.Inputs(), 0.0, np.zeros(tf.N), P0)
    f.inputs.set(0.0, np.zeros(3), OMEGA)
    return contact.drop_risk(np.zeros(3), f.spread(0.0, h / v)[3:6, 3:6], v, limit)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sigma-c", type=float, default=0.2, help="σ of ĉ per axis at the drop's start, m/s (0.2)")
    args = ap.parse_args(argv)
    if not 0.0 <= args.sigma_c < 5.0:
        print(f"contact_drop: --sigma-c {args.sigma_c}: must be in [0, 5) m/s", file=sys.stderr)
        return 2
    for scale, name in ((1.0, "the filter's σ_b (1.2, 1.2, 0.6 m/s²)"), (0.5, "half of it")):
        print(f"\nP(too fast) at contact, {name}, σ of ĉ {args.sigma_c:g} m/s per axis at the drop's start\n")
        print("| blind drop | " + " | ".join(f"{v:g} m/s" for v in SINKS) + " |")
        print("|---|" + "---|" * len(SINKS))
        for h in HEIGHTS:
            print(f"| {h:g} m | " + " | ".join(f"{risk(h, v, scale, args.sigma_c):.3f}" for v in SINKS) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
