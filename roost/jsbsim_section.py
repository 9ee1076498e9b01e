"""The JSBSim aircraft's scenario section (``aircraft.jsbsim``): its values and the loiter geometry it is checked by.

The airframe itself (loading, trimming, its stall and top level speeds) is sitl/jsbsim_aircraft/airframe.py:
loading a scenario names the airframe and checks its bank without running a flight model.

A scenario with this section flies a real six-degree-of-freedom aircraft from the ``jsbsim`` package
(the engine behind FlightGear and the JSBSim backends of ArduPilot and PX4 SITL) instead of a
kinematic loiter. The loiter is the ground circle of the ``aircraft`` keys (position x0, y0, z0 and
course ψ0 at t = 0, signed radius), flown at the airspeed ``aircraft.speed`` and the altitude z0 by
our autopilot (sitl/jsbsim_aircraft/) in the scenario's mean wind and the turbulence named here:

    aircraft:
      jsbsim:
        aircraft: J3Cub        # any aircraft the jsbsim package ships (default J3Cub)
        turbulence: moderate   # none | light | moderate | severe (default none)
        max_bank: 30           # deg, the autopilot's bank limit (default 30)
        hold: airspeed         # airspeed | schedule (default airspeed)

The default J3Cub (Piper J-3 Cub) is the lightest powered aircraft the package ships that loiters at
24 m/s: its stall speed at 100 m is 16 m/s, the Cessna 172's 24 m/s (measured by ``stall_speed``
from each model's own lift curve in sitl/jsbsim_aircraft/airframe.py).

Turbulence is JSBSim's MIL-F-8785C / MIL-HDBK-1797 Dryden model (``atmosphere/turb-type`` 3,
"Milspec"), whose intensity is the wind speed at 20 ft and, above 2000 ft, a probability of
exceedance: light 15 kt / 10⁻², moderate 30 kt / 10⁻³, severe 45 kt / 10⁻⁵ (the standard's
categories). Below 1000 ft AGL the vertical gust has σ_w = 0.1 W20 (moderate: 1.5 m/s) and the
horizontal ones σ_w / (0.177 + 0.000823 h[ft])^0.4 (moderate, 100 m AGL: 2.1 m/s).

``hold`` says what the autopilot holds along its circle. ``airspeed`` (the default; ArduPlane LOITER,
PX4 orbit): ``aircraft.speed`` is the airspeed, and the ground speed varies round the loop in wind.
``schedule``: ``aircraft.speed`` is the ground speed, and the aircraft flies a position-against-time
reference on its circle — where the circle model of the same keys (roost.circle) puts it at t — so
the airspeed varies round the loop instead, |V_g t̂ − w|, from V_g − |w| (tailwind) to V_g + |w|.

What the airframe cannot fly is a scenario error naming the key: airspeed under
``STALL_MARGIN`` × the stall speed in the loiter's steepest steady bank, or a circle whose steady
bank (downwind, where the ground speed v + |w| is highest: tan φ = (v + |w|)² / (g |ρ|)) exceeds
``BANK_SHARE`` of ``max_bank`` (the rest is the autopilot's authority to correct). A schedule is
checked at every course of the loop (:func:`schedule_needs`): its airspeed against ``STALL_MARGIN`` ×
the stall speed in that course's bank and against the fastest the airframe holds level at full
throttle (``max_level_speed`` of sitl/jsbsim_aircraft/airframe.py, measured by trimming the model), its bank (tan φ = V_g² / (g |ρ|
cos κ), κ the crab angle) against ``BANK_SHARE`` of ``max_bank``.
"""

from __future__ import annotations

import functools
import math
import os
from dataclasses import dataclass
from typing import Annotated, Literal

import numpy as np

from roost.schema import FORBID, Key, interval

