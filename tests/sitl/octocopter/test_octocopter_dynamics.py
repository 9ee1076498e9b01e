"""Rigid body, motors, kinematics and the analytic derivatives, checked against physics and finite
differences."""

import math

import numpy as np
import pytest

from sitl.octocopter import rigidbody, rotors, so3, trajectories
from sitl.octocopter.controllers import outer, rpy
from sitl.octocopter.controllers.setpoint import SetpointFilter
from sitl.octocopter.params import DEFAULTS
from sitl.octocopter.vehicle import Octocopter

J = (0.02, 0.03, 0.045)


def _free(s, h, n, J=J):
    zero = (0.0, (0.0, 0.0, 0.0))
    for _ in range(n):
        s = rigidbody.rk4_step(s, h, lambda k: zero, (0.0, 0.0, 0.0), 1.0, J, 0.0)
    return s


def test_torque_free_rotation_keeps_momentum_energy_and_so3():
    # Spin mostly about the intermediate axis: the tumbling case that exposes a poor integrator.
    s0 = rigidbody.initial_state(w=(0.1, 4.0, 0.2))
    L0, E0 = rigidbody.angular_momentum_world(s0, J), rigidbody.rotational_energy(s0, J)
    s, wy = s0, []
    for _ in range(100):
        s = _free(s, 1e-3, 100)
        wy.append(s[11])
    L, E = rigidbody.angular_momentum_world(s, J), rigidbody.rotational_energy(s, J)
    assert np.linalg.norm(L - L0) / np.linalg.norm(L0) < 1e-6
    assert abs(E - E0) / E0 < 1e-6
    R = so3.as_matrix(so3.quat_to_rot(s[6:10]))
    assert np.abs(R.T @ R - np.eye(3)).max() < 1e-12
    # The body did tumble (the intermediate axis is unstable), so the test exercised real motion.
    assert min(wy) < 0.0


def test_rk4_is_fourth_order():
    s0 = rigidbody.initial_state(w=(1.0, 2.0, 0.5))
    ref = np.array(_free(s0, 1e-4, 10_000))
    errs = [np.abs(np.array(_free(s0, h, int(round(1.0 / h)))) - ref).max() for h in (0.02, 0.01)]
    assert 12 < errs[0] / errs[1] < 20   # 2⁴ = 16


def test_free_fall_and_drag():
    m, cd = 1.5, 0.1
    s = rigidbody.initial_state(v=(2.0, 0.0, 0.0))
    zero = (0.0, (0.0, 0.0, 0.0))
    for _ in range(1000):
        s = rigidbody.rk4_step(s, 1e-3, lambda k: zero, (0.0, 0.0, 0.0), m, J, cd)
    assert s[3] == pytest.approx(2.0 * math.exp(-cd * 1.0), rel=1e-10)
    assert s[5] == pytest.approx(rigidbody.GRAVITY / cd * (1 - math.exp(-cd)), rel=1e-10)


def test_hover_is_an_equilibrium():
    v = Octocopter(DEFAULTS, drag=0.1)
    v.reset([3.0, -2.0, 50.0], [0.0, 0.0, 0.0], yaw=0.7)
    for _ in range(100):
        v.step(np.zeros(3), 0.7, 0.02)
    assert np.allclose(v.position, [3.0, -2.0, 50.0], atol=1e-9)
    assert np.allclose(v.velocity, 0.0, atol=1e-9)
    assert np.allclose(v.omega, DEFAULTS.hover_omega, rtol=1e-9)
    assert so3.euler_zyx(v.attitude)[2] == pytest.approx(0.7, abs=1e-9)


def test_motor_first_order_response():
    tau, h = 0.02, 1e-3
    e = rotors.decay(h, tau)
    w = [100.0] * 8
    for _ in range(20):
        w = rotors.speeds_at(w, [900.0] * 8, e[2])
    assert w[0] == pytest.approx(900 - 800 * math.exp(-20 * h / tau), rel=1e-12)
    assert rotors.command([4e6, 1.0, 2.5e5] + [0.0] * 5, 100.0, 1000.0)[:3] == [1000.0, 100.0, 500.0]


def _fd(fun, t, h=1e-5):
    return (np.array(fun(t + h)) - np.array(fun(t - h))) / (2 * h)


def test_desired_attitude_rates_match_finite_differences():
    ref = trajectories.tilt_manoeuvre(math.radians(70))

    def att(t):
        a, da, dda, yaw = ref(t)
        F, dF, ddF = outer.thrust_accel(1.5, a, da, dda)
        return outer.desired_attitude(F, dF, ddF, 0.3 * t, 0.3, 0.0)

    for t in (0.7, 1.1, 1.6, 2.4):
        Rd, Wd, dWd = att(t)
        dR = (so3.as_matrix(att(t + 1e-6)[0]) - so3.as_matrix(att(t - 1e-6)[0])) / 2e-6
        assert np.allclose(so3.vee(so3.as_matrix(Rd).T @ dR), Wd, atol=1e-6)
        assert np.allclose(_fd(lambda x: att(x)[1], t), dWd, atol=1e-4)
        Rm = so3.as_matrix(Rd)
        assert np.abs(Rm.T @ Rm - np.eye(3)).max() < 1e-12


