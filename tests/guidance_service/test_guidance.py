"""The guidance law: stable gains, LQR optimality by simulated cost, and the feed-forward that keeps a
noise-free drone on the landing point of scenario 1's circle."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from guidance_service import guidance
from roost import circle
from roost.pointmass import PointMass


def test_lqr_and_slow_pole_gains_make_a_plus_bf_hurwitz():
    model = PointMass(0.1, 0.05)
    F = guidance.lqr_gain(model)
    assert np.linalg.eigvals(model.A + model.B @ F).real.max() < -0.5
    Fp = guidance.pole_gain(model)
    poles = np.sort(np.linalg.eigvals(model.A + model.B @ Fp).real)
    np.testing.assert_allclose(poles, np.sort(guidance.SLOW_POLES), atol=1e-8)
    # one pair per axis, in the order given: the gain is then unique, whatever placer would have chosen
    for i in range(3):
        block = (model.A + model.B @ Fp)[np.ix_([i, 3 + i], [i, 3 + i])]
        np.testing.assert_allclose(np.sort(np.linalg.eigvals(block).real),
                                   np.sort(guidance.SLOW_POLES[2 * i:2 * i + 2]), atol=1e-12)
    coupling = Fp.copy()
    coupling[:, :3] -= np.diag(np.diag(Fp[:, :3]))
    coupling[:, 3:] -= np.diag(np.diag(Fp[:, 3:]))
    assert not coupling.any()


def test_lqr_cost_equals_simulated_cost():
    """x₀ᵀSx₀ is the cost ∫ xᵀQx + uᵀRu of the closed loop u = −Kx, computed by quadrature."""
    model = PointMass(0.1, 0.0)
    Q, R = np.diag([2.0, 1.0, 0.5, 1.0, 0.3, 0.2]), np.diag([1.0, 2.0, 0.5])
    K, S, E = guidance.lqr(model.A, model.B, Q, R)
    Acl = model.A - model.B @ K
    np.testing.assert_allclose(np.sort_complex(E), np.sort_complex(np.linalg.eigvals(Acl)))
    x0 = np.array([3.0, -1.0, 2.0, 0.5, 0.0, -1.0])
    np.testing.assert_allclose(_cost(Acl, -K, Q, R, x0, 60.0), x0 @ S @ x0, rtol=1e-4)
    # Any other stabilising gain costs more: the worked answer's slow poles do.
    Fp = guidance.pole_gain(model)
    assert _cost(model.A + model.B @ Fp, Fp, Q, R, x0, 200.0) > 1.1 * x0 @ S @ x0


def _cost(Acl, F, Q, R, x0, horizon, n=20000):
    """∫₀ᵀ xᵀQx + uᵀRu dt along x(t) = e^{A_cl t} x0, u = Fx, by the trapezoidal rule."""
    t = np.linspace(0.0, horizon, n + 1)
    step = expm(Acl * (t[1] - t[0]))
    xs = np.empty((t.size, x0.size))
    xs[0] = x0
    for k in range(n):
        xs[k + 1] = step @ xs[k]
    us = xs @ F.T
    integrand = np.einsum("ti,ij,tj->t", xs, Q, xs) + np.einsum("ti,ij,tj->t", us, R, us)
    return np.trapezoid(integrand, t)


def _landing_point(scn, t):
    pos, vel, acc = circle.kinematics(scn.aircraft.q, t)
    pos = pos + np.array([0.0, 0.0, scn.aircraft.pad_offset])
    return np.concatenate([pos, vel], axis=1), acc


@pytest.mark.parametrize("gain", ["none", "lqr", "slow_poles"])
def test_feedforward_keeps_a_noise_free_drone_on_the_landing_point(scenario1, gain):
    d = scenario1.drone
    model = PointMass(d.drag, 0.0)
    F = {"none": np.zeros((3, 6)), "lqr": guidance.lqr_gain(model), "slow_poles": guidance.pole_gain(model)}[gain]

    offset = np.array([0.0, 0.0, scenario1.aircraft.pad_offset])

    def rhs(t, x):
        pos, vel, acc = circle.state_at(scenario1.aircraft.q, t)
        xl = np.concatenate([pos + offset, vel])
        u = guidance.command(x, xl, guidance.feedforward(vel, acc, d.drag), F, d.accel_limit)
        return model.A @ x + model.B @ u

    t = np.linspace(0.0, 300.0, 301)
    x0 = _landing_point(scenario1, 0.0)[0][0]
    sol = solve_ivp(rhs, (0.0, 300.0), x0, t_eval=t, rtol=1e-11, atol=1e-11, method="DOP853")
    err = sol.y.T - _landing_point(scenario1, t)[0]
    assert np.abs(err).max() < 1e-6


def test_without_feedforward_the_drone_falls_behind(scenario1):
    """The same loop without u0 (the test above has power): the drag alone costs metres of tracking."""
    d = scenario1.drone
    model = PointMass(d.drag, 0.0)
    F = guidance.lqr_gain(model)

    def rhs(t, x):
        xl, _ = _landing_point(scenario1, t)
        u = guidance.command(x, xl[0], np.zeros(3), F, d.accel_limit)
        return model.A @ x + model.B @ u

    x0 = _landing_point(scenario1, 0.0)[0][0]
    sol = solve_ivp(rhs, (0.0, 100.0), x0, t_eval=[100.0], rtol=1e-9, atol=1e-9)
    err = sol.y[:3, -1] - _landing_point(scenario1, 100.0)[0][0, :3]
    # Steady state of δẍ + (C_d + k_v)δẋ + k_p δx = −u0 with |u0| = |r̈_l + C_d ṙ_l| ≈ 2.6 m/s², k_p = 1.
    u0 = np.hypot(24.0 ** 2 / 500.0, 0.1 * 24.0)
    np.testing.assert_allclose(np.linalg.norm(err), u0, rtol=0.1)


def test_saturate_keeps_direction_and_bounds_norm():
    u = np.array([3.0, -4.0, 12.0])
    s = np.array(guidance.saturate3(*u, 6.5))
    np.testing.assert_allclose(np.linalg.norm(s), 6.5)
    np.testing.assert_allclose(s / np.linalg.norm(s), u / np.linalg.norm(u))
    np.testing.assert_array_equal(guidance.saturate3(*u, 20.0), u)


def test_the_law_on_floats_is_the_matrix_formula():
    g = np.random.default_rng(7)
    F = guidance.lqr_gain(PointMass(0.1, 0.05))
    for limit in (8.0, 0.5):   # inside the ball and on it
        for _ in range(50):
            xhat, x_ref, u_ref = g.normal(0, 3, 6), g.normal(0, 3, 6), g.normal(0, 1, 3)
            u = u_ref + F @ (xhat - x_ref)
            n = np.linalg.norm(u)
            expected = u if n <= limit else u * (limit / n)
            got = guidance.law(xhat.tolist(), x_ref.tolist(), u_ref.tolist(), F.tolist(), limit)
            np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-14)
            np.testing.assert_array_equal(guidance.command(xhat, x_ref, u_ref, F, limit), got)
