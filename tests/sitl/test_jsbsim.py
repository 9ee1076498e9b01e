"""The JSBSim aircraft (docs/jsbsim.md): its loiter, its path as a table, its pad, its scenario errors.

Flights are short (one loop or less) and flown once per session."""

import copy
import math
import subprocess

import numpy as np
import pytest
import yaml

jsbsim = pytest.importorskip("jsbsim")

from harness import scenarios
from roost import jsbsim_section, scenario
from sitl.jsbsim_aircraft import airframe
from sitl.jsbsim_aircraft import path as jpath
from sitl.jsbsim_aircraft.fdm import Airframe
from tests.support import SCENARIOS, roost_cmd

LOOP = 2 * math.pi * 500.0 / 24.0      # s, one loop of the calm loiter


def _raw(name="jsbsim_loiter"):
    return yaml.safe_load((SCENARIOS / f"{name}.yaml").read_text())


@pytest.fixture(scope="session")
def calm():
    scn = scenario.load(SCENARIOS / "jsbsim_loiter.yaml")
    return scn, jpath.fly(scn, scn.seed, duration=LOOP + 10.0)


@pytest.fixture(scope="session")
def windy():
    scn = scenario.load(SCENARIOS / "jsbsim_windy.yaml")
    return scn, jpath.fly(scn, scn.seed, duration=60.0, record_wind=True)


# --- the loiter ------------------------------------------------------------------------------------

def test_calm_loiter_holds_radius_altitude_and_speed(calm):
    """Bounds: radius within 0.5 m, altitude within 0.5 m, ground speed within 0.3 m/s of the airspeed
    over a whole loop from the trimmed start (measured: 0.12 m, 0.02 m, 0.01 m/s)."""
    scn, f = calm
    a, lo = scn.aircraft, f.loiter
    t = np.arange(0.0, LOOP, 0.05)
    p, v, _ = f.path.kinematics(t)
    radius = np.hypot(p[:, 0] - lo.cx, p[:, 1] - lo.cy)
    assert np.abs(radius - abs(a.radius)).max() < 0.5
    assert np.abs(p[:, 2] - a.z0).max() < 0.5
    assert np.abs(np.hypot(v[:, 0], v[:, 1]) - a.speed).max() < 0.3
    # It goes round, the right way: the course turns by one loop's 2π at the circle's rate.
    course = np.unwrap(np.arctan2(v[:, 1], v[:, 0]))
    assert course[-1] - course[0] == pytest.approx(2 * math.pi * (t[-1] / LOOP), abs=0.02)
    # Banked as a coordinated turn needs: tan φ = v² / (g R).
    roll = f.path.attitude(t)[:, 0]
    assert np.median(roll) == pytest.approx(math.atan(a.speed ** 2 / (9.80665 * a.radius)), abs=math.radians(0.3))


def test_starts_where_the_scenario_says(calm):
    scn, f = calm
    a = scn.aircraft
    p, v, _ = f.path.state_at(0.0)
    assert np.allclose(p, [a.x0, a.y0, a.z0], atol=0.05)
    assert math.atan2(v[1], v[0]) == pytest.approx(a.psi0, abs=1e-3)


def test_windy_loiter_stays_near_its_circle(windy):
    """Moderate turbulence over the 6 m/s wind: the gusts are there (σ ≥ 1 m/s) and the circle holds
    within 10 m, the altitude within 6 m (measured: gusts σ 1.9 m/s horizontal, 1.2 m/s vertical;
    5.7 m, 1.3 m)."""
    scn, f = windy
    lo = f.loiter
    gust = f.wind - scn.wind.mean
    assert gust[:, :2].std() > 1.0 and np.abs(f.wind.mean(0)[0] - 6.0) < 2.0
    t = np.arange(5.0, 60.0, 0.05)
    p, v, _ = f.path.kinematics(t)
    assert np.abs(np.hypot(p[:, 0] - lo.cx, p[:, 1] - lo.cy) - lo.radius).max() < 10.0
    assert np.abs(p[:, 2] - lo.altitude).max() < 6.0


def test_turbulence_is_seeded():
    scn = scenario.load(SCENARIOS / "jsbsim_windy.yaml")
    a, b, c = (jpath.fly(scn, s, duration=5.0).path for s in (3, 3, 4))
    t = np.linspace(0.0, 5.0, 101)
    assert np.array_equal(a.kinematics(t)[0], b.kinematics(t)[0])
    assert np.abs(a.kinematics(t)[0] - c.kinematics(t)[0]).max() > 1e-3


