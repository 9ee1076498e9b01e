"""The JSBSim aircraft's scenario section (``aircraft.jsbsim``) and what its airframe can fly.

A scenario with this section flies a real six-degree-of-freedom aircraft from the ``jsbsim`` package
(the engine behind FlightGear and the JSBSim backends of ArduPilot and PX4 SITL) instead of a
kinematic loiter. The loiter is the ground circle of the ``aircraft`` keys (position x0, y0, z0 and
course ψ0 at t = 0, signed radius), flown at the airspeed ``aircraft.speed`` and the altitude z0 by
our autopilot (sitl/jsbsim_aircraft) in the scenario's mean wind and the turbulence named here:

    aircraft:
      jsbsim:
        aircraft: J3Cub        # any aircraft the jsbsim package ships (default J3Cub)
        turbulence: moderate   # none | light | moderate | severe (default none)
        max_bank: 30           # deg, the autopilot's bank limit (default 30)
        hold: airspeed         # airspeed | schedule (default airspeed)

The default J3Cub (Piper J-3 Cub) is the lightest powered aircraft the package ships that loiters at
24 m/s: its stall speed at 100 m is 16 m/s, the Cessna 172's 24 m/s (measured by :func:`stall_speed`
from each model's own lift curve).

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
throttle (:func:`max_level_speed`, measured by trimming the model), its bank (tan φ = V_g² / (g |ρ|
cos κ), κ the crab angle) against ``BANK_SHARE`` of ``max_bank``.
"""

from __future__ import annotations

import functools
import math
import os
from dataclasses import dataclass

import numpy as np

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
MAX_BANK_LIMIT = 60.0  # deg


@dataclass(frozen=True)
class JsbsimLoiter:
    aircraft: str = DEFAULT_AIRCRAFT
    turbulence: str = "none"
    max_bank: float = 30.0          # deg
    hold: str = "airspeed"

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
    """The jsbsim module, quiet; MissingPackage when it is not installed."""
    try:
        import jsbsim
    except ImportError:
        raise MissingPackage("needs the jsbsim package (pip install jsbsim)") from None
    _quiet(jsbsim)
    return jsbsim


@functools.lru_cache(maxsize=1)
def _quiet(jsbsim) -> None:
    # JSBSim prints a banner and model notes on stdout; the processes' stdout is their log.
    jsbsim.FGJSBBase().debug_lvl = 0
    if hasattr(jsbsim, "set_logger") and hasattr(jsbsim, "FGLogger"):
        class _Silent(jsbsim.FGLogger):
            def set_level(self, level): pass
            def file_location(self, filename, line): pass
            def message(self, message): pass
            def format(self, format): pass
            def flush(self): pass
        jsbsim.set_logger(_Silent())


@functools.lru_cache(maxsize=1)
def available() -> tuple[str, ...]:
    """The aircraft the installed package ships (folders ``aircraft/NAME/NAME.xml``)."""
    root = os.path.join(package().get_default_root_dir(), "aircraft")
    return tuple(sorted((n for n in os.listdir(root) if os.path.isfile(os.path.join(root, n, f"{n}.xml"))),
                        key=str.lower))


def new_fdm(name: str):
    """A fresh FGFDMExec with aircraft ``name`` loaded, file output off."""
    jsbsim = package()
    fdm = jsbsim.FGFDMExec(None)
    fdm.set_debug_level(0)
    if not fdm.load_model(name):
        raise ValueError(f"JSBSim could not load aircraft {name!r}")
    fdm.disable_output()   # some models (c172x) carry an output directive that writes CSV files
    return fdm


@functools.lru_cache(maxsize=32)
def stall_speed(name: str, altitude_msl: float, terrain: float) -> float:
    """1-g power-off stall speed (true airspeed, m/s) of aircraft ``name`` at its loaded weight:
    V_s = √(2W / (ρ S CL_max)), CL_max the largest lift coefficient over α in [0°, 30°] of the model's
    own aerodynamics, evaluated by JSBSim at each α."""
    fdm = new_fdm(name)
    fdm["ic/terrain-elevation-ft"] = terrain / FT
    fdm["ic/h-sl-ft"] = altitude_msl / FT
    fdm["ic/vt-fps"] = 30.0 / FT
    cl_max = 0.0
    for a in range(0, 61):
        fdm["ic/alpha-deg"] = 0.5 * a
        fdm["ic/gamma-deg"] = 0.0
        fdm.run_ic()
        cl_max = max(cl_max, fdm["forces/fwz-aero-lbs"] / (fdm["aero/qbar-psf"] * fdm["metrics/Sw-sqft"]))
    if cl_max <= 0:
        raise ValueError(f"aircraft {name!r} has no positive lift coefficient")
    w, s, rho = fdm["inertia/weight-lbs"], fdm["metrics/Sw-sqft"], fdm["atmosphere/rho-slugs_ft3"]
    return math.sqrt(2.0 * w / (rho * s * cl_max)) * FT