def test_thrust_vector_derivatives_in_position_mode_match_the_model():
    # Along the motion the model predicts (thrust f = −F·b3 applied instantly, body rate held), Ḟ is
    # the derivative of F; check it by integrating that motion over a short interval.
    m, cd = 1.5, 0.1
    kp, kv = (4.0,) * 3, (3.0,) * 3
    ref = trajectories.circle(2.0, 1.0)
    p, v = np.array([0.1, -0.05, 0.02]), np.array([0.0, 2.1, 0.1])
    R = so3.as_matrix(so3.quat_to_rot((0.99, 0.05, -0.08, 0.1)))
    R = np.linalg.qr(R)[0] * np.sign(np.diag(np.linalg.qr(R)[1]))
    W = np.array([0.3, -0.2, 0.1])

    def F_at(dt):
        # First-order motion of the state over dt under the model (enough for a central difference).
        Rt = R @ (np.eye(3) + so3.hat(W) * dt + so3.hat(W) @ so3.hat(W) * dt * dt / 2)
        F0 = outer.thrust_position(m, cd, kp, kv, tuple(p), tuple(v), tuple(R.ravel()), tuple(W), ref(0.0)[0])[0]
        f = -np.dot(F0, R[:, 2])
        acc = np.array([0, 0, rigidbody.GRAVITY]) - f / m * R[:, 2] - cd * v
        pt, vt = p + v * dt + acc * dt * dt / 2, v + acc * dt
        return outer.thrust_position(m, cd, kp, kv, tuple(pt), tuple(vt), tuple(Rt.ravel()), tuple(W), ref(dt)[0])[0]

    F, dF, ddF = outer.thrust_position(m, cd, kp, kv, tuple(p), tuple(v), tuple(R.ravel()), tuple(W), ref(0.0)[0])
    h = 1e-5
    assert np.allclose((np.array(F_at(h)) - np.array(F_at(-h))) / (2 * h), dF, rtol=1e-5, atol=1e-5)


def test_rpy_kinematics_match_finite_differences():
    eta = lambda t: (0.3 * math.sin(t), 1.2 * math.sin(0.7 * t), 0.5 * t)
    for t in (0.3, 1.5, 2.0):
        deta = _fd(eta, t)
        Rdot = (so3.as_matrix(rpy.rotation(eta(t + 1e-6))) - so3.as_matrix(rpy.rotation(eta(t - 1e-6)))) / 2e-6
        W = so3.vee(so3.as_matrix(rpy.rotation(eta(t))).T @ Rdot)
        assert np.allclose(rpy.q_mul(eta(t), deta), W, atol=1e-6)
        assert np.allclose(rpy.q_inv_mul(eta(t), W), deta, atol=1e-6)
        assert np.allclose(rpy.euler(rpy.rotation(eta(t))), np.remainder(np.array(eta(t)) + math.pi, 2 * math.pi) - math.pi)
        Qd = (np.array([rpy.q_mul(eta(t + 1e-6), e) for e in np.eye(3)]).T
              - np.array([rpy.q_mul(eta(t - 1e-6), e) for e in np.eye(3)]).T) / 2e-6
        assert np.allclose(rpy.qdot_mul(eta(t), deta, (1.0, -2.0, 0.5)), Qd @ [1.0, -2.0, 0.5], atol=1e-6)


def test_smoothstep_derivatives():
    for t in (0.5, 3.0, 7.7):
        d = trajectories.smoothstep7(t, 10.0)
        for k in range(4):
            assert _fd(lambda x, k=k: trajectories.smoothstep7(x, 10.0)[k], t, 1e-4) == pytest.approx(d[k + 1], rel=1e-6)


def test_setpoint_filter_gives_consistent_derivatives():
    f = SetpointFilter(40.0, 1e-3)
    f.reset((0.0, 0.0, 0.0), 0.0)
    ys, dys, ddys = [], [], []
    for _ in range(300):
        y, dy, ddy = f.step((2.0, -1.0, 0.5), 3.0)
        ys.append(y), dys.append(dy), ddys.append(ddy)
    ys, dys, ddys = np.array(ys), np.array(dys), np.array(ddys)
    assert np.allclose(ys[-1], [2.0, -1.0, 0.5, 3.0], atol=1e-3)
    assert np.allclose(np.gradient(ys[:, 0], 1e-3)[5:-5], dys[5:-5, 0], rtol=1e-2, atol=1e-3)
    err = np.abs(np.gradient(dys[:, 0], 1e-3)[5:-5] - ddys[5:-5, 0])
    assert err.max() < 5e-3 * np.abs(ddys[:, 0]).max()
    # Yaw is filtered the short way round: a command of 3.0 → −3.0 crosses π, not zero.
    for _ in range(300):
        y, _, _ = f.step((0.0, 0.0, 0.0), -3.0)
    assert y[3] == pytest.approx(2 * math.pi - 3.0, abs=1e-3)
