"""The landing mission flown by the octocopter, and the wind (sitl.wind).

Kept short (the octocopter's 1 kHz loop runs ~10–20× real time): the in-process landing uses a
shortened scenario 1 (comms loss at 40 s, landing at 45 s); the rest flies seconds, not minutes.
"""

import copy
import dataclasses
import math

import numpy as np
import pytest
import yaml

from harness import closedloop
from roost import rng, scenario
from roost.pointmass import PointMass
from roost.scenario import ScenarioError
from sitl import wind
from sitl.judge import LANDED, pad_track
from sitl.world import DroneWorld
from tests.support import SCENARIOS


def _raw(name="octocopter1"):
    return yaml.safe_load((SCENARIOS / f"{name}.yaml").read_text())


def _scn(raw, **wind_section):
    raw = copy.deepcopy(raw)
    if wind_section:
        raw["wind"] = wind_section
    return scenario.parse(raw, "test.yaml")


def _short(scn):
    # 40 s of history at scenario 1's noise predicts a 5 m miss; quieter broadcasts (as in
    # studies/octocopter_mission.py) bring it to the pad's scale, so the test is about the vehicle.
    quiet = scenario.NoiseStd(x=1.0, y=1.0, z=0.5, psi=0.01)
    return dataclasses.replace(
        scn, history=dataclasses.replace(scn.history, t_comms_loss=40.0, noise_std=quiet),
        mission=dataclasses.replace(scn.mission, t_battery_low=45.0),
        sim=dataclasses.replace(scn.sim, duration=120.0))


def test_octocopter_lands_in_process():
    scn = _short(scenario.load(SCENARIOS / "octocopter1.yaml"))
    result = closedloop.run(scn)
    v = result.verdict
    assert v.outcome == LANDED, v
    assert v.miss_distance <= scn.aircraft.pad_radius
    assert v.relative_speed <= scn.mission.max_touchdown_speed
    assert 45.0 < v.t < 90.0


def test_world_flies_the_octocopter_and_its_truth():
    scn = scenario.load(SCENARIOS / "octocopter1.yaml")
    w, pm = DroneWorld(scn), DroneWorld(scenario.load(SCENARIOS / "scenario1.yaml"))
    assert w.vehicle is not None and pm.vehicle is None
    assert np.array_equal(w.x, pm.x)                 # the same draw of the initial state
    for _ in range(25):                              # 0.5 s
        w.command(np.array([1.0, 0.0, 0.0]), w.t)
        w.advance()
    assert np.array_equal(w.x, np.concatenate([w.vehicle.position, w.vehicle.velocity]))
    assert w.t == pytest.approx(0.5)


def test_the_octocopter_world_stops_at_the_physics_step_its_verdict_falls_in():
    """The period's draws are taken at once, but the world still ends at the step of the contact."""
    scn = _short(scenario.load(SCENARIOS / "octocopter1.yaml"))
    w = DroneWorld(scn)
    pad = pad_track(w.judge.aircraft, np.zeros(1), w.judge.pad_offset)[0]
    w.x = np.concatenate([pad[:3] + [0.0, 0.0, 0.006], pad[3:] + [0.0, 0.0, -0.5]])
    w.vehicle.reset(w.x[:3], w.x[3:])
    w.command(np.zeros(3), 0.0)
    v = w.advance()
    h = w.physics_dt
    assert v is not None and v.t < w.control_dt        # within the first period, not at its end
    assert w.t == w.tick * h and w.t - h < v.t <= w.t and w.tick < w.substeps
    assert np.array_equal(w.x, w.vehicle.state_mission())


def test_octocopter_physics_rate_must_divide_the_inner_loop():
    raw = _raw()
    raw["sim"]["physics_rate_hz"] = 300              # 3.33 ms is no multiple of the 1 ms inner period
    raw["sim"]["control_rate_hz"] = 50
    with pytest.raises(ScenarioError, match=r"^test.yaml: sim.physics_rate_hz: must divide"):
        DroneWorld(scenario.parse(raw, "test.yaml"))


