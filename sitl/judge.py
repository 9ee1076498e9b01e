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

import math
from dataclasses import dataclass

import numpy as np

from roost import jit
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
        return self.scan(np.array([t0, t1], dtype=float), np.stack([x0, x1]))[1]

    def scan(self, ts: np.ndarray, xs: np.ndarray, pads: np.ndarray | None = None) -> tuple[int, Verdict | None]:
        """The first verdict in the physics steps (ts[k], ts[k+1]] between the states xs[k] and xs[k+1]:
        (k, verdict), or (−1, None) when none falls in them; ``pads``, the true pad's track at ``ts``
        (:func:`pad_track`) when the caller has it already.

        A compiled pass over the pad-relative states finds the steps where a verdict may fall (a
        downward crossing of the surface, or a state too far under it near the footprint); only those
        are judged here, from the same pad samples."""
        if pads is None:
            pads = pad_track(self.aircraft, ts, self.pad_offset)
        k = 0
        while True:
            k = _candidate(xs, pads, k, self.footprint_radius)
            if k < 0:
                return -1, None
            v = self._verdict(ts[k], xs[k], xs[k] - pads[k], ts[k + 1], xs[k + 1], xs[k + 1] - pads[k + 1])
            if v is not None:
                return k, v
            k += 1

    def _verdict(self, t0, x0, rel0, t1, x1, rel1) -> Verdict | None:
        """The verdict of one step, given the pad-relative [r; v] at both ends."""
        r0, r1 = rel0[:3], rel1[:3]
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
            return Verdict(MISSED, t1, float(np.hypot(r1[0], r1[1])), float(np.linalg.norm(rel1[3:])),
                           "below the landing surface without contact")
        return None


def pad_track(path: AircraftPath, ts: np.ndarray, offset: float) -> np.ndarray:
    """The pad's [position; velocity] at the times ``ts``, shape (len(ts), 6): the path's own
    ``pads_at`` where it has one (compiled), else ``pad_at`` time by time."""
    fast = getattr(path, "pads_at", None)
    if fast is not None:
        return fast(ts, offset)
    out = np.empty((len(ts), 6))
    for k, t in enumerate(ts):
        pos, vel = path.pad_at(float(t), offset)
        out[k, :3], out[k, 3:] = pos, vel
    return out


@jit.kernel
def _candidate(xs, pads, start, footprint):
    """The first step k ≥ start whose end states may hold a verdict, or −1: a downward crossing of the
    surface (r_z from > 0 to ≤ 0), or an end further than BELOW_LIMIT under it within (a hair more
    than) the footprint. Conservative: ``Judge._verdict`` decides."""
    for k in range(start, xs.shape[0] - 1):
        z0 = xs[k, 2] - pads[k, 2]
        z1 = xs[k + 1, 2] - pads[k + 1, 2]
        if z0 > 0.0 >= z1:
            return k
        if z1 < -BELOW_LIMIT:
            dx, dy = xs[k + 1, 0] - pads[k + 1, 0], xs[k + 1, 1] - pads[k + 1, 1]
            if math.hypot(dx, dy) <= footprint * (1.0 + 1e-9):
                return k
    return -1
