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

from typing import Protocol

import numpy as np

from roost import circle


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


def from_scenario(scn) -> AircraftPath:
    """The true aircraft of a scenario."""
    return CirclePath(scn.aircraft.q)


def heading(path: AircraftPath, t: float) -> float:
    """Yaw at one time, wrapped to (−π, π]."""
    return circle.wrap_angle(float(path.attitude([t])[0, 2]))

