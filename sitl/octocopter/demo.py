"""The octocopter problem's wrench-estimator experiment (Q4), re-created in simulation: `roost wrench-demo`.

The octocopter problem's vehicle (docs/problem.md): nominal (believed) mass 1.5 kg, true mass 1.25 kg, inertia
diag(1.2416, 1.2416, 2.4832) kg·m² (both), a constant external force of 0.5 N along world x and y
and 0.2 N·m about the yaw axis, holding a hover with the geometric controller. The observer, which
uses the nominal mass, sees the mass deficit as a vertical force −(1.5 − 1.25)·g = −2.45 N (NED:
upwards), from which the true mass is m̂ = m_nominal + f̂_z/g.

That vehicle's inertia (about 60 × that of a 1.5 kg octocopter) implies a large airframe, so its
rotors here sit on 0.4 m arms with c_Q = 1.2e-7 N·m·s², enough yaw authority to hold 0.2 N·m.
No drag, as in the source.
"""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np

from roost.errors import InputError
from sitl.octocopter.params import DEFAULTS
from sitl.octocopter.rigidbody import GRAVITY
from sitl.octocopter.vehicle import Octocopter

NOMINAL_MASS = 1.5
TRUE_MASS = 1.25
INERTIA = (1.2416, 1.2416, 2.4832)
FORCE = (0.5, 0.5, 0.0)    # N, world NED
TORQUE = (0.0, 0.0, 0.2)   # N·m, world NED (about the yaw axis)
DURATION = 10.0            # s


def vehicle_params(order: int = 1, c0: float = 10.0):
    return replace(DEFAULTS, mass=TRUE_MASS, inertia=INERTIA, arm_length=0.4, torque_coefficient=1.2e-7,
                   estimator_order=order, estimator_c0=c0)


def experiment(order: int = 1, c0: float = 10.0, duration: float = DURATION, record_every: int = 0,
               sensor_noise=(0.0, 0.0), seed: int = 0):
    """Run the hover; returns the final estimate and, if ``record_every`` > 0, the time series."""
    if order < 1:
        raise InputError(f"--order: must be >= 1, got {order}")
    if not c0 > 0:
        raise InputError(f"--c0: must be > 0, got {c0}")
    rate = vehicle_params().rate_hz
    if c0 >= 2 * rate:  # every pole of the discrete chain sits at z = 1 − c0·Ts
        raise InputError(f"--c0: must be < {2 * rate} (2/Ts: the {rate} Hz observer is unstable beyond), got {c0}")
    from roost import rng
    v = Octocopter(vehicle_params(order, c0), drag=0.0, nominal_mass=NOMINAL_MASS, nominal_inertia=INERTIA,
                   rng=rng.stream(seed, "octocopter.sensors"), sensor_noise=sensor_noise)
    v.reset([0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    hold = ((0.0, 0.0, 0.0),) * 5
    yaw = (0.0, 0.0, 0.0)
    n = int(round(duration / v.dt))
    rows = []
    for k in range(n):
        v.step_track_ned(hold, yaw, FORCE, TORQUE)
        if record_every and (k + 1) % record_every == 0:
            rows.append([v.t, *v.estimated_wrench])
    w = v.estimated_wrench
    if not np.all(np.isfinite(w)):
        raise InputError(f"the estimator diverged with --order {order} --c0 {c0}")
    out = {"force": [float(x) for x in w[:3]], "torque": [float(x) for x in w[3:]],
           "mass": float(NOMINAL_MASS + w[2] / GRAVITY), "t": round(v.t, 9)}
    if record_every:
        out["series"] = np.array(rows)
    return out


def cmd_wrench_demo(args) -> int:
    with np.errstate(all="ignore"):
        r = experiment(args.order, args.c0)
    if args.json:
        print(json.dumps(r))
    else:
        f, t = r["force"], r["torque"]
        print(f"wrench observer r = {args.order}, c0 = {args.c0} rad/s, after {r['t']:g} s (world NED):")
        print(f"  force  [N]   {f[0]: .4f} {f[1]: .4f} {f[2]: .4f}   (applied 0.5, 0.5, 0; mass error -2.4525)")
        print(f"  torque [N·m] {t[0]: .4f} {t[1]: .4f} {t[2]: .4f}   (applied 0, 0, 0.2)")
        print(f"  mass   [kg]  {r['mass']:.4f}   (nominal {NOMINAL_MASS}, true {TRUE_MASS})")
    return 0
