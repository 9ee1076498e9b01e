"""Allocation matrix against the octocopter problem's τ expressions, and the saturation-aware inverse."""

import math

import numpy as np
import pytest

from sitl.octocopter import allocation
from sitl.octocopter.params import DEFAULTS

S45 = math.sin(math.radians(45))


def _source_001(T, Q, l):
    """The octocopter problem, Q1: the torques written out rotor by rotor (T, Q indexed 1..8 as T[0..7])."""
    T1, T2, T3, T4, T5, T6, T7, T8 = T
    Q1, Q2, Q3, Q4, Q5, Q6, Q7, Q8 = Q
    tx = l * (-S45 * T2 - T3 - S45 * T4 + S45 * T6 + T7 + S45 * T8)
    ty = l * (T1 + S45 * T2 - S45 * T4 - T5 - S45 * T6 + S45 * T8)
    tz = -Q1 + Q2 - Q3 + Q4 - Q5 + Q6 - Q7 + Q8
    return np.array([sum(T), tx, ty, tz])


def test_default_matrix_is_source_001():
    p = DEFAULTS
    A = allocation.matrix(allocation.rotor_table("plus", p.arm_length), p.thrust_coefficient, p.torque_coefficient)
    assert A.shape == (4, 8)
    assert np.allclose(A[0], p.thrust_coefficient)  # the row the source garbles
    gen = np.random.default_rng(7)
    for _ in range(20):
        w2 = gen.uniform(1e4, 1e6, 8)
        expect = _source_001(p.thrust_coefficient * w2, p.torque_coefficient * w2, p.arm_length)
        assert np.allclose(A @ w2, expect, rtol=1e-12, atol=1e-15)


def test_x_frame_turns_the_arms_by_half_a_spacing():
    t = allocation.rotor_table("x", 0.3)
    assert np.allclose(np.degrees(t.angle), 22.5 + 45 * np.arange(8))
    A = allocation.matrix(t, 1.0, 0.1)
    assert np.linalg.matrix_rank(A) == 4
    # Hover at equal speeds makes no torque in either frame.
    assert np.allclose(A[1:] @ np.ones(8), 0.0, atol=1e-12)


def _alloc(frame="plus"):
    p = DEFAULTS
    return allocation.Allocator.build(allocation.rotor_table(frame, p.arm_length), p.thrust_coefficient,
                                      p.torque_coefficient, p.omega_min, p.omega_max)


@pytest.mark.parametrize("frame", ["plus", "x"])
def test_inverse_round_trip_within_limits(frame):
    al = _alloc(frame)
    gen = np.random.default_rng(3)
    for _ in range(50):
        w = np.array([gen.uniform(8, 22), *gen.uniform(-0.4, 0.4, 2), gen.uniform(-0.05, 0.05)])
        w2 = al.speeds_squared(w)
        assert np.all(w2 >= al.lo - 1e-9) and np.all(w2 <= al.hi + 1e-9)
        assert np.allclose(al.A @ w2, w, rtol=1e-10, atol=1e-10)


def test_saturation_keeps_thrust_before_yaw():
    al = _alloc()
    hover = 1.5 * 9.81
    w2 = al.speeds_squared([hover, 0.0, 0.0, 5.0])  # far more yaw than the rotors can give
    got = al.A @ w2
    assert got[0] == pytest.approx(hover, rel=1e-12)
    assert abs(got[1]) < 1e-9 and abs(got[2]) < 1e-9
    assert 0 < got[3] < 5.0
    assert np.all(w2 >= al.lo - 1e-9) and np.all(w2 <= al.hi + 1e-9)
    # The yaw it does give is the most the limits allow on this thrust: some rotor sits on a limit.
    assert np.isclose(w2.min(), al.lo) or np.isclose(w2.max(), al.hi)


def test_saturation_keeps_thrust_then_roll_pitch_then_yaw():
    al = _alloc()
    w2 = al.speeds_squared([20.0, 10.0, -10.0, 1.0])
    got = al.A @ w2
    assert got[0] == pytest.approx(20.0, rel=1e-12)
    # Roll/pitch scaled together (direction kept), yaw gets nothing once roll/pitch saturate.
    assert got[1] / got[2] == pytest.approx(-1.0, rel=1e-9)
    assert abs(got[3]) < 1e-12


def test_unreachable_thrust_is_clipped_to_the_limit():
    al = _alloc()
    w2 = al.speeds_squared([1000.0, 0, 0, 0])
    assert np.allclose(w2, al.hi)
    w2 = al.speeds_squared([-5.0, 0, 0, 0])
    assert np.allclose(w2, al.lo)
