"""The JSBSim airframe as a flight model: loading it quietly, its stall speed, its level trims and its
fastest level speed, measured by JSBSim on the model's own aerodynamics, and the checks of a scenario's
loiter that need them (:func:`check`).

The scenario loader (roost/scenario.py, roost/jsbsim_section.py) validates the section and the loiter's
geometry without running a flight model; :func:`check` adds what only the airframe can say, and every
`roost` command that flies a scenario calls it (harness/scenarios.py).
"""

from __future__ import annotations

import functools
import math

import numpy as np

from roost.jsbsim_section import FT, STALL_MARGIN, JsbsimLoiter, package, schedule_needs, steady_bank
from roost.scenario import Scenario, ScenarioError


def quiet_package():
    """The jsbsim module with its banner and model notes silenced (the processes' stdout is their log)."""
    jsbsim = package()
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


def new_fdm(name: str):
    """A fresh FGFDMExec with aircraft ``name`` loaded, file output off."""
    jsbsim = quiet_package()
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




def check(scn: Scenario, source: str = "<memory>") -> None:
    """What the airframe of a ``model: jsbsim`` scenario cannot fly, as a ScenarioError naming the key:
    an airspeed under ``STALL_MARGIN`` × the stall speed in the loiter's steepest steady bank, or (hold
    schedule) an airspeed somewhere on the loop under that floor or above the fastest the airframe holds
    level at full throttle. Other scenarios pass untouched."""
    a = scn.aircraft
    if a.model != "jsbsim":
        return
    spec, alt = a.jsbsim, scn.origin.alt
    wind_mean = np.zeros(3) if scn.wind is None else scn.wind.mean
    w = math.hypot(float(wind_mean[0]), float(wind_mean[1]))

    def fail(key, msg):
        raise ScenarioError(f"{source}: {key}: {msg}")

    def measure(fn, what):
        try:
            return fn(spec.aircraft, alt + a.z0, alt)
        except Exception as exc:   # whatever JSBSim makes of a model that is no aeroplane (a ball, a bomb)
            fail("aircraft.jsbsim.aircraft",
                 f"{spec.aircraft}: {what}: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}")

    vs = measure(stall_speed, "no stall speed")
    if spec.hold == "schedule":
        _check_schedule(fail, spec, a.speed, w, wind_mean, a.radius, vs, measure(max_level_speed, "no level speed"))
        return
    bank = math.degrees(steady_bank(a.speed, w, a.radius))
    vs_bank = vs / math.sqrt(math.cos(math.radians(bank)))
    if a.speed < STALL_MARGIN * vs_bank:
        fail("aircraft.speed", f"airspeed under {STALL_MARGIN:g} × the stall speed of {spec.aircraft} "
                               f"({vs_bank:.1f} m/s in the loiter's {bank:.1f}° bank, {vs:.1f} m/s level), got {a.speed:g}")


def _check_schedule(fail, spec: JsbsimLoiter, vg: float, w: float, wind_mean, radius: float, vs: float,
                    vmax: float) -> None:
    name = spec.aircraft
    chi, airspeed, _crab, bank = schedule_needs(vg, wind_mean, radius)
    floor = STALL_MARGIN * vs / np.sqrt(np.cos(bank))
    i = int(np.argmin(airspeed - floor))
    if airspeed[i] < floor[i]:
        fail("aircraft.speed", f"a {vg:g} m/s ground-speed schedule in {w:g} m/s of wind needs {airspeed[i]:.1f} m/s "
                               f"of airspeed at course {math.degrees(chi[i]):.0f}°, under {STALL_MARGIN:g} × the "
                               f"stall speed of {name} in its {math.degrees(bank[i]):.1f}° bank ({floor[i]:.1f} m/s)")
    if airspeed.max() > vmax:
        j = int(np.argmax(airspeed))
        fail("aircraft.speed", f"a {vg:g} m/s ground-speed schedule in {w:g} m/s of wind needs {airspeed[j]:.1f} m/s "
                               f"of airspeed at course {math.degrees(chi[j]):.0f}°, more than {name} holds level at "
                               f"full throttle ({vmax:.1f} m/s)")
