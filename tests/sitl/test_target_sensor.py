"""The relative sensor of the pad against its declared model, by seeded Monte Carlo: detection rate,
noise σ, the field of view and range limits, the outlier rate, the beacon's noise, the pad's tilt,
the latency; and the frames and streams it adds leave everything else as it was."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy import stats

from roost import scenario, target
from roost.scenario import TargetSensor as Spec
from sitl import target_sensor as ts
from sitl.world import DroneWorld
from tests.support import SCENARIOS

UP = np.array([0.0, 0.0, -1.0])     # a level pad's normal, NED
Q_LEVEL = np.array([1.0, 0.0, 0.0, 0.0])
CAMERA = Spec(kind="camera", rate_hz=50.0, latency=0.0)
ALPHA = 1e-4                        # each statistical check's false-alarm rate


def _frames(spec: Spec, r_ned, n: int, seed: int = 7, normal=UP, omega: float = 0.0) -> list:
    """n measurement slots at 50 Hz (one per tick) of a fixed geometry."""
    s = ts.TargetSensor(spec, seed, 50)
    out = []
    for k in range(n):
        s.tick(k, k / 50.0, r_ned, Q_LEVEL, omega, normal)
        out += s.arrivals(k)
    return out


def _rate_ok(hits: int, n: int, p: float) -> bool:
    return stats.binomtest(hits, n, p).pvalue > ALPHA


def test_detection_rate_is_the_declared_law():
    r = np.array([3.0, -2.0, 12.0])
    p = ts.detection_probability(CAMERA, r, UP)
    rho, theta = np.linalg.norm(r), math.acos(r[2] / np.linalg.norm(r))
    assert p == pytest.approx(0.9 * (1 - (rho / 30.0) ** 2) * (1 - (theta / math.radians(30.0)) ** 2)
                            * math.cos(theta))   # a level pad seen off-axis is foreshortened: γ = θ
    n = 20000
    hits = len(_frames(CAMERA, r, n))
    assert _rate_ok(hits, n, p), (hits / n, p)


def test_camera_noise_sigma_is_the_ardupilot_model():
    r = np.array([1.0, 0.5, 20.0])
    omega = 0.4
    frames = _frames(replace(CAMERA, detection_probability=1.0, max_range=60.0), r, 6000, omega=omega)
    err = np.array([f.r_ned for f in frames]) - r
    sigma = target.camera_sigma(20.0, omega, 1.0)
    assert sigma == pytest.approx(20.0 * (0.01 + 0.01 * 0.4) + 0.02)
    n = len(err)
    lo, hi = stats.chi2.ppf([ALPHA / 2, 1 - ALPHA / 2], n - 1) / (n - 1)
    for axis in range(3):
        ratio = err[:, axis].var(ddof=1) / sigma ** 2
        assert lo < ratio < hi, (axis, ratio)
    assert abs(err.mean(axis=0)).max() < 4 * sigma / math.sqrt(n)


def test_noise_scale_multiplies_sigma():
    r = np.array([0.0, 0.0, 10.0])
    base = _frames(replace(CAMERA, detection_probability=1.0), r, 3000)
    tripled = _frames(replace(CAMERA, detection_probability=1.0, noise_scale=3.0), r, 3000)
    s1 = np.std([f.r_ned - r for f in base])
    s3 = np.std([f.r_ned - r for f in tripled])
    assert s3 / s1 == pytest.approx(3.0, rel=1e-9)   # the same normals, scaled


def test_field_of_view_and_range_limits():
    half = math.radians(CAMERA.fov / 2)
    for angle, seen in ((half - 1e-3, True), (half + 1e-3, False)):
        r = 10.0 * np.array([math.sin(angle), 0.0, math.cos(angle)])
        assert (ts.detection_probability(CAMERA, r, UP) > 0) == seen
    for rho, seen in ((0.4, False), (0.6, True), (29.9, True), (30.1, False)):
        assert (ts.detection_probability(CAMERA, np.array([0.0, 0.0, rho]), UP) > 0) == seen
    # the pad above the drone is never in a downward camera's view
    assert ts.detection_probability(CAMERA, np.array([0.0, 0.0, -5.0]), UP) == 0.0
    assert _frames(CAMERA, np.array([0.0, 20.0, 5.0]), 500) == []


def test_outliers_arrive_at_their_rate_uniform_in_the_field_of_view():
    spec = replace(CAMERA, outlier_rate=10.0)            # 0.2 per 50 Hz slot
    n = 10000
    frames = _frames(spec, np.array([0.0, 0.0, -10.0]), n)   # the pad out of view: every frame is false
    assert all(f.outlier for f in frames)
    assert _rate_ok(len(frames), n, 10.0 / 50.0), len(frames) / n
    r = np.array([f.r_ned for f in frames])
    rho = np.linalg.norm(r, axis=1)
    cos_t = r[:, 2] / rho
    assert rho.min() >= spec.min_range and rho.max() <= spec.max_range
    assert cos_t.min() >= math.cos(math.radians(spec.fov / 2)) - 1e-12
    # uniform in solid angle: cos θ uniform on [cos θ_max, 1]; uniform in range
    c0 = math.cos(math.radians(spec.fov / 2))
    assert stats.kstest((cos_t - c0) / (1 - c0), "uniform").pvalue > ALPHA
    assert stats.kstest((rho - spec.min_range) / (spec.max_range - spec.min_range), "uniform").pvalue > ALPHA


def test_beacon_range_and_bearing_noise():
    spec = Spec(kind="beacon", rate_hz=50.0, latency=0.0, detection_probability=1.0, max_range=5000.0,
                range_std=0.5, bearing_std=0.01)
    r = np.array([60.0, -30.0, 40.0])
    frames = _frames(spec, r, 6000)
    assert len(frames) > 5990 and not any(f.outlier for f in frames)
    sph = np.array([target.spherical(f.r_ned) for f in frames]) - np.array(target.spherical(r))
    n = len(sph)
    lo, hi = stats.chi2.ppf([ALPHA / 2, 1 - ALPHA / 2], n - 1) / (n - 1)
    for col, sigma in ((0, 0.5), (1, 0.01), (2, 0.01)):
        assert lo < sph[:, col].var(ddof=1) / sigma ** 2 < hi, col
    # the declared Cartesian covariance (first order) is the errors' covariance
    err = np.array([f.r_ned for f in frames]) - r
    emp = np.cov(err.T)
    declared = target.beacon_cov_ned(r, 0.5, 0.01)
    nees = np.einsum("ni,ij,nj->n", err, np.linalg.inv(declared), err).mean()
    assert stats.chi2.ppf(ALPHA / 2, 3 * n) / n < nees < stats.chi2.ppf(1 - ALPHA / 2, 3 * n) / n
    assert np.allclose(emp, declared, rtol=0.1, atol=0.02)
    # omnidirectional: seen above and to the side as well, never past max_range
    assert ts.detection_probability(spec, np.array([0.0, 0.0, -50.0]), UP) > 0
    assert ts.detection_probability(spec, np.array([5001.0, 0.0, 0.0]), UP) == 0


def test_the_pad_tilted_by_the_bank_is_seen_less_and_edge_on_not_at_all():
    r = np.array([0.0, 0.0, 10.0])
    bank = math.radians(30.0)
    tilted = ts.pad_normal(bank, 0.0, 0.0)
    assert tilted @ UP == pytest.approx(math.cos(bank))
    p_level = ts.detection_probability(CAMERA, r, UP)
    p_tilt = ts.detection_probability(CAMERA, r, tilted)
    assert p_tilt == pytest.approx(p_level * math.cos(bank))
    n = 20000
    assert _rate_ok(len(_frames(CAMERA, r, n, normal=tilted)), n, p_tilt)
    edge_on = ts.pad_normal(math.radians(85.0), 0.0, 0.0)
    assert ts.detection_probability(CAMERA, r, edge_on) == 0.0


@pytest.mark.parametrize("rate, latency", [(25.0, 0.05), (20.0, 0.15), (50.0, 0.0), (7.0, 0.031)])
def test_latency_and_schedule(rate, latency):
    spec = replace(CAMERA, rate_hz=rate, latency=latency, detection_probability=1.0, max_range=5000.0)
    s = ts.TargetSensor(spec, 3, 50)
    gen = ts.arrival_ticks(spec, 50)
    arrivals = set()
    while len(arrivals) < 600:
        arrivals.add(next(gen))
    seen = []
    for k in range(500):
        s.tick(k, k / 50.0, np.array([0.0, 0.0, 5.0]), Q_LEVEL, 0.0, UP)
        for f in s.arrivals(k):
            seen.append((round(f.t * 50), k))
            assert k in arrivals                        # the lockstep knew this tick ahead
    measured = [m for m, _ in seen]
    # each slot j / rate is measured at the first tick at or after it, and arrives ⌈latency · 50⌉ ticks on
    schedule = [math.ceil(j * 50 / rate - 1e-9) for j in range(1000)]
    assert set(measured) <= set(schedule) and len(measured) >= 0.99 * sum(m < 500 - latency * 50 for m in schedule)
    assert all(a - m == math.ceil(latency * 50 - 1e-9) for m, a in seen)
    assert len(seen) > 0.8 * rate * 9.0


def test_streams_are_named_and_the_world_flies_the_same_with_the_sensor():
    """The sensor draws from its own streams: the world's truth is the same with and without it, and
    the same seed gives the same frames (outliers on, so there are frames far from the pad too)."""
    scn = scenario.load(SCENARIOS / "scenario2_camera.yaml")
    scn = replace(scn, drone=replace(scn.drone, target_sensor=replace(scn.drone.target_sensor, outlier_rate=5.0)))
    bare = replace(scn, drone=replace(scn.drone, target_sensor=None))

    def fly(world, n=300):
        frames = []
        for _ in range(n):
            world.gps_fix()
            frames += world.target_frames()
            world.command(np.array([0.3, -0.2, 0.1]))
            world.advance()
        return frames

    a, b = DroneWorld(scn, 5), DroneWorld(bare, 5)
    first = fly(a)
    assert fly(b) == [] and np.array_equal(a.x, b.x) and a.t == b.t
    assert a.target_sensor.slots == 150 and len(first) == a.target_sensor.outliers > 10
    again = DroneWorld(scn, 5)
    replay = fly(again)
    assert [(f.t, f.r_ned.tolist(), f.arrival_tick) for f in replay] == \
           [(f.t, f.r_ned.tolist(), f.arrival_tick) for f in first]
    other = fly(DroneWorld(scn, 6))
    assert [f.r_ned.tolist() for f in other] != [f.r_ned.tolist() for f in first]


def test_scenario1_without_the_section_flies_as_before():
    """Measured on the main branch before the sensor existed (.venv/bin/python, closedloop.run of
    scenario1, seed 1): the same verdict to the last digit."""
    from harness import closedloop
    v = closedloop.run(scenario.load(SCENARIOS / "scenario1.yaml")).verdict
    assert (v.outcome, v.miss_distance, v.t) == ("landed", 1.6752986197738875, 160.67669545118324)


@pytest.mark.parametrize("section, message", [
    ({"kind": "beacon", "fov": 40.0}, "drone.target_sensor.fov: only with kind camera, got kind 'beacon'"),
    ({"range_std": 1.0}, "drone.target_sensor.range_std: only with kind beacon, got kind 'camera'"),
    ({"max_range": 0.4}, "drone.target_sensor.max_range: must be > drone.target_sensor.min_range (0.5), got 0.4"),
    ({"rate_hz": 60.0}, "drone.target_sensor.rate_hz: must be in (0, sim.control_rate_hz], got 60.0"),
    ({"outlier_rate": 30.0}, "drone.target_sensor.outlier_rate: must be in [0, rate_hz] (25), got 30"),
    ({"noise_scale": 0}, "drone.target_sensor.noise_scale: must be in (0, 100], got 0"),
    ({"kind": "lidar"}, "drone.target_sensor.kind: must be one of camera, beacon, got 'lidar'"),
    ({"fps": 30}, "drone.target_sensor.fps: unknown key"),
])
def test_the_section_refuses_bad_keys_with_one_line(section, message):
    raw = scenario.read_raw(SCENARIOS / "scenario2.yaml")
    raw["drone"]["target_sensor"] = section
    with pytest.raises(scenario.ScenarioError) as e:
        scenario.parse(raw, "x.yaml")
    assert str(e.value) == f"x.yaml: {message}"


@pytest.mark.parametrize("section", [{"kind": "camera", "fov": 30.0}, {"kind": "beacon", "range_std": 0.3}])
def test_the_section_survives_the_run_directory_round_trip(section):
    raw = scenario.read_raw(SCENARIOS / "scenario2.yaml")
    raw["drone"]["target_sensor"] = section
    scn = scenario.parse(raw)
    again = scenario.parse(scenario.to_dict(scn))
    assert again.drone.target_sensor == scn.drone.target_sensor


def test_the_lockstep_schedule_flags_every_tick_a_frame_arrives_at():
    """FrameSchedule replays the outlier draws: with the pad out of reach it flags exactly the ticks the
    false detections arrive at; with it in reach, every slot's arrival tick."""
    spec = replace(CAMERA, rate_hz=25.0, latency=0.05, outlier_rate=3.0)
    sensor = ts.TargetSensor(spec, 11, 50)
    arrived = set()
    for k in range(2000):
        sensor.tick(k, k / 50.0, np.array([0.0, 0.0, -10.0]), Q_LEVEL, 0.0, UP)   # out of view: only outliers
        arrived |= {k for _f in sensor.arrivals(k)}
    far = ts.FrameSchedule(spec, 11, 50, lambda _m: False)
    assert {k for k in range(2000) if far.may_arrive(k)} == arrived and len(arrived) > 100
    near = ts.FrameSchedule(spec, 11, 50, lambda _m: True)
    gen = ts.arrival_ticks(spec, 50)
    expected = set()
    while len(expected) < 1000:
        expected.add(next(gen))
    assert {k for k in range(2000) if near.may_arrive(k)} == {k for k in expected if k < 2000}
