"""The drone's Kalman filter: consistency by seeded Monte Carlo (NEES, NIS), the zero-noise limit with
its closed-form decay rates, and the sampled filter against the discrete and continuous steady states."""

import math

import numpy as np
import pytest
from scipy.linalg import solve_discrete_are
from scipy.stats import chi2

from guidance_service import kalman
from roost import rng
from roost.pointmass import PointMass

R_EPS = np.diag([1.0, 1.0, 0.8])     # R_ε of the standard scenarios
PR0 = np.array([0.9, 0.8, 0.5])
PV0 = np.array([0.2, 0.2, 0.2])
RATE = 10.0


def _monte_carlo(model, runs, steps, seed, filter_model=None):
    """Truth by PointMass.step with its own noise, GPS at 10 Hz; returns NEES (runs, steps) and NIS."""
    T = 1.0 / RATE
    filter_model = filter_model or model
    L = np.linalg.cholesky(R_EPS)
    nees = np.empty((runs, steps))
    nis = np.empty((runs, steps))
    for k in range(runs):
        g_init, g_w, g_eps = (rng.stream(seed + k, name) for name in ("init", "process", "gps"))
        kf = kalman.KalmanFilter.from_initial(filter_model, R_EPS, [13, 12, 112], [0, 0, 0], PR0, PV0)
        x = kf.x + np.sqrt(np.diag(kf.P)) * g_init.standard_normal(6)
        for i in range(steps):
            # A deterministic, known input: the filter must follow manoeuvres, not just hover.
            u = np.array([math.sin(0.3 * i * T), math.cos(0.2 * i * T), 0.5])
            x = model.step(x, u, T, g_w.standard_normal(6))
            kf.predict(u, T)
            nis[k, i] = kf.update(x[:3] + L @ g_eps.standard_normal(3))
            e = x - kf.x
            nees[k, i] = e @ np.linalg.solve(kf.P, e)
    return nees, nis


def test_sampled_filter_is_consistent_with_process_noise():
    runs, steps = 150, 300
    nees, nis = _monte_carlo(PointMass(0.1, 0.05), runs, steps, seed=1000)
    # The run-average NEES at each time is χ²(6·runs)/runs if the filter is consistent.
    lo, hi = chi2.ppf([0.025, 0.975], 6 * runs) / runs
    mean_nees = nees.mean(axis=0)
    inside = np.mean((mean_nees > lo) & (mean_nees < hi))
    assert inside > 0.90, f"only {inside:.2%} of times inside [{lo:.2f}, {hi:.2f}]"
    assert lo < mean_nees[-1] < hi
    # The grand mean over times and runs (correlated in time: std ≈ 0.1 here) is within 5 % of 6.
    assert abs(nees.mean() - 6.0) < 0.3
    lo3, hi3 = chi2.ppf([0.025, 0.975], 3 * runs) / runs
    mean_nis = nis.mean(axis=0)
    assert np.mean((mean_nis > lo3) & (mean_nis < hi3)) > 0.90
    # Innovations of a consistent filter are white, so this mean of 45 000 χ²₃ has std 0.012.
    assert abs(nis.mean() - 3.0) < 0.05


def test_nees_test_rejects_a_filter_that_ignores_process_noise():
    """The same test has power: a filter that assumes Q = 0 (the worked answer's) is overconfident."""
    runs, steps = 40, 300
    nees, _ = _monte_carlo(PointMass(0.1, 0.05), runs, steps, seed=2000, filter_model=PointMass(0.1, 0.0))
    _, hi = chi2.ppf([0.025, 0.975], 6 * runs) / runs
    assert nees[:, -100:].mean() > 3 * hi


def test_zero_process_noise_has_no_steady_state():
    with pytest.raises(kalman.NoSteadyState):
        kalman.steady_state(PointMass(0.1, 0.0), kalman.continuous_measurement_density(R_EPS, RATE))