def test_path_is_cached_per_run():
    raw = _raw("jsbsim_windy")
    raw["history"].update(t_comms_loss=8.0, samples=5)
    raw["mission"]["t_battery_low"] = 9.0
    raw["sim"]["duration"] = 10.0
    short = scenario.parse(raw, "short.yaml")
    assert jpath.from_scenario(short, 5) is jpath.from_scenario(short, 5)
    assert jpath.from_scenario(short, 5) is not jpath.from_scenario(short, 6)


# --- the table -------------------------------------------------------------------------------------

def _fd(f, t, h=1e-4):
    return (f(t + h) - f(t - h)) / (2 * h)


def _inside(path, n, seed):
    """n random times at least 2 µs inside one table interval (finite differences within one cubic)."""
    k = np.random.default_rng(seed).integers(100, 6000, n)
    return (k + np.random.default_rng(seed + 1).uniform(0.01, 0.99, n)) * path.h


@pytest.mark.parametrize("which", ["calm", "windy"])
def test_velocity_and_acceleration_are_derivatives(which, request):
    """Velocity = d position/dt and acceleration = d velocity/dt (central differences, h = 1 µs, inside
    an interval), and across the table's knots position and velocity are continuous."""
    _, f = request.getfixturevalue(which)
    path = f.path
    t = _inside(path, 300, 1)
    p, v, acc = path.kinematics(t)
    assert np.abs(_fd(lambda s: path.kinematics(s)[0], t, 1e-6) - v).max() < 1e-6
    assert np.abs(_fd(lambda s: path.kinematics(s)[1], t, 1e-6) - acc).max() < 1e-5 * max(1.0, np.abs(acc).max())
    assert np.abs(_fd(path.attitude, t, 1e-6) - path.attitude_rates(t)).max() < 1e-7
    knots = np.arange(100, 200) * path.h
    for eps in (1e-9,):
        below, above = path.kinematics(knots - eps), path.kinematics(knots + eps)
        assert np.abs(below[0] - above[0]).max() < 1e-6 and np.abs(below[1] - above[1]).max() < 1e-6
    for ti, pi, vi, ai in zip(t[:20], p, v, acc):     # the scalar path agrees with the vector one
        ps, vs, as_ = path.state_at(ti)
        assert np.allclose(ps, pi, atol=1e-9) and np.allclose(vs, vi, atol=1e-9) and np.allclose(as_, ai, atol=1e-7)


def test_table_passes_through_the_fdm_samples(windy):
    _, f = windy
    k = np.arange(0, 5000, 37)
    t = k * f.path.h
    p, v, _ = f.path.kinematics(t)
    p2, v2, _ = f.path.kinematics(t + 0.5 * f.path.h)
    assert np.abs(p2 - p).max() < 0.5 * f.path.h * 40.0    # moves at most its speed between samples


@pytest.mark.parametrize("which", ["calm", "windy"])
def test_pad_velocity_is_the_derivative_of_the_pad(which, request):
    scn, f = request.getfixturevalue(which)
    off = scn.aircraft.pad_offset
    for t in _inside(f.path, 50, 2):
        pad, vel = f.path.pad_at(t, off)
        fd = (f.path.pad_at(t + 1e-6, off)[0] - f.path.pad_at(t - 1e-6, off)[0]) / 2e-6
        assert np.abs(fd - vel).max() < 1e-6
        p, v, _ = f.path.state_at(t)
        assert np.linalg.norm(pad - p) == pytest.approx(off, rel=1e-9)


def test_the_compiled_pads_are_their_source_run_as_python(windy):
    """The judge's per-period pads: the compiled kernel gives what its own source gives uncompiled."""
    scn, f = windy
    p = f.path
    ts = np.array(list(_inside(p, 200, 3)))
    got = p.pads_at(ts, scn.aircraft.pad_offset)
    want = np.empty_like(got)
    jpath._pads.py_func(p.t0, p.h, p.n, p._pos, p._att, ts, scn.aircraft.pad_offset, want)
    np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(np.r_[p.pad_at(ts[7], scn.aircraft.pad_offset)], got[7])


