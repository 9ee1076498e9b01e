"""The drone's world and the judge (docs/problem.md): sensors, failsafe, and verdicts by construction."""

import numpy as np
import pytest

from roost import circle, scenario
from sitl import judge as J
from sitl.world import COMMAND_HOLD, DroneWorld
from tests.support import SCENARIOS


@pytest.fixture
def scn():
    return scenario.load(SCENARIOS / "scenario1.yaml")


def _over_pad(scn, t, offset, vel_rel):
    pos, vel, _ = circle.state_at(scn.aircraft.q, t)
    pos[2] += scn.aircraft.pad_offset
    return np.concatenate([pos + offset, vel + vel_rel])


@pytest.mark.parametrize("dx,vz,outcome,why", [
    (0.5, -0.5, J.LANDED, ""),
    (2.9, -0.9, J.LANDED, ""),
    (3.2, -0.5, J.MISSED, "off the pad"),
    (0.0, -1.5, J.MISSED, "too fast"),
])
def test_contact_verdicts(scn, dx, vz, outcome, why):
    judge = J.Judge.from_scenario(scn)
    t0, dt = 150.0, 0.005
    x0 = _over_pad(scn, t0, np.array([dx, 0.0, 0.001]), np.array([0.0, 0.0, vz]))
    x1 = _over_pad(scn, t0 + dt, np.array([dx, 0.0, 0.001 + vz * dt]), np.array([0.0, 0.0, vz]))
    v = judge.check(t0, x0, t0 + dt, x1)
    assert v is not None and v.outcome == outcome and v.reason == why
    assert v.miss_distance == pytest.approx(dx, abs=1e-4)   # chord of the pad's arc over one step
    assert v.relative_speed == pytest.approx(abs(vz), abs=1e-3)
    assert t0 < v.t < t0 + dt


def test_crossing_outside_the_footprint_is_no_contact(scn):
    judge = J.Judge.from_scenario(scn)
    x0 = _over_pad(scn, 150.0, np.array([20.0, 0, 0.001]), np.array([0, 0, -0.5]))
    x1 = _over_pad(scn, 150.005, np.array([20.0, 0, -0.001]), np.array([0, 0, -0.5]))
    assert judge.check(150.0, x0, 150.005, x1) is None


def test_sinking_under_the_surface_inside_the_footprint_is_a_miss(scn):
    judge = J.Judge.from_scenario(scn)
    x0 = _over_pad(scn, 150.0, np.array([5.0, 0, -10.0]), np.zeros(3))
    x1 = _over_pad(scn, 150.005, np.array([5.0, 0, -10.01]), np.zeros(3))
    v = judge.check(150.0, x0, 150.005, x1)
    assert v is not None and v.outcome == J.MISSED and "below" in v.reason


def test_gps_rate_and_noise_covariance(scn):
    w = DroneWorld(scn, seed=7)
    fixes, times = [], []
    for _ in range(5000):               # 100 s at 50 Hz, drone held still by zeroing its state
        w.x[:] = 0.0
        f = w.gps_fix()
        if f is not None:
            fixes.append(f)
            times.append(w.t)
        w.command(np.zeros(3), w.t)
        w.advance()
    times = np.array(times)
    assert len(times) == 1000 and np.allclose(np.diff(times), 0.1)
    cov = np.cov(np.array(fixes).T)
    assert np.allclose(cov, scn.drone.gps.noise_cov, atol=0.12)


def test_initial_state_is_drawn_from_the_prior(scn):
    draws = np.array([DroneWorld(scn, seed=s).x for s in range(1500)])
    assert np.allclose(draws.mean(0)[:3], scn.drone.position, atol=0.1)
    var = draws.var(0)
    assert np.allclose(var[:3], scn.drone.initial_cov.position, rtol=0.12)
    assert np.allclose(var[3:], scn.drone.initial_cov.velocity, rtol=0.12)


def test_failsafe_holds_then_brakes_to_hover(scn):
    w = DroneWorld(scn, seed=1)
    w.command(np.array([3.0, 0.0, 0.0]), 0.0)
    while w.t < COMMAND_HOLD - 1e-9:
        assert np.allclose(w.effective_command(), [3.0, 0, 0])
        w.advance()
    for _ in range(5):
        w.advance()
    assert w.failsafe
    v0 = np.linalg.norm(w.x[3:])
    for _ in range(50 * 10):
        w.advance()
    assert np.linalg.norm(w.x[3:]) < 0.01 * v0 + 0.05   # braked (e^{-10} of it, plus process noise)


def test_commands_are_clipped_to_the_accel_limit_and_garbage_ignored(scn):
    w = DroneWorld(scn, seed=1)
    w.command(np.array([30.0, 40.0, 0.0]), 0.0)
    assert np.linalg.norm(w.effective_command()) == pytest.approx(scn.drone.accel_limit)
    w.command(np.array([np.nan, 0, 0]), 0.0)
    assert np.linalg.norm(w.effective_command()) == pytest.approx(scn.drone.accel_limit)


def test_battery_event_fires_once_at_t_w(scn):
    w = DroneWorld(scn, seed=1)
    fired = []
    while w.t < 145.0:
        if w.battery_low_due():
            fired.append(w.t)
        w.command(np.zeros(3), w.t)
        w.advance()
    assert len(fired) == 1 and fired[0] == pytest.approx(scn.mission.t_battery_low)