@pytest.mark.parametrize("section,message", [
    ({"mean": [1.0, 2.0]}, "wind.mean: must be a list of 3 numbers"),
    ({"mean": [50.0, 0.0, 0.0]}, "wind.mean[0]: must be within ±40 m/s, got 50.0"),
    ({"mean": [0, 0, 0], "gust_std": [1.0, -1.0, 0.0], "gust_tau": 2.0}, "wind.gust_std[1]: must be in [0, 20] m/s"),
    ({"mean": [0, 0, 0], "gust_std": [1.0, 1.0, 0.0]}, "wind.gust_tau: missing"),
    ({"mean": [0, 0, 0], "gust_std": [1.0, 1.0, 0.0], "gust_tau": 0.0}, "wind.gust_tau: must be > 0, got 0.0"),
    ({"mean": [0, 0, 0], "gusts": 3}, "wind.gusts: unknown key"),
    ({"gust_std": [0, 0, 0]}, "wind.mean: missing"),
])
def test_wind_errors_name_their_key(section, message):
    with pytest.raises(ScenarioError) as err:
        _scn(_raw(), **section)
    text = str(err.value)
    assert text.startswith("test.yaml: ") and message in text and "\n" not in text


def test_wind_section_round_trips_and_is_optional():
    scn = _scn(_raw(), mean=[8.0, -6.0, 0.0], gust_std=[2.0, 2.0, 0.5], gust_tau=3.0)
    again = scenario.parse(scenario.to_dict(scn), "again.yaml")
    assert np.array_equal(again.wind.mean, [8, -6, 0]) and again.wind.gust_tau == 3.0
    assert scenario.load(SCENARIOS / "scenario1.yaml").wind is None
    w = scenario.load(SCENARIOS / "octocopter_windy.yaml")
    assert w.wind is not None and w.drone.octocopter["wrench_feedforward"] is True
    assert scenario.load(SCENARIOS / "octocopter_windy_noff.yaml").drone.octocopter["wrench_feedforward"] is False


def test_wrench_feedforward_must_be_a_boolean():
    raw = _raw()
    raw["drone"]["octocopter"] = {"wrench_feedforward": "yes"}
    with pytest.raises(ScenarioError, match=r"drone.octocopter.wrench_feedforward: must be true or false, got 'yes'"):
        DroneWorld(scenario.parse(raw, "test.yaml"))


def test_gust_statistics_std_and_correlation_time():
    """Seeded simulation of the Gauss–Markov gust: stationary σ per axis and autocorrelation e^{−s/τ}."""
    section = scenario.Wind(mean=np.array([3.0, 0.0, 0.0]), gust_std=np.array([2.0, 1.0, 0.5]), gust_tau=1.5)
    field = wind.WindField(section, rng.stream(7, "wind"))
    h, n = 0.05, 120_000                                   # 6000 s = 4000 τ
    g = np.empty((n, 3))
    for k in range(n):
        g[k] = field.velocity
        field.advance(h)
    assert np.allclose(g.mean(axis=0), [3.0, 0.0, 0.0], atol=0.1)
    std = g.std(axis=0)
    assert np.allclose(std, [2.0, 1.0, 0.5], rtol=0.04), std
    d = (g - g.mean(axis=0))[:, 0]
    lag = int(round(section.gust_tau / h))                 # one correlation time
    rho = [float(np.dot(d[:-k], d[k:]) / np.dot(d, d)) for k in (1, lag)]
    assert rho[0] == pytest.approx(math.exp(-h / section.gust_tau), abs=0.01)
    assert rho[1] == pytest.approx(math.exp(-1.0), abs=0.04)
    # Correlation time read back from the lag-one correlation: τ = −h / ln ρ(h).
    assert -h / math.log(rho[0]) == pytest.approx(section.gust_tau, rel=0.1)


def test_gust_step_is_exact_for_any_step():
    """Two half steps have the law of one full step: mean φ g, variance σ²(1 − φ²)."""
    std, tau, g0 = np.array([2.0]), 1.0, np.array([1.5])
    r = np.random.default_rng(3)
    n1, n2 = r.standard_normal((2, 200_000, 1))
    half = wind.gust_step(wind.gust_step(g0, 0.25, std, tau, n1), 0.25, std, tau, n2)
    phi = math.exp(-0.5)
    assert half.mean() == pytest.approx(phi * 1.5, abs=0.01)
    assert half.var() == pytest.approx(4.0 * (1 - phi ** 2), rel=0.01)


def test_point_mass_drifts_with_the_wind():
    """v̇ = u − C_d (v − v_wind): with u = 0 the point mass ends up moving with the air."""
    raw = _raw("scenario1")
    raw["drone"]["accel_noise_density"] = 0.0
    w = DroneWorld(_scn(raw, mean=[8.0, -6.0, 1.0]))
    for _ in range(50 * 80):                               # 80 s = 8 drag time constants
        w.command(np.zeros(3), w.t)
        w.advance()
    assert np.allclose(w.x[3:], [8.0, -6.0, 1.0], atol=0.01)


