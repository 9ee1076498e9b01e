"""The landing verdict (docs/problem.md, "Judging a landing").

Only the drone SITL, which knows the truth, calls it.

Contact is the first time the drone's z comes down through the true landing surface z_a + z_l while
it is within ``footprint_radius`` (horizontally) of the true pad centre. At contact the run is
``landed`` if that horizontal distance is ≤ ``pad_radius`` and the speed relative to the pad is
≤ ``max_touchdown_speed``, otherwise ``missed``. Dropping more than 10 m below the surface within
the footprint without contact is ``missed``. The crossing is found between consecutive physics
states and interpolated linearly, so the verdict does not depend on the physics rate.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sitl.aircraft_path import AircraftPath, from_scenario

LANDED, MISSED, TIMEOUT = "landed", "missed", "timeout"
BELOW_LIMIT = 10.0  # m under the surface, inside the footprint


@dataclass(frozen=True)
class Verdict:
    outcome: str
    t: float
    miss_distance: float | None = None          # horizontal, m, from the true pad centre
    relative_speed: float | None = None         # m/s, drone velocity minus pad velocity
    reason: str = ""

    def as_dict(self) -> dict:
        return {"outcome": self.outcome, "t": self.t, "miss_distance": self.miss_distance,
                "relative_speed": self.relative_speed, "reason": self.reason}


@dataclass(frozen=True)
class Judge:
    aircraft: AircraftPath        # the true aircraft
    pad_offset: float
    pad_radius: float
    footprint_radius: float
    max_touchdown_speed: float
    # (t1, x1, r1) of the last step checked: the next step starts where it ended, so its start is
    # not evaluated again (the pad is the costliest part of a physics step).
    _last: list = field(default_factory=lambda: [None], compare=False, repr=False)

    @classmethod
    def from_scenario(cls, scn, seed: int | None = None) -> "Judge":
        a = scn.aircraft
        return cls(aircraft=from_scenario(scn, seed), pad_offset=a.pad_offset, pad_radius=a.pad_radius,
                   footprint_radius=a.footprint_radius, max_touchdown_speed=scn.mission.max_touchdown_speed)

    def relative(self, t: float, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Drone position and velocity relative to the true pad at time t."""
        pos, vel = self.aircraft.pad_at(t, self.pad_offset)
        return x[:3] - pos, x[3:] - vel

    def check(self, t0: float, x0: np.ndarray, t1: float, x1: np.ndarray) -> Verdict | None:
        """The verdict if one falls in the physics step (t0, t1], else None."""
        last = self._last[0]
        if last is not None and last[0] == t0 and last[1] is x0:
            r0 = last[2]
        else:
            r0, _ = self.relative(t0, x0)
        r1, v1 = self.relative(t1, x1)
        self._last[0] = (t1, x1, r1)
        if r0[2] > 0.0 >= r1[2]:
            s = r0[2] / (r0[2] - r1[2])              # fraction of the step at the crossing
            tc = t0 + s * (t1 - t0)
            xc = x0 + s * (x1 - x0)
            rc, vc = self.relative(tc, xc)
            dist = float(np.hypot(rc[0], rc[1]))
            if dist <= self.footprint_radius:
                speed = float(np.linalg.norm(vc))
                ok = dist <= self.pad_radius and speed <= self.max_touchdown_speed
                why = "" if ok else ("off the pad" if dist > self.pad_radius else "too fast")
                return Verdict(LANDED if ok else MISSED, tc, dist, speed, why)
        if r1[2] < -BELOW_LIMIT and np.hypot(r1[0], r1[1]) <= self.footprint_radius:
            return Verdict(MISSED, t1, float(np.hypot(r1[0], r1[1])), float(np.linalg.norm(v1)),
                           "below the landing surface without contact")
        return None
