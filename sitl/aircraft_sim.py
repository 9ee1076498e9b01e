"""The aircraft as the world sees it: its true circle and the broadcasts it makes before comms loss.

Pure and clocked from outside: ``due(t)`` hands out, in time order, every heartbeat (1 Hz of sim time)
and every history sample whose time has come, until t_comms_loss; after it the aircraft is silent
but keeps flying (``truth``). The process in sitl/aircraft.py only puts these on the wire.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from roost.scenario import Scenario
from sitl import aircraft_path
from sitl.history import measurements

HEARTBEAT_PERIOD = 1.0


@dataclass(frozen=True)
class Sample:
    t: float
    y: np.ndarray   # noisy [x, y, z, ψ], ψ wrapped


@dataclass(frozen=True)
class Heartbeat:
    t: float


class AircraftSim:
    def __init__(self, scn: Scenario, seed: int | None = None):
        self.path = aircraft_path.from_scenario(scn, seed)
        self.t_loss = scn.history.t_comms_loss
        t, Y = measurements(scn, seed)
        self._samples = [Sample(float(ti), yi) for ti, yi in zip(t, Y)]
        self._i = 0
        self._i_t = -math.inf   # the next sample's time (-inf: not looked at yet)
        self._next_hb = 0.0

    def due(self, t: float) -> list:
        eps = 1e-9
        # Asked at every control tick (by the drone twice), due at few: the common answer first.
        if t + eps < self._i_t and (self._next_hb > self.t_loss + eps or t + eps < self._next_hb):
            return []
        out: list = []
        while self._next_hb <= min(t, self.t_loss) + eps:
            out.append(Heartbeat(self._next_hb))
            self._next_hb += HEARTBEAT_PERIOD
        while self._i < len(self._samples) and self._samples[self._i].t <= t + eps:
            out.append(self._samples[self._i])
            self._i += 1
        self._i_t = self._samples[self._i].t if self._i < len(self._samples) else math.inf
        out.sort(key=lambda m: m.t)
        return out

    def next_time(self) -> float:
        """The time of the next broadcast :meth:`due` will hand out (inf: none left); ``due(t)`` is
        not empty exactly when t reaches it."""
        eps = 1e-9
        hb = self._next_hb if self._next_hb <= self.t_loss + eps else math.inf
        sample = self._samples[self._i].t if self._i < len(self._samples) else math.inf
        return min(hb, sample)

    def truth(self, t: float) -> tuple[np.ndarray, np.ndarray, float]:
        """(position, velocity, heading) of the true aircraft at t (heading unwrapped)."""
        pos, vel, _ = self.path.state_at(t)
        return pos, vel, float(self.path.attitude([t])[0, 2])