def test_still_air_section_changes_no_point_mass_draw():
    raw = _raw("scenario1")
    a, b = DroneWorld(_scn(raw)), DroneWorld(_scn(raw, mean=[0.0, 0.0, 0.0]))
    for k in range(100):
        u = np.array([math.sin(k / 10), 0.3, 0.0])
        for w in (a, b):
            w.command(u, w.t)
            w.advance()
    assert np.allclose(a.x, b.x, rtol=0, atol=1e-12)


def _tracking_error(feedforward: bool, mean=(8.0, -6.0, 0.0), seconds=4.0):
    """(position error, velocity error, the observer's force estimate) after ``seconds`` of the
    octocopter in a constant wind, against the point-mass model the guidance believes
    (v̇ = u − C_d v, still air) flown with the same command from the same state."""
    raw = _raw()
    raw["drone"]["accel_noise_density"] = 0.0
    raw["drone"]["octocopter"] = {"wrench_feedforward": feedforward}
    w = DroneWorld(_scn(raw, mean=list(mean)))
    pm, x = PointMass(w.scn.drone.drag, 0.0), w.x.copy()
    u = np.array([1.0, 0.5, 0.0])
    for _ in range(int(seconds * 50)):
        w.command(u, w.t)
        w.advance()
        x = pm.step(x, u, w.control_dt)
    return (float(np.linalg.norm(w.x[:3] - x[:3])), float(np.linalg.norm(w.x[3:] - x[3:])),
            w.vehicle.estimated_force_mission)


def test_feedforward_cuts_the_tracking_error_in_constant_wind():
    lag, _, _ = _tracking_error(False, mean=(0.0, 0.0, 0.0))
    without, v_without, f_without = _tracking_error(False)
    with_ff, v_with, f_with = _tracking_error(True)
    # The observer sees the wind's force m·C_d·v_wind = 1.5 × 0.1 × (8, −6, 0) N with or without.
    for f in (f_without, f_with):
        assert np.allclose(f, [1.2, -0.9, 0.0], atol=0.01), f
    # Still air: only the setpoint filter and attitude loop lag (≈ 0.25 m after 4 s).
    assert lag < 0.3, lag
    # Without feed-forward the 1 m/s² of wind acts unopposed: ≈ ½·1·4² less drag = 6.9 m, 3.3 m/s.
    assert 6.5 < without < 7.5 and 3.0 < v_without < 3.5, (without, v_without)
    # With it only the observer's lag 1/c0 = 0.1 s of that acceleration is felt: 0.62 m, 0.13 m/s.
    assert with_ff < 0.12 * without and v_with < 0.05 * v_without, (with_ff, v_with)
    assert with_ff - lag < 0.5, (with_ff, lag)


def test_gear_height_is_validated_and_lifts_the_rotors_over_the_pad():
    raw = _raw()
    raw["drone"]["octocopter"] = {"gear_height": -0.1}
    with pytest.raises(ScenarioError, match=r"drone.octocopter.gear_height: must be in \[0.0, 2.0\], got -0.1"):
        DroneWorld(scenario.parse(raw, "test.yaml"))
    # A drone hovering 0.05 m above the true pad, rotors 0.1 m higher: the surface the vehicle is
    # given is 0.1 m below the pad, so the rotors are 0.15 m = 1.67 R above it.
    w = DroneWorld(scenario.load(SCENARIOS / "octocopter1.yaml"))
    seen = []
    w.vehicle.step = lambda *a, surface_height=None, **k: seen.append(surface_height)
    w.vehicle.state_mission = lambda: np.zeros(6)
    pad = pad_track(w.judge.aircraft, np.zeros(1), w.judge.pad_offset)[0]
    x = np.concatenate([pad[:3] + [0.0, 0.0, 0.05], np.zeros(3)])
    w._physics_step(x, pad, np.zeros(3), np.zeros(3))
    assert seen[-1] == pytest.approx(x[2] - 0.05 - 0.1)
    w._physics_step(x + [20.0, 0, 0, 0, 0, 0], pad, np.zeros(3), np.zeros(3))   # outside the 15 m footprint
    assert seen[-1] is None
