"""Which control ticks bring the guidance service new input, known ahead of time by the drone SITL.

The drone sends the guidance service a GPS fix, the aircraft's broadcasts (acked before the tick's
marker), the battery-low event and, once a second, a heartbeat with the battery status. All of them
follow schedules the drone knows in advance (the GPS rate, a private AircraftSim of the same scenario
and seed, the mission's battery time, the status period), so :class:`InputSchedule` can say for a tick
not yet flown whether it carries input — what :func:`roost.lockstep.span` needs to batch the ticks in
between. It may say yes more often than needed (a GPS tick in a dropout): that costs a round trip,
never a different setpoint.
"""

from __future__ import annotations

from roost.proc import Every
from roost.scenario import Scenario
from sitl import target_sensor
from sitl.aircraft_sim import AircraftSim


class InputSchedule:
    """``due(k)``: whether control tick k (sim time k·dt) has input for the guidance service.

    ``status_period``: the drone's heartbeat/battery-status period; those messages go out in the
    request of their own tick, before its markers, so that tick is the one flagged.
    Its own cursors run ahead of the drone's; answers are kept, so asking twice is harmless.
    ``in_reach(m)``: whether the pad may be within the relative sensor's range at tick m (None:
    always; see sitl.target_sensor.FrameSchedule).
    """

    def __init__(self, scn: Scenario, seed: int, dt: float, status_period: float, in_reach=None):
        self.dt = dt
        self._aircraft = AircraftSim(scn, seed)
        self._gps = Every(1.0 / scn.drone.gps.rate_hz)
        self._status = Every(status_period)
        self._t_battery = scn.mission.t_battery_low
        self._battery_done = False
        spec = scn.drone.target_sensor
        self._targets = None if spec is None else target_sensor.FrameSchedule(
            spec, seed, scn.sim.control_rate_hz, in_reach or (lambda _m: True))
        self._known: dict[int, bool] = {}
        self._next = 0
        self.due(0)

    def due(self, k: int) -> bool:
        while self._next <= k:
            self._known[self._next] = self._evaluate(self._next)
            self._known.pop(self._next - 1000, None)
            self._next += 1
        return self._known.get(k, True)

    def _evaluate(self, k: int) -> bool:
        t = k * self.dt
        aircraft = bool(self._aircraft.due(t))
        gps = self._gps.due(t)
        battery = not self._battery_done and t + 1e-9 >= self._t_battery
        self._battery_done = self._battery_done or battery
        status = self._status.due(t)
        frame = self._targets is not None and self._targets.may_arrive(k)
        return aircraft or gps or battery or status or frame