@pytest.mark.filterwarnings("ignore::PendingDeprecationWarning")    # jsbsim hands out numpy.matrix
def test_pad_rides_on_the_body_up_axis_of_jsbsim():
    """Against JSBSim's own rotation matrix and body rates: the pad is offset × (body up axis) and
    its velocity relative to the reference point is ω × r."""
    scn = scenario.load(SCENARIOS / "jsbsim_loiter.yaml")
    a = scn.aircraft
    frame = Airframe(a.jsbsim, scn.origin, np.zeros(3), 11)
    frame.start([a.x0, a.y0, a.z0], a.psi0, a.speed, math.radians(20.0))   # a steep bank, to see it
    for _ in range(30):
        frame.step()
    state, row = frame.read()
    path = jpath.TabulatedPath(0.0, 1.0, np.array([row[0:3]] * 2), np.zeros((2, 3)),
                               np.array([row[6:9]] * 2), np.array([row[9:12]] * 2))
    pad, vel = path.pad_at(0.0, 4.0)
    tl2b = np.asarray(frame.fdm.get_propagate().get_Tl2b())   # local NED → body
    up_ned = tl2b.T @ np.array([0.0, 0.0, -1.0])
    up = np.array([up_ned[0], up_ned[1], -up_ned[2]])
    assert np.allclose(pad - row[0:3], 4.0 * up, atol=1e-3)
    assert abs(state.roll) > math.radians(10)
    omega_ned = tl2b.T @ np.array([state.p, state.q, state.r])
    v_ned = np.cross(omega_ned, 4.0 * up_ned)            # in NED: the mission frame (z up) is left-handed
    assert np.allclose(vel, [v_ned[0], v_ned[1], -v_ned[2]], atol=1e-3)
    assert np.linalg.norm(vel) > 0.1


# --- scenario errors -------------------------------------------------------------------------------

def _error(raw) -> str:
    with pytest.raises(scenario.ScenarioError) as exc:
        scenarios.parse(raw, "x.yaml")
    text = str(exc.value)
    assert text.startswith("x.yaml: ") and "\n" not in text
    return text


def test_unknown_aircraft_lists_the_available_ones():
    raw = _raw()
    raw["aircraft"]["jsbsim"]["aircraft"] = "Spitfire"
    text = _error(raw)
    assert "aircraft.jsbsim.aircraft: unknown aircraft 'Spitfire'" in text
    assert all(n in text for n in ("J3Cub", "c172p", "737"))


@pytest.mark.parametrize("name,speed", [("c172p", 24.0), ("J3Cub", 18.0)])
def test_airspeed_below_stall(name, speed):
    raw = _raw()
    raw["aircraft"]["jsbsim"]["aircraft"] = name
    raw["aircraft"]["speed"] = speed
    assert f"aircraft.speed: airspeed under 1.2 × the stall speed of {name}" in _error(raw)


def test_loading_a_scenario_runs_no_flight_model(monkeypatch):
    """The loader names the airframe and checks its bank; only the commands' loader asks the model."""
    def no_model(name):
        raise AssertionError(f"a flight model of {name} was run")
    monkeypatch.setattr(airframe, "new_fdm", no_model)
    for name in ("jsbsim_loiter", "jsbsim_windy", "jsbsim_windy_scheduled"):
        assert scenario.load(SCENARIOS / f"{name}.yaml").aircraft.jsbsim is not None
    raw = _raw()
    raw["aircraft"]["jsbsim"]["aircraft"] = "c172p"
    raw["aircraft"]["speed"] = 24.0
    scenario.parse(raw, "x.yaml")                    # a stalling airframe passes the file's schema...
    airframe.stall_speed.cache_clear()
    with pytest.raises(scenario.ScenarioError, match="a flight model of c172p was run"):
        scenarios.parse(raw, "x.yaml")               # ...and the commands' loader measures it


def test_stall_speeds_from_the_models():
    # Light aircraft at 350 m: the J-3 Cub stalls near 16 m/s (31 kt), the Cessna 172 near 24 m/s (47 kt).
    assert airframe.stall_speed("J3Cub", 350.0, 250.0) == pytest.approx(16.1, abs=0.5)
    assert airframe.stall_speed("c172p", 350.0, 250.0) == pytest.approx(24.4, abs=0.8)


def test_radius_needing_too_much_bank():
    raw = _raw("jsbsim_windy")
    raw["aircraft"]["radius"] = -150.0
    text = _error(raw)
    assert "aircraft.radius: the loiter needs a 31.5° bank downwind" in text and "aircraft.jsbsim.max_bank" in text


@pytest.mark.parametrize("key,value,message", [
    ("turbulence", "gale", "aircraft.jsbsim.turbulence: must be one of none, light, moderate, severe"),
    ("max_bank", 75, "aircraft.jsbsim.max_bank: must be in (0, 60]"),
    ("autopilot", "px4", "aircraft.jsbsim.autopilot: unknown key"),
])
def test_bad_section_values(key, value, message):
    raw = _raw()
    raw["aircraft"]["jsbsim"][key] = value
    assert message in _error(raw)


