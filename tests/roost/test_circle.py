"""The circle model (P1a): closed form against the ODE, Jacobian against finite differences."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from roost import circle

CASES = [
    np.array([500.0, 0.0, 100.0, math.pi / 2, 24.0, 500.0]),     # scenario truth, right turn
    np.array([-120.0, 340.0, 80.0, -2.9, 18.0, -260.0]),         # left turn
]


@pytest.mark.parametrize("q", CASES)
def test_closed_form_solves_the_equations_of_motion(q):
    x0, y0, z0, psi0, v, rho = q
    sol = solve_ivp(lambda t, s: [v * math.cos(s[3]), v * math.sin(s[3]), 0.0, v / rho],
                    (0.0, 200.0), [x0, y0, z0, psi0], rtol=1e-11, atol=1e-9, dense_output=True)
    t = np.linspace(0, 200, 41)
    assert np.allclose(circle.measure(q, t), sol.sol(t).T, atol=1e-6)


@pytest.mark.parametrize("q", CASES)
def test_jacobian_matches_central_differences(q):
    t = np.array([0.0, 3.0, 47.5, 130.0, 610.0])
    J = circle.jacobian(q, t)
    for j in range(6):
        h = 1e-6 * max(1.0, abs(q[j]))
        dq = np.zeros(6)
        dq[j] = h
        fd = (circle.measure(q + dq, t) - circle.measure(q - dq, t)) / (2 * h)
        assert np.allclose(J[:, :, j], fd, rtol=1e-6, atol=1e-6), circle.PARAMS[j]


@pytest.mark.parametrize("q", CASES)
def test_kinematics_are_derivatives_of_position(q):
    t = np.linspace(0, 100, 11)
    h = 1e-4
    pos, vel, acc = circle.kinematics(q, t)
    assert np.allclose(vel, (circle.position(q, t + h) - circle.position(q, t - h)) / (2 * h), atol=1e-6)
    _, vp, _ = circle.kinematics(q, t + h)
    _, vm, _ = circle.kinematics(q, t - h)
    assert np.allclose(acc, (vp - vm) / (2 * h), atol=1e-6)
    assert np.allclose(np.hypot(*(circle.position(q, t)[:, :2] - circle.centre(q)).T), abs(q[5]))


def test_turn_sense_follows_the_sign_of_rho():
    right, left = CASES[0], CASES[0] * np.array([1, 1, 1, 1, 1, -1])
    assert circle.measure(right, [10.0])[0, 3] > right[3]
    assert circle.measure(left, [10.0])[0, 3] < left[3]


def test_wrap_angle_is_half_open():
    assert circle.wrap_angle(math.pi) == pytest.approx(math.pi)
    assert circle.wrap_angle(-math.pi) == pytest.approx(math.pi)
    assert circle.wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    a = np.linspace(-20, 20, 1001)
    w = circle.wrap_angle(a)
    assert np.all((w > -math.pi) & (w <= math.pi))
    assert np.allclose(np.cos(w), np.cos(a)) and np.allclose(np.sin(w), np.sin(a))


@pytest.mark.parametrize("q", CASES)
def test_scalar_fast_path_matches_vectorised(q):
    for t in (0.0, 17.3, 400.0):
        pos, vel, acc = circle.kinematics(q, [t])
        p, v, a = circle.state_at(q, t)
        assert np.allclose(p, pos[0], atol=1e-12) and np.allclose(v, vel[0]) and np.allclose(a, acc[0])


@pytest.mark.parametrize("q", CASES)
def test_fused_measure_and_jacobian_match_finite_differences(q):
    t = np.array([0.0, 3.0, 47.5, 130.0, 610.0, -80.0])
    h, J = circle.measure_and_jacobian(q, t)
    assert np.allclose(h, circle.measure(q, t), rtol=1e-14, atol=1e-10)
    for j in range(6):
        step = 1e-6 * max(1.0, abs(q[j]))
        dq = np.zeros(6)
        dq[j] = step
        fd = (circle.measure_and_jacobian(q + dq, t)[0] - circle.measure_and_jacobian(q - dq, t)[0]) / (2 * step)
        assert np.allclose(J[:, :, j], fd, rtol=1e-6, atol=1e-6), circle.PARAMS[j]
    assert np.allclose(J, circle.jacobian(q, t), rtol=1e-13, atol=1e-10)


@pytest.mark.parametrize("q", CASES)
def test_evaluator_scales_rows_and_reuses_its_arrays(q):
    t = np.linspace(-40.0, 300.0, 23)
    scale = np.array([0.5, 2.0, 3.0, 40.0])
    ev = circle.Evaluator(t, scale)
    for qq in (q, q * np.array([1.01, 0.99, 1.0, 1.05, 0.97, 1.03]), q):   # revisits q after another q
        h, J = ev(qq)
        assert np.allclose(h, circle.measure(qq, t) * scale, rtol=1e-14, atol=1e-10)
        assert np.allclose(J, circle.jacobian(qq, t) * scale[None, :, None], rtol=1e-13, atol=1e-9)
        assert np.allclose(ev.measure(qq), circle.measure(qq, t) * scale, rtol=1e-14, atol=1e-10)
    assert np.shares_memory(h, ev.buf) and np.shares_memory(J, ev.buf)


@pytest.mark.parametrize("q", CASES)
def test_scalar_measure_and_jacobian_match_vectorised(q):
    for t in (0.0, -17.3, 400.0):
        assert np.allclose(circle.measure_at(q, t), circle.measure(q, [t])[0], rtol=1e-15, atol=1e-12)
        assert np.allclose(circle.jacobian_at(q, t), circle.jacobian(q, [t])[0], rtol=1e-15, atol=1e-12)


def test_scalar_wrap_angle_is_the_array_rule():
    a = np.concatenate([np.linspace(-40, 40, 2001), [math.pi, -math.pi, 3 * math.pi, -3 * math.pi, 0.0, -0.0]])
    assert [circle.wrap_angle(float(x)) for x in a] == circle.wrap_angle(a).tolist()
    assert [circle.wrap_angle(x) for x in a] == circle.wrap_angle(a).tolist()       # numpy scalars


def test_evaluator_reset_is_a_fresh_evaluator():
    q = CASES[1]
    ev = circle.Evaluator(np.linspace(0.0, 50.0, 9), [1.0, 2.0, 3.0, 4.0])
    ev(CASES[0])
    t2, s2 = np.linspace(-300.0, 10.0, 9), np.array([0.1, 0.2, 0.3, 0.4])
    ev.reset(t2, s2)
    h, J = ev(q)
    h_new, J_new = circle.Evaluator(t2, s2)(q)
    assert np.array_equal(h, h_new) and np.array_equal(J, J_new)
    with pytest.raises(ValueError):
        ev.reset(np.zeros(4))