def test_zero_process_noise_covariance_and_gain_decay_at_the_closed_form_rates():
    """Double integrator (C_d = 0), Q = 0: the information after time t is (1/R_c)[[t, −t²/2], [−t²/2, t³/3]]
    per axis, so P_rr → 4R_c/t, P_rv → 6R_c/t², P_vv → 12R_c/t³, and the gain K = PCᵀR_c⁻¹ decays as
    K_r → 4/t, K_v → 6/t²: the filter ends up ignoring its measurements."""
    model = PointMass(0.0, 0.0)
    Rc = kalman.continuous_measurement_density(R_EPS, RATE)
    t = np.array([1.0, 10.0, 100.0, 400.0])
    P = kalman.riccati(model, Rc, np.diag(np.concatenate([PR0, PV0])), t)
    rc = np.diag(Rc)
    for j, tj in enumerate(t[2:], start=2):
        np.testing.assert_allclose(np.diag(P[j])[:3] * tj / rc, 4.0, rtol=0.02)
        np.testing.assert_allclose(np.diag(P[j])[3:] * tj ** 3 / rc, 12.0, rtol=0.02)
        K = P[j] @ model.C.T @ np.linalg.inv(Rc)
        np.testing.assert_allclose(np.diag(K[:3]) * tj, 4.0, rtol=0.02)
        np.testing.assert_allclose(np.diag(K[3:]) * tj ** 2, 6.0, rtol=0.02)
    # With drag (the problem's C_d = 0.1) it still decays: position like R_c/t once the velocity is pinned.
    Pd = kalman.riccati(PointMass(0.1, 0.0), Rc, np.diag(np.concatenate([PR0, PV0])), t)
    np.testing.assert_allclose(np.diag(Pd[-1])[:3] * t[-1] / rc, 1.0, rtol=0.1)
    assert np.all(np.diff([np.trace(p) for p in Pd]) < 0)


def test_sampled_filter_without_noise_tracks_the_continuous_riccati():
    """Q = 0: the sampled filter at 10 Hz and the continuous one with R_c = R_ε T agree to O(T/t)."""
    model = PointMass(0.1, 0.0)
    kf = kalman.KalmanFilter.from_initial(model, R_EPS, [0, 0, 0], [0, 0, 0], PR0, PV0)
    t_end = 100.0
    for _ in range(int(t_end * RATE)):
        kf.predict(np.zeros(3), 1.0 / RATE)
        kf.update(np.zeros(3))
    Pc = kalman.riccati(model, kalman.continuous_measurement_density(R_EPS, RATE),
                        np.diag(np.concatenate([PR0, PV0])), np.array([0.0, t_end]))[-1]
    np.testing.assert_allclose(np.diag(kf.P), np.diag(Pc), rtol=0.03)


