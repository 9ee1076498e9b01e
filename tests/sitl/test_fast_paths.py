"""The per-control-period fast paths compute what the plain code computes: the circle's scalar and
compiled pads against roost.circle and a loiter's pads at many times against one by one (bit for
bit), a period of wind against its steps one by one, the compiled point-mass propagation against the
matrix products of its Φ, Γ and noise factor (to rounding), and a world's compiled period (one
propagation, one judge scan, the noise drawn once per period) against the plain step-by-step flight
judged step by step by a fresh judge."""

import numpy as np
import pytest

from roost import circle, scenario
from roost.pointmass import PointMass, _step_matrices
from sitl import wind
from sitl.aircraft_path import CirclePath, from_scenario
from sitl.judge import Judge
from sitl.world import DroneWorld
from tests.support import SCENARIOS


def test_circle_path_equals_roost_circle_bit_for_bit():
    rng = np.random.default_rng(3)
    for q in ([500.0, 0.0, 100.0, 1.5707963, 24.0, 500.0], [-900.0, 40.0, 300.0, 0.3, 31.0, -250.0]):
        path = CirclePath(q)
        ts = rng.uniform(0, 400, 50)
        pads = path.pads_at(ts, 4.0)
        for t, row in zip(ts, pads):
            for a, b in zip(path.state_at(t), circle.state_at(np.array(q), t)):
                assert np.array_equal(a, b)
            pos, vel, _ = circle.state_at(np.array(q), t)
            pad, pad_vel = path.pad_at(t, 4.0)
            assert np.array_equal(pad, pos + [0, 0, 4.0]) and np.array_equal(pad_vel, vel)
            assert np.array_equal(row, np.r_[pad, pad_vel])


def test_loiter_pads_at_many_times_are_pad_at_one_by_one_bit_for_bit():
    for name in ("wind_orbit", "wind_drift"):
        path = from_scenario(scenario.load(SCENARIOS / f"{name}.yaml"), 3)
        ts = np.r_[np.sort(np.random.default_rng(1).uniform(0, 300, 400)), 59.995, 60.0, 60.005]  # across a chunk
        for t, row in zip(ts, path.pads_at(ts, 4.0)):
            assert np.array_equal(row, np.r_[path.pad_at(t, 4.0)])


def test_a_loiter_table_on_floats_is_its_rows_as_arrays_bit_for_bit():
    path = from_scenario(scenario.load(SCENARIOS / "wind_orbit.yaml"), 3)._path
    table = path._table
    for t in np.random.default_rng(2).uniform(0, 300, 200):
        j = int(np.floor(t / table.chunk))
        u = (t - j * table.chunk) / table.h
        k = min(int(u), table._per - 1)
        s = u - k
        c0, c1, c2, c3 = table._coefficients(j)[k]
        y = c0 + s * (c1 + s * (c2 + s * c3))
        acc = (c1[3:] + s * (2.0 * c2[3:] + 3.0 * s * c3[3:])) / table.h
        for got, want in zip(table.state_at(t), (y[:3], y[3:], acc)):
            assert np.array_equal(got, want)


def test_the_gust_step_is_its_formula_bit_for_bit():
    rng = np.random.default_rng(6)
    g, std, n = rng.normal(0, 2, 3), np.array([2.1, 2.1, 1.5]), rng.standard_normal(3)
    phi = np.exp(-0.005 / 10.0)
    assert np.array_equal(wind.gust_step(g, 0.005, std, 10.0, n), phi * g + std * np.sqrt(1.0 - phi * phi) * n)


def test_a_period_of_wind_is_its_steps_one_by_one_bit_for_bit():
    scn = scenario.load(SCENARIOS / "wind_orbit.yaml")
    a = wind.WindField(scn.wind, np.random.default_rng(9))
    b = wind.WindField(scn.wind, np.random.default_rng(9))
    for _ in range(5):
        rows = a.steps(0.005, 4)
        for row in rows:
            assert np.array_equal(row, b.velocity)
            b.advance(0.005)
    assert np.array_equal(a.gust, b.gust)


def _plain_step(model, x, u, dt, noise):
    phi, gamma, chol = _step_matrices(model.drag, model.accel_noise_density, dt)
    return phi @ x + gamma @ u + chol @ noise


