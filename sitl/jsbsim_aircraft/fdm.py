"""One JSBSim airframe flying in the scenario's air, seen in the mission frame (x north, y east, z up).

JSBSim integrates on the WGS-84 Earth; positions and ground velocities are read in ECEF and turned
into the scenario's local tangent frame exactly (roost.frames), attitude is JSBSim's Euler angles
relative to the local north-east-down axes, body rates relative to the Earth.

The air: the mean wind is set in the initial conditions (so that the trim is made in it) and in the
atmosphere; turbulence is JSBSim's Milspec (Dryden) model with the section's intensity, its random
generator seeded through ``atmosphere/randomseed`` so that a run is reproducible.
"""

from __future__ import annotations

import math

import numpy as np

from roost.errors import InputError
from roost.frames import local_frame
from roost.jsbsim_section import FT, JsbsimLoiter
from sitl.jsbsim_aircraft.airframe import new_fdm
from sitl.jsbsim_aircraft.autopilot import G, Controls, State, Trim

TURB_DRYDEN = 3          # atmosphere/turb-type: MIL-F-8785C / MIL-HDBK-1797 Dryden

_READ = ("position/ecef-x-ft", "position/ecef-y-ft", "position/ecef-z-ft",
         "velocities/ecef-x-fps", "velocities/ecef-y-fps", "velocities/ecef-z-fps",
         "velocities/vt-fps", "attitude/phi-rad", "attitude/theta-rad", "attitude/psi-rad",
         "velocities/p-rad_sec", "velocities/q-rad_sec", "velocities/r-rad_sec", "aero/beta-rad",
         "velocities/phidot-rad_sec", "velocities/thetadot-rad_sec", "velocities/psidot-rad_sec")
_WRITE = ("fcs/aileron-cmd-norm", "fcs/elevator-cmd-norm", "fcs/rudder-cmd-norm", "fcs/throttle-cmd-norm")


class TrimError(InputError):
    """The scenario's aircraft cannot be trimmed at its loiter's start (one line, names the key)."""