@functools.lru_cache(maxsize=256)
def level_trim(name: str, altitude_msl: float, terrain: float, airspeed: float) -> tuple[float, float, float] | None:
    """JSBSim's own straight-and-level trim of aircraft ``name`` at true airspeed ``airspeed`` (m/s):
    (throttle, elevator position (command plus pitch trim), pitch in rad), or None where it does not
    trim below full throttle."""
    fdm = new_fdm(name)
    fdm["ic/terrain-elevation-ft"] = terrain / FT
    fdm["ic/h-sl-ft"] = altitude_msl / FT
    fdm["ic/vt-fps"] = airspeed / FT
    fdm["ic/gamma-deg"] = 0.0
    fdm.run_ic()
    fdm.get_propulsion().init_running(-1)
    fdm.run_ic()
    try:
        fdm.do_trim(1)
    except Exception:   # jsbsim.TrimFailureError; the package's exception types vary by version
        return None
    if not fdm["fcs/throttle-cmd-norm"] < 1.0 - 1e-6:
        return None
    return fdm["fcs/throttle-cmd-norm"], fdm["fcs/elevator-pos-norm"], fdm["attitude/theta-rad"]


@functools.lru_cache(maxsize=32)
def max_level_speed(name: str, altitude_msl: float, terrain: float) -> float:
    """The fastest true airspeed (m/s) at which aircraft ``name`` trims in straight and level flight with
    its throttle below full: bisection on :func:`level_trim`, to 0.05 m/s."""
    lo, hi = 1.3 * stall_speed(name, altitude_msl, terrain), 150.0
    if level_trim(name, altitude_msl, terrain, lo) is None:
        raise ValueError(f"aircraft {name!r} does not trim level at {lo:.1f} m/s")
    while hi - lo > 0.05:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if level_trim(name, altitude_msl, terrain, mid) is not None else (lo, mid)
    return lo


def level_trims(name: str, altitude_msl: float, terrain: float, lo: float, hi: float, n: int = 16):
    """:func:`level_trim` at n airspeeds from lo to hi (those that trim): arrays (V, throttle, elevator,
    pitch)."""
    rows = [(v, *t) for v in np.linspace(lo, hi, n) if (t := level_trim(name, altitude_msl, terrain, float(v)))]
    return tuple(np.array(c) for c in zip(*rows))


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