def test_propagation_is_the_matrix_step_to_rounding():
    rng = np.random.default_rng(8)
    model = PointMass(0.35, 0.4)
    x = rng.normal(0, 50, 6)
    us, noise = rng.normal(0, 3, (7, 3)), rng.standard_normal((7, 6))
    xs = model.propagate(x, us, 0.005, noise)
    want = [x]
    for u, n in zip(us, noise):
        want.append(_plain_step(model, want[-1], u, 0.005, n))
    np.testing.assert_allclose(xs, want, rtol=1e-14, atol=1e-12)
    # one row of u is held over every step; without noise the noise term is left out
    held = model.propagate(x, us[0], 0.005, None, 3)
    phi, gamma, _ = _step_matrices(0.35, 0.4, 0.005)
    np.testing.assert_allclose(held[3], phi @ (phi @ (phi @ x + gamma @ us[0]) + gamma @ us[0]) + gamma @ us[0],
                               rtol=1e-14, atol=1e-12)
    np.testing.assert_array_equal(model.step(x, us[0], 0.005), held[1])
    for bad_u, bad_noise in ((us[:2], None), (us[0], noise[:2])):   # rows the kernel would read past
        with pytest.raises(ValueError, match="propagate: 4 steps"):
            model.propagate(x, bad_u, 0.005, bad_noise, 4)
    np.testing.assert_array_equal(PointMass(0.35, 0.0).step(x, us[0], 0.005, noise[0]), held[1])


def _plain_check(judge, t0, x0, t1, x1):
    """A fresh judge of one step."""
    return Judge(judge.aircraft, judge.pad_offset, judge.pad_radius, judge.footprint_radius,
                 judge.max_touchdown_speed).check(t0, x0, t1, x1)


def test_world_flight_is_the_plain_step_by_step_flight():
    """A sink through the pad's surface: the world's compiled periods equal plain matrix steps (to
    rounding) judged step by step, and the period-wise noise equals step-wise draws from the same stream."""
    scn = scenario.load(SCENARIOS / "scenario1.yaml")
    world = DroneWorld(scn, 5)
    pos, vel = world.judge.aircraft.pad_at(0.0, world.judge.pad_offset)
    world.x = np.concatenate([pos + [0.3, 0.0, 2.0], vel])
    process = np.random.Generator(type(world._process.bit_generator)())
    process.bit_generator.state = world._process.bit_generator.state
    x, t, k = world.x.copy(), 0.0, 0
    verdict = None
    while verdict is None and world.t < 10.0:
        u = np.array([0.0, 0.0, -0.4]) + circle.state_at(scn.aircraft.q, world.t)[2]
        world.command(u, world.t)
        uu = world.effective_command()
        for _ in range(world.substeps):                  # the plain flight, beside the world's
            k += 1
            t1 = k * world.physics_dt                    # as the world counts time
            x1 = _plain_step(world.model, x, uu, world.physics_dt, process.standard_normal(6))
            plain = _plain_check(world.judge, t, x, t1, x1)
            x, t = x1, t1
            if plain is not None:
                break
        verdict = world.advance()
        assert world.t == t
        np.testing.assert_allclose(world.x, x, rtol=1e-13, atol=1e-10)
        assert (verdict is None) == (plain is None)
    assert verdict is not None and verdict.miss_distance is not None      # it came to contact
    assert verdict.outcome == plain.outcome and verdict.reason == plain.reason
    assert abs(verdict.t - plain.t) < 1e-9 and abs(verdict.miss_distance - plain.miss_distance) < 1e-9


def test_a_scan_judges_every_step_of_a_period():
    """Judge.scan over a period finds the step a fresh one-step judge finds, whatever its position,
    including a crossing outside the footprint (no verdict) before one inside it."""
    scn = scenario.load(SCENARIOS / "scenario1.yaml")
    judge = DroneWorld(scn, 1).judge
    ts = 100.0 + 0.005 * np.arange(6)
    pads = np.array([np.r_[judge.aircraft.pad_at(t, judge.pad_offset)] for t in ts])
    heights = np.array([0.3, -0.2, 0.4, 0.1, -0.1, -0.3])    # crossings in steps 0 and 3
    offsets = np.zeros((6, 3))
    offsets[:2, 0] = 50.0                                     # the first crossing is far outside
    xs = pads.copy()
    xs[:, :3] += offsets
    xs[:, 2] += heights
    k, v = judge.scan(ts, xs)
    want = [_plain_check(judge, ts[i], xs[i], ts[i + 1], xs[i + 1]) for i in range(5)]
    assert [w is not None for w in want] == [False, False, False, True, False]
    assert k == 3 and v == want[3] and v.outcome == "landed"
    assert judge.scan(ts[:4], xs[:4]) == (-1, None)