class Airframe:
    def __init__(self, spec: JsbsimLoiter, origin, wind_mean, turbulence_seed: int):
        self.spec = spec
        self.fdm = new_fdm(spec.aircraft)
        self.dt = self.fdm.get_delta_t()
        frame = local_frame(origin)
        self._frame = frame
        self._origin = frame._origin_ecef
        self._rot = frame._rotation                  # ECEF → NED at the origin
        self._terrain = float(origin.alt)
        self.wind = np.asarray(wind_mean, float).copy()
        pm = self.fdm.get_property_manager()
        self._read = [pm.get_node(n) for n in _READ]
        self._write = [pm.get_node(n) for n in _WRITE]
        # Seeded before anything draws from it; the same seed gives the same gusts, sample for sample.
        self.fdm["atmosphere/randomseed"] = int(turbulence_seed) % (2 ** 31)
        self.fdm["simulation/randomseed"] = int(turbulence_seed) % (2 ** 31)

    # --- start -------------------------------------------------------------------------------------

    def start(self, position, course: float, airspeed: float, bank: float) -> Trim:
        """Put the aircraft at ``position`` (mission frame) on ground course ``course`` at ``airspeed`` in the
        mean wind, banked ``bank`` (rad, a steady turn), and trim it there; returns the trim."""
        fdm = self.fdm
        wn, we, wu = self.wind
        perp = -wn * math.sin(course) + we * math.cos(course)
        yaw = course - math.asin(perp / airspeed)            # crab into the wind
        vg = airspeed * math.cos(yaw - course) + wn * math.cos(course) + we * math.sin(course)
        target = np.asarray(position, float)
        aim = target.copy()
        for _ in range(3):   # JSBSim's altitude datum is not quite ours: aim again by the offset seen
            lat, lon, alt = self._frame.mission_to_geodetic(aim)
            fdm["ic/terrain-elevation-ft"] = self._terrain / FT
            fdm["ic/lat-geod-deg"] = lat
            fdm["ic/long-gc-deg"] = lon
            fdm["ic/h-sl-ft"] = alt / FT
            fdm["ic/vw-mag-fps"] = math.hypot(wn, we) / FT
            fdm["ic/vw-dir-deg"] = math.degrees(math.atan2(we, wn))    # the direction the air moves to
            fdm["ic/vn-fps"] = vg * math.cos(course) / FT
            fdm["ic/ve-fps"] = vg * math.sin(course) / FT
            fdm["ic/vd-fps"] = 0.0
            fdm["ic/psi-true-rad"] = yaw
            fdm["ic/phi-rad"] = bank
            fdm.run_ic()
            err = self.position() - target
            if np.abs(err).max() < 0.01:
                break
            aim = aim - err
        fdm.get_propulsion().init_running(-1)
        self._set_air()
        fdm.run_ic()
        self._set_air()
        try:
            fdm.do_trim(5 if abs(bank) > 1e-3 else 1)    # 5: steady turn, 1: full (straight and level)
        except Exception as exc:   # jsbsim.TrimFailureError; the package's exception types vary by version
            raise TrimError(f"aircraft.jsbsim.aircraft: {self.spec.aircraft} cannot be trimmed at {airspeed:g} m/s, "
                            f"bank {math.degrees(bank):.1f}°: {str(exc).splitlines()[0]}") from None
        self._set_air()
        return Trim(aileron=fdm["fcs/aileron-cmd-norm"], elevator=fdm["fcs/elevator-cmd-norm"],
                    rudder=fdm["fcs/rudder-cmd-norm"], throttle=fdm["fcs/throttle-cmd-norm"],
                    pitch=fdm["attitude/theta-rad"])

    def _set_air(self) -> None:
        fdm, (wn, we, wu) = self.fdm, self.wind
        fdm["atmosphere/wind-north-fps"] = wn / FT
        fdm["atmosphere/wind-east-fps"] = we / FT
        fdm["atmosphere/wind-down-fps"] = -wu / FT
        if self.spec.turbulence != "none":
            fdm["atmosphere/turb-type"] = TURB_DRYDEN
            fdm["atmosphere/turbulence/milspec/windspeed_at_20ft_AGL-fps"] = self.spec.w20 / FT
            fdm["atmosphere/turbulence/milspec/severity"] = self.spec.severity
        else:
            fdm["atmosphere/turb-type"] = 0

    # --- flight ------------------------------------------------------------------------------------

    def position(self) -> np.ndarray:
        v = [n.get_double_value() for n in self._read[:3]]
        ned = self._rot @ (np.array(v) * FT - self._origin)
        return np.array([ned[0], ned[1], -ned[2]])

    def read(self) -> tuple[State, np.ndarray]:
        """The autopilot's state and the record row (position, ground velocity, roll/pitch/yaw and their
        rates of change, mission frame)."""
        v = [n.get_double_value() for n in self._read]
        ned = self._rot @ (np.array(v[0:3]) * FT - self._origin)
        vned = self._rot @ (np.array(v[3:6]) * FT)
        row = np.array([ned[0], ned[1], -ned[2], vned[0], vned[1], -vned[2],
                        v[7], v[8], v[9], v[14], v[15], v[16]])
        s = State(x=row[0], y=row[1], z=row[2], vx=row[3], vy=row[4], vz=row[5], airspeed=v[6] * FT,
                  roll=v[7], pitch=v[8], yaw=v[9], p=v[10], q=v[11], r=v[12], beta=v[13])
        return s, row

    def command(self, c: Controls) -> None:
        for node, value in zip(self._write, (c.aileron, c.elevator, c.rudder, c.throttle)):
            node.set_double_value(value)

    def step(self) -> None:
        self.fdm.run()

    def total_wind(self) -> np.ndarray:
        """Mean plus turbulence at the aircraft now, mission frame, m/s."""
        f = self.fdm
        return np.array([f["atmosphere/total-wind-north-fps"], f["atmosphere/total-wind-east-fps"],
                         -f["atmosphere/total-wind-down-fps"]]) * FT


def steady_bank(airspeed: float, ground_speed: float, radius: float, crab: float) -> float:
    """The bank of a coordinated turn that holds a ground circle of signed radius ``radius``."""
    return math.atan(ground_speed ** 2 / (G * radius * math.cos(crab)))
