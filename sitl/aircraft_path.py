"""The true aircraft as a function of time: the one interface every aircraft model fills.

The aircraft's flight does not depend on the drone, so a model is a path in time. The aircraft
simulator samples it for its broadcasts and truth topic, the judge for the pad. A model provides

    state_at(t)        -> position, ground velocity, acceleration at one time, each (3,), mission frame
    kinematics(t)      -> the same at many times, each (N, 3)
    attitude(t)        -> (N, 3) roll, pitch, yaw in rad (yaw unwrapped: continuous in t)
    pad_at(t, offset)  -> position and velocity (3,) of the point ``offset`` m along the body's up
                          axis from the reference point (the landing pad)

``state_at`` and ``pad_at`` are scalar fast paths; the judge asks for the pad at every physics step
of a control period at once, through a model's compiled ``pads_at(ts, offset)`` (rows [position;
velocity]) where it has one, else ``pad_at`` time by time. A kinematic loiter flies level with its
pad straight above its reference point; a model with a real attitude (a flight-dynamics model) puts
the pad where the banking airframe carries it.

:func:`from_scenario` builds the model the scenario's ``aircraft.model`` names.
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np

from roost import circle, jit, loiter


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
        x0, y0, z0, psi0, v, rho = (float(a) for a in self.q)
        self._c = (x0, y0, z0, psi0, v, rho, v / rho, math.sin(psi0), math.cos(psi0))
        self._c_array = np.array(self._c)

    def state_at(self, t: float):
        # circle.state_at with the circle's constants computed once: the same arithmetic, bit for bit.
        x0, y0, z0, psi0, v, rho, w, s0, c0 = self._c
        phi = psi0 + w * t
        s, c = math.sin(phi), math.cos(phi)
        return (np.array([x0 + rho * (s - s0), y0 + rho * (c0 - c), z0]), np.array([v * c, v * s, 0.0]),
                np.array([-v * w * s, v * w * c, 0.0]))

    def pad_at(self, t: float, offset: float):
        x0, y0, z0, psi0, v, rho, w, s0, c0 = self._c
        phi = psi0 + w * t
        s, c = math.sin(phi), math.cos(phi)
        return np.array([x0 + rho * (s - s0), y0 + rho * (c0 - c), z0 + offset]), np.array([v * c, v * s, 0.0])

    def pads_at(self, ts: np.ndarray, offset: float) -> np.ndarray:
        """``pad_at`` at many times as rows [position; velocity], compiled: the judge's per-period call."""
        out = np.empty((len(ts), 6))
        _circle_pads(self._c_array, np.asarray(ts, dtype=float), float(offset), out)
        return out

    def kinematics(self, t):
        return circle.kinematics(self.q, t)

    def attitude(self, t) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t, float))
        out = np.zeros((t.size, 3))
        out[:, 2] = circle.measure(self.q, t)[:, 3]
        return out


class LoiterPath(LevelPath):
    """A kinematic loiter of :mod:`roost.loiter` (the drift, the orbit) with parameters q: its
    :class:`roost.loiter.Path` (exact at many times, tabulated at the per-step scalar ones), level."""

    def __init__(self, model, q):
        self.model, self.q = model, np.asarray(q, float)
        self._path = loiter.Path(model, self.q)

    def state_at(self, t: float):
        return self._path.state_at(t)

    def pads_at(self, ts: np.ndarray, offset: float) -> np.ndarray:
        rows = self._path.rows_at(ts)
        rows[:, 2] += offset
        return rows

    def kinematics(self, t):
        return self._path.kinematics(t)

    def attitude(self, t) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t, float))
        out = np.zeros((t.size, 3))
        out[:, 2] = self.model.evaluate(self.q, t, jacobian=False)[0][:, 3]
        return out


@jit.kernel
def _circle_pads(c, ts, offset, out):
    """CirclePath.pad_at's arithmetic, row by row."""
    x0, y0, z0, psi0, v, rho, w, s0, c0 = c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7], c[8]
    for k in range(ts.shape[0]):
        phi = psi0 + w * ts[k]
        s, co = math.sin(phi), math.cos(phi)
        out[k, 0] = x0 + rho * (s - s0)
        out[k, 1] = y0 + rho * (c0 - co)
        out[k, 2] = z0 + offset
        out[k, 3] = v * co
        out[k, 4] = v * s
        out[k, 5] = 0.0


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
    return LoiterPath(loiter.get(a.model), np.r_[a.q, wind])