G = 9.80665
FT = 0.3048
DEFAULT_AIRCRAFT = "J3Cub"
TURBULENCE = {  # name: (MIL-F-8785C wind speed at 20 ft, m/s; JSBSim severity index)
    "none": (0.0, 0),
    "light": (15 * 0.514444, 3),
    "moderate": (30 * 0.514444, 4),
    "severe": (45 * 0.514444, 6),
}
HOLDS = ("airspeed", "schedule")
STALL_MARGIN = 1.2     # airspeed ≥ this × stall speed at the steepest steady bank
BANK_SHARE = 0.8       # steady bank ≤ this × max_bank
MAX_BANK_LIMIT = 60    # deg


Turbulence = Literal[tuple(TURBULENCE)]
Hold = Literal[HOLDS]


@dataclass(frozen=True)
class JsbsimLoiter:
    """The ``aircraft.jsbsim`` section (the aircraft's name is checked against the package by the
    scenario's cross-key checks, roost.scenario)."""

    __pydantic_config__ = FORBID

    aircraft: Annotated[str, Key("the JSBSim aircraft model; its lift curve sets the stall check",
                                 allowed="an aircraft the jsbsim package ships")] = DEFAULT_AIRCRAFT
    turbulence: Annotated[Turbulence, Key("MIL-F-8785C turbulence severity")] = "none"
    max_bank: Annotated[float, Key("the autopilot's bank limit; the loiter's steady bank must fit within a share of it",
                                   "deg", interval(0, MAX_BANK_LIMIT, open_lo=True))] = 30.0
    hold: Annotated[Hold, Key("what the autopilot holds along the circle: airspeed (aircraft.speed is the airspeed; "
                              "the ground speed varies in wind) or schedule (aircraft.speed is the ground speed; "
                              "it flies where the circle model of the same keys puts it at t, the airspeed varies)")
                    ] = "airspeed"

    @property
    def w20(self) -> float:
        return TURBULENCE[self.turbulence][0]

    @property
    def severity(self) -> int:
        return TURBULENCE[self.turbulence][1]

    def as_dict(self) -> dict:
        out = {"aircraft": self.aircraft, "turbulence": self.turbulence, "max_bank": self.max_bank}
        if self.hold != "airspeed":   # so that an airspeed-holding scenario writes out as it always did
            out["hold"] = self.hold
        return out


class MissingPackage(ImportError):
    pass


def package():
    """The jsbsim module; MissingPackage when it is not installed."""
    try:
        import jsbsim
    except ImportError:
        raise MissingPackage("needs the jsbsim package (pip install jsbsim)") from None
    return jsbsim


@functools.lru_cache(maxsize=1)
def available() -> tuple[str, ...]:
    """The aircraft the installed package ships (folders ``aircraft/NAME/NAME.xml``)."""
    root = os.path.join(package().get_default_root_dir(), "aircraft")
    return tuple(sorted((n for n in os.listdir(root) if os.path.isfile(os.path.join(root, n, f"{n}.xml"))),
                        key=str.lower))


def schedule_needs(ground_speed: float, wind, radius: float, n: int = 720):
    """What a constant ground speed V_g on the circle of radius |ρ| needs at each of ``n`` courses χ in
    a steady wind w: (χ, airspeed |V_g t̂ − w|, crab κ between the air and the ground velocity, steady
    coordinated bank atan(V_g² / (g |ρ| cos κ))), arrays of n."""
    chi = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
    ax = ground_speed * np.cos(chi) - float(wind[0])
    ay = ground_speed * np.sin(chi) - float(wind[1])
    airspeed = np.hypot(ax, ay)
    crab = np.arctan2(ay, ax) - chi
    crab = (crab + math.pi) % (2 * math.pi) - math.pi
    bank = np.arctan(ground_speed ** 2 / (G * abs(radius) * np.maximum(np.cos(crab), 1e-9)))
    return chi, airspeed, crab, bank


def steady_bank(airspeed: float, wind_speed: float, radius: float) -> float:
    """The steepest steady bank (rad) of the ground circle: downwind, tan φ = (v + |w|)² / (g |ρ|)."""
    return math.atan((airspeed + wind_speed) ** 2 / (G * abs(radius)))


