"""The true aircraft as a function of time: the one interface every aircraft model fills.

The aircraft's flight does not depend on the drone, so a model is a path in time. The aircraft
simulator samples it for its broadcasts and truth topic, the judge for the pad. A model provides

    state_at(t)        -> position, ground velocity, acceleration at one time, each (3,), seed frame
    kinematics(t)      -> the same at many times, each (N, 3)
    attitude(t)        -> (N, 3) roll, pitch, yaw in rad (yaw unwrapped: continuous in t)
    pad_at(t, offset)  -> position and velocity (3,) of the point ``offset`` m along the body's up
                          axis from the reference point (the landing pad)

``state_at`` and ``pad_at`` run once or twice per physics step (the judge), so they are scalar fast
paths. A kinematic loiter flies level with its pad straight above its reference point; a model with
a real attitude (a flight-dynamics model) puts the pad where the banking airframe carries it.

:func:`from_scenario` builds the model the scenario's ``aircraft.model`` names.
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np

from roost import circle, loiter


class AircraftPath(Protocol):
    def state_at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...

    def kinematics(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...

    def attitude(self, t) -> np.ndarray: ...

    def pad_at(self, t: float, offset: float) -> tuple[np.ndarray, np.ndarray]: ...


class LevelPath:
    """Shared by the kinematic loiters: level flight, roll and pitch 0, the pad straight above."""

    def pad_at(self, t: float, offset: float) -> tuple[np.ndarray, np.ndarray]:
        pos, vel, _ = self.state_at(t)
        pos[2] += offset
        return pos, vel


class CirclePath(LevelPath):
    """A circle flown at constant ground speed, heading along the track (:mod:`roost.circle`)."""

    def __init__(self, q):
        self.q = np.asarray(q, float)

    def state_at(self, t: float):
        return circle.state_at(self.q, t)

    def kinematics(self, t):
        return circle.kinematics(self.q, t)

    def attitude(self, t) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t, float))
        out = np.zeros((t.size, 3))
        out[:, 2] = circle.measure(self.q, t)[:, 3]
        return out


class TabulatedLoiter(LevelPath):
    """A kinematic loiter of :mod:`roost.loiter` (the drift, the orbit) with parameters q.

    Vector calls evaluate the model exactly. The per-step scalar calls interpolate a table made once
    at ``step`` s on [0, ``span``]: cubic Hermite on position (with the velocity) and on velocity
    (with the acceleration), whose error, h⁴/384 × the fourth derivative (≈ v ω³), is below 1e-9 m
    for a 24 m/s, 500 m loiter at h = 0.1 s. Outside the table it evaluates the model.
    """

    def __init__(self, model, q, span: float, step: float = 0.1):
        self.model, self.q = model, np.asarray(q, float)
        n = int(math.ceil(span / step)) + 2
        self._h = step
        self._t = np.arange(n) * step
        self._pos, self._vel, self._acc = model.kinematics(self.q, self._t)

    def state_at(self, t: float):
        k = int(t / self._h)
        if not 0 <= k < self._t.size - 1:
            pos, vel, acc = self.model.kinematics(self.q, [t])
            return pos[0], vel[0], acc[0]
        h = self._h
        s = (t - k * h) / h
        s2, s3 = s * s, s * s * s
        h00, h10, h01, h11 = 2 * s3 - 3 * s2 + 1, s3 - 2 * s2 + s, -2 * s3 + 3 * s2, s3 - s2
        p, v, a = self._pos, self._vel, self._acc
        pos = h00 * p[k] + (h10 * h) * v[k] + h01 * p[k + 1] + (h11 * h) * v[k + 1]
        vel = h00 * v[k] + (h10 * h) * a[k] + h01 * v[k + 1] + (h11 * h) * a[k + 1]
        acc = a[k] + s * (a[k + 1] - a[k])
        return pos, vel, acc

    def kinematics(self, t):
        return self.model.kinematics(self.q, t)

    def attitude(self, t) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t, float))
        out = np.zeros((t.size, 3))
        out[:, 2] = self.model.evaluate(self.q, t, jacobian=False)[0][:, 3]
        return out


def from_scenario(scn, seed: int | None = None) -> AircraftPath:
    """The true aircraft of a scenario (``aircraft.model``), flying in the scenario's mean wind, in run
    ``seed`` (default the scenario's: a JSBSim aircraft's turbulence is drawn per run)."""
    a = scn.aircraft
    if a.model == "jsbsim":
        from sitl.jsbsim_aircraft import path
        return path.from_scenario(scn, scn.seed if seed is None else seed)
    if a.model == "circle":
        return CirclePath(a.q)
    wind = np.zeros(2) if scn.wind is None else scn.wind.mean[:2]
    return TabulatedLoiter(loiter.get(a.model), np.r_[a.q, wind], span=scn.sim.duration + 1.0)


def heading(path: AircraftPath, t: float) -> float:
    """Yaw at one time, wrapped to (−π, π]."""
    return circle.wrap_angle(float(path.attitude([t])[0, 2]))