def test_long_run_sampled_filter_reaches_the_steady_states():
    """With noise: the sampled filter's P converges to the discrete DARE solution (exactly), and the
    continuous P∞ with R_c = R_ε T lies between the discrete prior and posterior, about 2.4 % from each
    in position at 10 Hz (their mean is within 0.1 % of P∞)."""
    model = PointMass(0.1, 0.05)
    T = 1.0 / RATE
    kf = kalman.KalmanFilter.from_initial(model, R_EPS, [0, 0, 0], [0, 0, 0], PR0, PV0)
    for _ in range(2000):
        kf.predict(np.zeros(3), T)
        prior = kf.P.copy()
        kf.update(np.zeros(3))
    d = model.discrete(T)
    P_prior = solve_discrete_are(d.phi.T, model.C.T, d.qd, R_EPS)
    S = P_prior[:3, :3] + R_EPS
    P_post = P_prior - P_prior[:, :3] @ np.linalg.solve(S, P_prior[:3, :])
    np.testing.assert_allclose(prior, P_prior, rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(kf.P, P_post, rtol=1e-6, atol=1e-12)

    P_inf, K_inf = kalman.steady_state(model, kalman.continuous_measurement_density(R_EPS, RATE))
    dp, dq = np.diag(P_prior), np.diag(P_post)
    pc = np.diag(P_inf)
    assert np.all(dq < pc) and np.all(pc < dp)
    np.testing.assert_allclose(pc[:3], dp[:3], rtol=0.03)
    np.testing.assert_allclose(pc[:3], dq[:3], rtol=0.03)
    np.testing.assert_allclose(pc, 0.5 * (dp + dq), rtol=2e-3)
    # The continuous steady-state gain: A − K∞C is Hurwitz and K∞ = P∞CᵀR_c⁻¹ solves the Riccati equation.
    assert np.linalg.eigvals(model.A - K_inf @ model.C).real.max() < 0
    Rc = kalman.continuous_measurement_density(R_EPS, RATE)
    residual = model.A @ P_inf + P_inf @ model.A.T + model.Qc - P_inf @ model.C.T @ np.linalg.solve(Rc, model.C @ P_inf)
    assert np.abs(residual).max() < 1e-10


def _random_filter_step(n, rng_):
    """A random model step and filter state of n states: Φ, Γ, Q_d, R (SPD) and x, P (SPD)."""
    A = rng_.standard_normal((n, n))
    P = A @ A.T + n * np.eye(n)
    B = rng_.standard_normal((n, n))
    qd = 0.1 * (B @ B.T)
    Rh = rng_.standard_normal((3, 3))
    R = Rh @ Rh.T + np.eye(3)
    return (np.eye(n) + 0.1 * rng_.standard_normal((n, n)), rng_.standard_normal((n, 3)), qd, R,
            rng_.standard_normal(n), P)


@pytest.mark.parametrize("n", [6, 9])
def test_predict_kernel_is_the_matrix_formula(n):
    g = np.random.default_rng(n)
    for _ in range(20):
        phi, gamma, qd, _, x, P = _random_filter_step(n, g)
        u = g.standard_normal(3)
        d = type("D", (), {"phi": phi, "gamma": gamma, "qd": qd})
        xk, Pk = x.copy(), P.copy()
        kalman.predict_kernel(xk, Pk, kalman.transition(d), u)
        P_ref = phi @ P @ phi.T + qd
        np.testing.assert_allclose(xk, phi @ x + gamma @ u, rtol=1e-12, atol=1e-13)
        np.testing.assert_allclose(Pk, 0.5 * (P_ref + P_ref.T), rtol=1e-12, atol=1e-13)
        assert np.array_equal(Pk, Pk.T)


@pytest.mark.parametrize("n", [6, 9])
def test_update_kernel_is_the_joseph_form(n):
    g = np.random.default_rng(10 + n)
    C = np.hstack([np.eye(3), np.zeros((3, n - 3))])
    for _ in range(20):
        _, _, _, R, x, P = _random_filter_step(n, g)
        y = x[:3] + g.standard_normal(3)
        xk, Pk = x.copy(), P.copy()
        nis = kalman.update_kernel(xk, Pk, R, y)
        nu = y - C @ x
        S = C @ P @ C.T + R
        K = P @ C.T @ np.linalg.inv(S)
        IKC = np.eye(n) - K @ C
        P_ref = IKC @ P @ IKC.T + K @ R @ K.T
        np.testing.assert_allclose(xk, x + K @ nu, rtol=1e-12, atol=1e-13)
        np.testing.assert_allclose(Pk, 0.5 * (P_ref + P_ref.T), rtol=1e-12, atol=1e-13)
        assert np.array_equal(Pk, Pk.T)
        assert nis == pytest.approx(nu @ np.linalg.solve(S, nu), rel=1e-12)


def test_the_filter_steps_in_place_and_keeps_each_steps_matrices():
    model = PointMass(0.1, 0.05)
    kf = kalman.KalmanFilter.from_initial(model, R_EPS, [13, 12, 112], [1, 0, 0], PR0, PV0)
    x, P = kf.x, kf.P
    kf.predict(np.array([0.1, 0.0, 0.0]), 0.02)
    kf.update(np.array([13.0, 12.0, 112.0]))
    assert kf.x is x and kf.P is P
    d = model.discrete(0.02)
    assert np.array_equal(kf._transitions[0.02], np.hstack([d.phi, d.gamma, d.qd]))
