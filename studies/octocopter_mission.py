"""Why the octocopter lands less often than the point mass (docs/octocopter.md, "Landing mission").

Prints, with the default vehicle of scenarios/octocopter1.yaml and no process noise:
  1. lag: velocity error against the point-mass prediction 1 s after a step of u;
  2. altitude loss: the least vertical thrust and the vertical-velocity error in a swing of u;
  3. a shortened scenario 1 (comms loss 40 s, landing 45 s, history noise (1, 1, 0.5, 0.01)),
     seeds 1..N: touchdown speed and the height above the pad where the descent starts, for the
     point mass, the octocopter, and the octocopter with an EXPERIMENTAL thrust law that holds the
     vertical force, f = max(−F·b3, min(−F_z / b3z, 1.5 (−F·b3))) — not the project's controller.

    .venv/bin/python studies/octocopter_mission.py [--seeds 6]      # about 2 min on a shared core
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from harness import closedloop
from roost import scenario
from roost.pointmass import PointMass
from sitl.octocopter import vehicle as vehicle_mod
from sitl.world import DroneWorld

BASE = "scenarios/octocopter1.yaml"


def _world(**drone):
    scn = scenario.load(BASE)
    scn = dataclasses.replace(scn, drone=dataclasses.replace(scn.drone, accel_noise_density=0.0, **drone))
    return DroneWorld(scn)


def step_lag():
    w = _world()
    pm, x, u = PointMass(w.scn.drone.drag, 0.0), w.x.copy(), np.array([5.0, -4.0, 0.0])
    for _ in range(50):
        w.command(u, w.t)
        w.advance()
        x = pm.step(x, u, w.control_dt)
    err = float(np.linalg.norm(w.x[3:] - x[3:]))
    print(f"1. step of u by {np.linalg.norm(u):.1f} m/s²: velocity error after 1 s {err:.2f} m/s "
          f"= an effective delay of {err / np.linalg.norm(u):.3f} s")


def swing():
    w = _world()
    pm, x = PointMass(w.scn.drone.drag, 0.0), w.x.copy()
    least = np.inf
    for k in range(100):
        u = np.array([5.0, -4.0, 0.0]) if k < 50 else np.array([-3.0, 2.0, 0.0])
        w.command(u, w.t)
        w.advance()
        x = pm.step(x, u, w.control_dt)
        if k >= 50:
            f = w.vehicle.last_command[0]
            least = min(least, f * w.vehicle.attitude[2, 2])
    print(f"2. swing (5, -4, 0) -> (-3, 2, 0) m/s²: least vertical thrust {least:.1f} N "
          f"(weight {w.vehicle.params.mass * 9.81:.1f} N), vertical-velocity error after 1 s "
          f"{w.x[5] - x[5]:+.2f} m/s")


class HoldVertical:
    """EXPERIMENT: the geometric law with a thrust that keeps the vertical force through attitude lag."""

    def __init__(self, law):
        self.law, self.name = law, law.name + "+vertical"

    def thrust(self, F, R):
        f = self.law.thrust(F, R)
        return max(f, min(-F[2] / max(R[8], 0.3), 1.5 * f))

    def torque(self, R, W, Rd, Wd, dWd):
        return self.law.torque(R, W, Rd, Wd, dWd)


def short_scenario(model: str, seeds: int, hold_vertical: bool = False):
    scn = scenario.load(BASE)
    h = dataclasses.replace(scn.history, t_comms_loss=40.0,
                            noise_std=scenario.NoiseStd(x=1.0, y=1.0, z=0.5, psi=0.01))
    scn = dataclasses.replace(scn, history=h, drone=dataclasses.replace(scn.drone, model=model),
                              mission=dataclasses.replace(scn.mission, t_battery_low=45.0),
                              sim=dataclasses.replace(scn.sim, duration=120.0))
    original = vehicle_mod.from_scenario
    if hold_vertical:
        def patched(s, feedforward=None):
            v = original(s, feedforward)
            v.controller = dataclasses.replace(v.controller, law=HoldVertical(v.controller.law))
            return v
        vehicle_mod.from_scenario = patched
    try:
        speeds, heights, landed = [], [], 0
        for k in range(seeds):
            r = closedloop.run(scn, scn.seed + k, record=True)
            a = r.trace.arrays()
            i = list(a["phase"]).index("descent")
            heights.append(a["x"][i, 2] - a["pad"][i, 2])
            speeds.append(r.verdict.relative_speed)
            landed += r.verdict.outcome == "landed"
    finally:
        vehicle_mod.from_scenario = original
    label = model + (" + vertical-holding thrust (experiment)" if hold_vertical else "")
    print(f"3. {label:52s} landed {landed}/{seeds}, touchdown speed {min(speeds):.2f}–{max(speeds):.2f} m/s "
          f"(mean {np.mean(speeds):.2f}), descent from {min(heights):.2f}–{max(heights):.2f} m")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=6)
    args = p.parse_args()
    step_lag()
    swing()
    short_scenario("point_mass", args.seeds)
    short_scenario("octocopter", args.seeds)
    short_scenario("octocopter", args.seeds, hold_vertical=True)


if __name__ == "__main__":
    main()
