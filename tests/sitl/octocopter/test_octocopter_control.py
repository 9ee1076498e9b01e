"""Closed loops by outcome: Q5's climb-and-yaw, the three attitude laws, the SITL-facing vehicle API."""

import math

import numpy as np
import pytest

from sitl.octocopter import sim, trajectories
from sitl.octocopter.params import DEFAULTS
from sitl.octocopter.vehicle import Octocopter

LAWS = ("geometric", "hierarchical", "passivity")


def test_q5_climb_while_yawing_is_tracked():
    r = sim.run(DEFAULTS, trajectories.climb_and_yaw(4.0, math.pi / 2, 20.0), 30.0, record_every=20)
    hold = sim.summary(r, after=20.0)
    assert hold["pos_err_max"] < 0.01 and hold["att_err_max"] < 0.01
    whole = sim.summary(r)
    assert whole["pos_err_max"] < 0.01 and whole["att_err_max"] < 0.01
    assert r["p"][-1] == pytest.approx([0.0, 0.0, -4.0], abs=1e-3)       # NED: 4 m up
    assert r["euler"][-1][2] == pytest.approx(math.pi / 2, abs=1e-3)
    # The thrust rose above and fell below the weight on the way (accelerate, then brake the climb).
    w = DEFAULTS.mass * 9.81
    assert r["f"].max() > w + 1e-3 and r["f"].min() < w - 1e-3


@pytest.mark.parametrize("law", LAWS)
def test_every_law_tracks_a_circle(law):
    r = sim.run(DEFAULTS, trajectories.circle(2.0, 1.2), 8.0, controller=law, record_every=20)
    s = sim.summary(r, after=4.0)
    assert s["pos_err_max"] < 0.01 and s["att_err_max"] < 0.01


def _sweep(law, deg):
    r = sim.run(DEFAULTS, trajectories.pitch_sweep(math.radians(deg)), 3.5, mode="attitude", controller=law,
                record_every=1)
    return sim.summary(r)


def test_rpy_laws_agree_with_geometric_away_from_the_singularity():
    s = {law: _sweep(law, 60) for law in LAWS}
    for law in LAWS:
        assert s[law]["att_err_max"] < 0.01
        assert s[law]["tau_max"] < 1.2 * s["geometric"]["tau_max"]


def test_through_pitch_90_only_the_geometric_law_stays_smooth():
    with np.errstate(all="ignore"):
        s = {law: _sweep(law, 120) for law in LAWS}
    g = s["geometric"]
    assert g["att_err_max"] < 0.03 and g["tau_max"] < 1.0
    # The RPY laws command torques orders of magnitude larger where the Euler angles fold over.
    assert s["hierarchical"]["tau_max"] > 100 * g["tau_max"]
    assert s["passivity"]["tau_max"] > 100 * g["tau_max"]


def _pointmass_velocity(u, cd, t):
    return np.asarray(u) / cd * (1 - math.exp(-cd * t))


def test_vehicle_follows_the_point_mass_model_in_the_mission_frame():
    # The guidance plans with v̇ = u − C_d v in the mission frame (z up); the octocopter must realise it,
    # up to the setpoint filter's and attitude loop's lag (≈ 0.1 s of u).
    cd, u = 0.1, np.array([1.0, -0.5, 0.8])
    v = Octocopter(DEFAULTS, drag=cd)
    v.reset([13.0, 12.0, 112.0], [0.0, 0.0, 0.0])
    for _ in range(150):
        v.step(u, 0.0, 0.02)
    assert np.allclose(v.velocity, _pointmass_velocity(u, cd, 3.0), atol=0.1 * np.abs(u).max() + 0.02)
    assert v.position[2] > 112.0 + 2.0   # z up: it climbed


def test_wind_is_estimated_and_fed_forward():
    cd, u, wind = 0.1, np.array([0.5, 0.0, 0.0]), np.array([0.6, -0.9, 0.0])
    runs = {}
    for ff in (False, True):
        v = Octocopter(DEFAULTS, drag=cd, feedforward=ff)
        v.reset([0.0, 0.0, 50.0], [0.0, 0.0, 0.0])
        for _ in range(200):
            v.step(u, 0.0, 0.02, wind_force_mission=wind)
        runs[ff] = v
    pm = _pointmass_velocity(u, cd, 4.0)
    assert np.allclose(runs[True].estimated_force_mission, wind, atol=0.02)
    assert np.allclose(runs[True].velocity, pm, atol=0.1)
    # Without feed-forward the wind adds its acceleration w/m to the command.
    drift = runs[False].velocity - pm
    assert np.allclose(drift[:2], wind[:2] / DEFAULTS.mass * (1 - math.exp(-cd * 4.0)) / cd, rtol=0.1)



def test_a_free_fall_command_keeps_a_thrust_direction():
    # accel_limit ≥ g would let the guidance ask for free fall (F = 0, no b3_d): the controller keeps
    # 10 % of the weight as upward thrust, so the vehicle falls at 0.9 g, level and controlled.
    v = Octocopter(DEFAULTS, drag=0.0)
    v.reset([0.0, 0.0, 100.0], [0.0, 0.0, 0.0])
    for _ in range(25):
        v.step(np.array([0.0, 0.0, -12.0]), 0.0, 0.02)
    v_half = v.velocity[2]
    for _ in range(25):
        v.step(np.array([0.0, 0.0, -12.0]), 0.0, 0.02)
    assert (v.velocity[2] - v_half) / 0.5 == pytest.approx(-0.9 * 9.81, rel=1e-3)
    assert np.allclose(v.attitude, np.eye(3), atol=1e-6)


def test_gyro_noise_near_pitch_90_shakes_the_passivity_law_only():
    from roost import rng

    s = {}
    for law in ("geometric", "passivity"):
        with np.errstate(all="ignore"):
            r = sim.run(DEFAULTS, trajectories.pitch_sweep(math.radians(89)), 3.5, mode="attitude", controller=law,
                        record_every=1, rng=rng.stream(1, "test.gyro"), gyro_noise=0.01)
        s[law] = sim.summary(r)
    assert s["geometric"]["att_err_max"] < 0.015
    # Q⁻ᵀ multiplies the noisy rate error by 1/cos θ ≈ 57 at 89°.
    assert s["passivity"]["tau_rms"] > 100 * s["geometric"]["tau_rms"]