def parse(r, raw, aircraft, wind_mean, origin_alt: float) -> JsbsimLoiter:
    """Validate ``aircraft.jsbsim`` (``r`` is the scenario's reader) against the loiter it must fly."""
    from roost.scenario import rule
    key = "aircraft.jsbsim"
    raw = {} if raw is None else raw
    m = r.mapping(raw, key, set(), {"aircraft", "turbulence", "max_bank", "hold"},
                  doc="the JSBSim airframe under our loiter autopilot (aircraft.model jsbsim only)")
    try:
        names = available()
    except MissingPackage as exc:
        r.fail(key, str(exc))
    name = m.get("aircraft", DEFAULT_AIRCRAFT)
    r.note(f"{key}.aircraft", "string", name, allowed="an aircraft the jsbsim package ships",
           doc="the JSBSim aircraft model; its lift curve sets the stall check")
    if not isinstance(name, str) or name not in names:
        r.fail(f"{key}.aircraft", f"unknown aircraft {name!r}; the jsbsim package ships: {', '.join(names)}")
    spec = JsbsimLoiter(
        aircraft=name,
        turbulence=r.string(m.get("turbulence", "none"), f"{key}.turbulence", tuple(TURBULENCE),
                            doc="MIL-F-8785C turbulence severity"),
        max_bank=r.number(m.get("max_bank", 30.0), f"{key}.max_bank",
                          rule(f"in (0, {MAX_BANK_LIMIT:g}]", lambda v: 0 < v <= MAX_BANK_LIMIT), unit="deg",
                          doc="the autopilot's bank limit; the loiter's steady bank must fit within a share of it"),
        hold=r.string(m.get("hold", "airspeed"), f"{key}.hold", HOLDS,
                      doc="what the autopilot holds along the circle: airspeed (aircraft.speed is the airspeed; "
                          "the ground speed varies in wind) or schedule (aircraft.speed is the ground speed; "
                          "it flies where the circle model of the same keys puts it at t, the airspeed varies)"),
    )
    if spec.hold == "schedule":
        _check_schedule(r, spec, aircraft, wind_mean, origin_alt)
        return spec
    v = aircraft.speed
    w = math.hypot(float(wind_mean[0]), float(wind_mean[1]))
    if not v > w:
        r.fail("aircraft.speed", f"airspeed must exceed the mean wind speed ({w:g} m/s) with model jsbsim, got {v:g}")
    bank = math.degrees(steady_bank(v, w, aircraft.radius))
    _check_bank(r, spec, aircraft, bank, f"a {bank:.1f}° bank downwind ((v + |w|)² / (g |ρ|) with v = {v:g} m/s, "
                                         f"|w| = {w:g} m/s)")
    vs = _airframe(r, spec, aircraft, origin_alt, stall_speed, "no stall speed")
    vs_bank = vs / math.sqrt(math.cos(math.radians(bank)))
    if v < STALL_MARGIN * vs_bank:
        r.fail("aircraft.speed", f"airspeed under {STALL_MARGIN:g} × the stall speed of {name} "
                                 f"({vs_bank:.1f} m/s in the loiter's {bank:.1f}° bank, {vs:.1f} m/s level), got {v:g}")
    return spec


def _check_bank(r, spec: JsbsimLoiter, aircraft, bank: float, needs: str) -> None:
    if bank > BANK_SHARE * spec.max_bank:
        r.fail("aircraft.radius", f"the loiter needs {needs}, more than {BANK_SHARE:g} × aircraft.jsbsim.max_bank "
                                  f"({spec.max_bank:g}°), got {aircraft.radius:g}")


def _airframe(r, spec: JsbsimLoiter, aircraft, origin_alt: float, measure, what: str) -> float:
    try:
        return measure(spec.aircraft, origin_alt + aircraft.z0, origin_alt)
    except Exception as exc:   # whatever JSBSim makes of a model that is no aeroplane (a ball, a bomb)
        r.fail("aircraft.jsbsim.aircraft", f"{spec.aircraft}: {what}: "
                                           f"{str(exc).splitlines()[0] if str(exc) else type(exc).__name__}")


def _check_schedule(r, spec: JsbsimLoiter, aircraft, wind_mean, origin_alt: float) -> None:
    name, vg = spec.aircraft, aircraft.speed
    w = math.hypot(float(wind_mean[0]), float(wind_mean[1]))
    chi, airspeed, crab, bank = schedule_needs(vg, wind_mean, aircraft.radius)
    worst = math.degrees(float(bank.max()))
    _check_bank(r, spec, aircraft, worst, f"a {worst:.1f}° bank on schedule (V_g² / (g |ρ| cos κ) with "
                                          f"V_g = {vg:g} m/s, |w| = {w:g} m/s)")
    vs = _airframe(r, spec, aircraft, origin_alt, stall_speed, "no stall speed")
    vmax = _airframe(r, spec, aircraft, origin_alt, max_level_speed, "no level speed")
    floor = STALL_MARGIN * vs / np.sqrt(np.cos(bank))
    i = int(np.argmin(airspeed - floor))
    if airspeed[i] < floor[i]:
        r.fail("aircraft.speed", f"a {vg:g} m/s ground-speed schedule in {w:g} m/s of wind needs {airspeed[i]:.1f} m/s "
                                 f"of airspeed at course {math.degrees(chi[i]):.0f}°, under {STALL_MARGIN:g} × the "
                                 f"stall speed of {name} in its {math.degrees(bank[i]):.1f}° bank ({floor[i]:.1f} m/s)")
    if airspeed.max() > vmax:
        j = int(np.argmax(airspeed))
        r.fail("aircraft.speed", f"a {vg:g} m/s ground-speed schedule in {w:g} m/s of wind needs {airspeed[j]:.1f} m/s "
                                 f"of airspeed at course {math.degrees(chi[j]):.0f}°, more than {name} holds level at "
                                 f"full throttle ({vmax:.1f} m/s)")