def test_section_needs_model_jsbsim():
    raw = _raw()
    raw["aircraft"]["model"] = "orbit"
    assert "aircraft.jsbsim: only with aircraft.model jsbsim, got model 'orbit'" in _error(raw)


def test_package_missing(monkeypatch):
    monkeypatch.setitem(__import__("sys").modules, "jsbsim", None)    # import jsbsim → ImportError
    jsbsim_section.available.cache_clear()
    try:
        text = _error(_raw())
    finally:
        jsbsim_section.available.cache_clear()
    assert "aircraft.jsbsim: needs the jsbsim package (pip install jsbsim)" in text


def test_section_round_trips_through_to_dict():
    s = scenario.load(SCENARIOS / "jsbsim_windy.yaml")
    again = scenario.parse(yaml.safe_load(yaml.safe_dump(scenario.to_dict(s))), "again")
    assert again.aircraft == s.aircraft


def test_cli_bad_aircraft_is_one_line_and_exit_2(tmp_path):
    raw = copy.deepcopy(_raw())
    raw["aircraft"]["jsbsim"]["aircraft"] = "Spitfire"
    p = tmp_path / "x.yaml"
    p.write_text(yaml.safe_dump(raw))
    res = subprocess.run(roost_cmd() + ["history", str(p), "-o", str(tmp_path / "h.csv")],
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 2 and res.stderr.strip().count("\n") == 0
    assert "aircraft.jsbsim.aircraft: unknown aircraft 'Spitfire'" in res.stderr


# --- the scheduled loiter (hold: schedule) ---------------------------------------------------------

def _scheduled(turbulence="moderate", wind=True, **aircraft):
    raw = _raw("jsbsim_windy_scheduled")
    raw["aircraft"]["jsbsim"]["turbulence"] = turbulence
    raw["aircraft"].update(aircraft)
    if not wind:
        raw.pop("wind")
    return raw


def _fly_scheduled(raw, seed=1, duration=100.0):
    scn = scenario.parse(raw, "s.yaml")
    f = jpath.fly(scn, seed, duration=duration + 1.0)
    t = np.arange(0.0, duration, 0.05)
    return scn, f, t, [np.abs(e).max() for e in jpath.tracking_errors(scn, f, t)]


def test_scheduled_loiter_starts_on_schedule_and_holds_it_in_calm_air():
    """Calm air, one loop (95 s at 33 m/s): along-track, cross-track and altitude within 0.3 m of the
    circle model of the same keys, ground speed within 0.1 m/s of it (measured: 0.03, 0.06, 0.03 m,
    0.01 m/s); the start is the scheduled point at the scheduled ground speed."""
    scn, f, t, (along, cross, alt) = _fly_scheduled(_scheduled("none", wind=False), duration=95.0)
    a = scn.aircraft
    assert f.schedule is not None and f.schedule.ground_speed == a.speed
    assert along < 0.3 and cross < 0.3 and alt < 0.3
    p, v, _ = f.path.state_at(0.0)
    assert np.allclose(p, [a.x0, a.y0, a.z0], atol=0.05)
    assert math.hypot(v[0], v[1]) == pytest.approx(a.speed, abs=0.01)
    assert math.atan2(v[1], v[0]) == pytest.approx(a.psi0, abs=1e-3)
    speed = np.hypot(*f.path.kinematics(t)[1][:, :2].T)
    assert np.abs(speed - a.speed).max() < 0.1


def test_scheduled_loiter_in_steady_wind_varies_the_airspeed_not_the_ground_speed():
    """6 m/s, no turbulence: the airspeed spans V_g ± |w| (27…39 m/s) while the position stays within
    2 m along the track, 1 m across and 0.3 m in altitude of the schedule (measured 0.95, 0.53, 0.09 m)."""
    scn, f, t, (along, cross, alt) = _fly_scheduled(_scheduled("none"))
    assert along < 2.0 and cross < 1.0 and alt < 0.3
    k = np.round(t / f.path.h).astype(int)
    assert f.airspeed[k].min() < 28.0 and f.airspeed[k].max() > 38.0
    # the start is trimmed on course at the scheduled ground speed in the wind: crabbed, at |V_g t̂ − w|
    assert f.airspeed[0] == pytest.approx(math.hypot(33.0, 6.0), abs=0.05)


def test_scheduled_loiter_bounds_the_gusts_random_walk():
    """Moderate turbulence (seed 1, 120 s): the schedule keeps the aircraft within 40 m along the
    track, 8 m across, 3 m in altitude (measured 25.5, 3.0, 1.4 m); the airspeed hold, same seed and
    gusts, drifts 114 m along the track from its own ideal (the orbit model)."""
    _, _, _, (along, cross, alt) = _fly_scheduled(_scheduled("moderate"), duration=120.0)
    assert along < 40.0 and cross < 8.0 and alt < 3.0
    held = scenario.load(SCENARIOS / "jsbsim_windy.yaml")
    f = jpath.fly(held, 1, duration=121.0)
    drift = np.abs(jpath.tracking_errors(held, f, np.arange(0.0, 120.0, 0.05))[0]).max()
    assert drift > 80.0 and drift > 2 * along


def test_default_hold_is_the_airspeed_hold_bit_for_bit():
    raw = _raw("jsbsim_windy")
    raw["aircraft"]["jsbsim"]["hold"] = "airspeed"
    explicit = scenario.parse(raw, "e.yaml")
    default = scenario.load(SCENARIOS / "jsbsim_windy.yaml")
    assert explicit.aircraft == default.aircraft and "hold" not in scenario.to_dict(default)["aircraft"]["jsbsim"]
    t = np.linspace(0.0, 8.0, 97)
    a, b = (jpath.fly(s, 2, duration=8.0) for s in (explicit, default))
    assert a.schedule is None and np.array_equal(a.path.kinematics(t)[0], b.path.kinematics(t)[0])
    again = scenario.parse(yaml.safe_load(yaml.safe_dump(scenario.to_dict(
        scenario.load(SCENARIOS / "jsbsim_windy_scheduled.yaml")))), "again")
    assert again.aircraft.jsbsim.hold == "schedule"


def test_level_speed_is_measured_by_trimming():
    # The JSBSim J-3 Cub trims level up to 46.3 m/s at full throttle, 100 m above 250 m terrain.
    assert airframe.max_level_speed("J3Cub", 350.0, 250.0) == pytest.approx(46.3, abs=0.5)
    assert airframe.level_trim("J3Cub", 350.0, 250.0, 50.0) is None


@pytest.mark.parametrize("edit,message", [
    ({"speed": 24.0}, "aircraft.speed: a 24 m/s ground-speed schedule in 6 m/s of wind needs 18.0 m/s of airspeed "
                      "at course 0°, under 1.2 × the stall speed of J3Cub"),
    ({"speed": 42.0}, "aircraft.speed: a 42 m/s ground-speed schedule in 6 m/s of wind needs 48.0 m/s of airspeed "
                      "at course 180°, more than J3Cub holds level at full throttle (46.3 m/s)"),
    ({"radius": 200.0}, "aircraft.radius: the loiter needs a 29.5° bank on schedule"),
])
def test_schedule_the_airframe_cannot_fly(edit, message):
    text = _error(_scheduled(**edit))
    assert message in text, text


def test_bad_hold():
    raw = _scheduled()
    raw["aircraft"]["jsbsim"]["hold"] = "phase"
    assert "aircraft.jsbsim.hold: must be one of airspeed, schedule, got 'phase'" in _error(raw)


def test_the_estimators_schedule_model_predicts_the_scheduled_aircraft_where_auto_takes_the_orbit():
    """6 m/s, no turbulence, seed 1, scenario 1's history: the schedule model predicts the aircraft
    30 s after comms loss within 3 m and reads the wind from the crabbed heading within 0.5 m/s
    (measured 1.40 m, (5.82, −0.45) m/s); the automatic choice takes the orbit model, more than 5 m off
    (10.2 m; over 20 seeds, docs/jsbsim.md, 1.4 m against 10.0 m RMS)."""
    from guidance_service import loiter_fit
    from sitl import history
    scn = scenario.parse(_scheduled("none"), "s.yaml")
    t, Y = history.measurements(scn, 1)
    sigma = scn.history.noise_std.vector
    t_pred = scn.history.t_comms_loss + 30.0
    truth = jpath.from_scenario(scn, 1).kinematics([t_pred])[0][0]
    fit, _ = loiter_fit.estimate(t, Y, sigma, "schedule")
    auto, selection = loiter_fit.estimate(t, Y, sigma, "auto")
    assert np.hypot(*(fit.kinematics([t_pred])[0][0] - truth)[:2]) < 3.0
    assert np.abs(fit.wind - scn.wind.mean[:2]).max() < 0.5
    assert selection.chosen == "orbit"
    assert np.hypot(*(auto.kinematics([t_pred])[0][0] - truth)[:2]) > 5.0
