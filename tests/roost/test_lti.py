"""roost.lti.discretise: exact ZOH and Van Loan against closed forms, the Euler limit, and a Monte Carlo
of the continuous white noise it claims to integrate."""

import math

import numpy as np
import pytest

from roost import lti, rng
from roost.pointmass import PointMass, matrices, process_noise_psd


def _one_axis(drag, q):
    A = np.array([[0.0, 1.0], [0.0, -drag]])
    B = np.array([[0.0], [1.0]])
    Qc = np.diag([0.0, q * q])
    return A, B, Qc


@pytest.mark.parametrize("drag", [0.0, 0.1, 2.0])
@pytest.mark.parametrize("dt", [0.02, 0.1, 3.0])
def test_point_mass_matches_closed_forms(drag, dt):
    q = 0.05
    d = PointMass(drag, q).discrete(dt)
    if drag == 0:
        a = dt                          # ∫₀ᵀ e^{-c s} ds
        b = dt * dt / 2                 # ∫₀ᵀ (1 − e^{-c s})/c ds
        qrr, qrv, qvv = dt ** 3 / 3, dt ** 2 / 2, dt
    else:
        e1, e2 = math.exp(-drag * dt), math.exp(-2 * drag * dt)
        a = (1 - e1) / drag
        b = (dt - a) / drag
        qvv = (1 - e2) / (2 * drag)
        qrv = (a - qvv) / drag
        qrr = (dt - 2 * a + qvv) / drag ** 2
    I3 = np.eye(3)
    phi = np.block([[I3, a * I3], [0 * I3, math.exp(-drag * dt) * I3]])
    gamma = np.vstack([b * I3, a * I3])
    qd = q * q * np.block([[qrr * I3, qrv * I3], [qrv * I3, qvv * I3]])
    np.testing.assert_allclose(d.phi, phi, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(d.gamma, gamma, rtol=1e-11, atol=1e-14)
    np.testing.assert_allclose(d.qd, qd, rtol=1e-8, atol=1e-16)
    assert d.dt == dt


def test_euler_product_converges_to_exact_at_first_order():
    A, B, Qc = matrices(0.1)[0], matrices(0.1)[1], process_noise_psd(0.05)
    T = 1.0
    d = lti.discretise(A, B, Qc, T)
    errors = []
    for n in (100, 1000):
        h = T / n
        step = np.eye(6) + A * h
        phi = np.linalg.matrix_power(step, n)
        # Γ and Q_d as the Euler sums Σ Φ_h^k B h and Σ Φ_h^k Q_c Φ_h^kᵀ h.
        gamma, qd, pk = np.zeros_like(B), np.zeros((6, 6)), np.eye(6)
        for _ in range(n):
            gamma += pk @ B * h
            qd += pk @ Qc @ pk.T * h
            pk = step @ pk
        errors.append([np.abs(phi - d.phi).max(), np.abs(gamma - d.gamma).max(), np.abs(qd - d.qd).max()])
    errors = np.array(errors)
    # Ten times finer steps, ten times smaller error: the worked answer's Φ = I + AT is first order.
    np.testing.assert_allclose(errors[0] / errors[1], 10.0, rtol=0.05)
    assert errors[1].max() < 1e-3


def test_van_loan_qd_matches_monte_carlo_of_continuous_noise():
    """Integrate dX = AX dt + dW with fine Euler–Maruyama steps over one period T, many paths."""
    drag, q, T = 0.4, 0.3, 2.0
    A, B, Qc = _one_axis(drag, q)
    d = lti.discretise(A, B, Qc, T)
    gen = rng.stream(7, "test.vanloan")
    paths, n = 20000, 400
    h = T / n
    x = np.zeros((paths, 2))
    for _ in range(n):
        dw = gen.standard_normal(paths) * q * math.sqrt(h)
        x = x + h * x @ A.T
        x[:, 1] += dw
    cov = np.cov(x.T)
    # Sample covariance of 20000 Gaussian draws: relative std ≈ √(2/20000) = 1 %; Euler bias O(h·c) < 0.5 %.
    np.testing.assert_allclose(np.diag(cov), np.diag(d.qd), rtol=0.04)
    corr_mc = cov[0, 1] / math.sqrt(cov[0, 0] * cov[1, 1])
    corr = d.qd[0, 1] / math.sqrt(d.qd[0, 0] * d.qd[1, 1])
    assert abs(corr_mc - corr) < 0.02


def test_step_noise_has_the_van_loan_covariance():
    model = PointMass(0.1, 0.05)
    gen = rng.stream(3, "test.step")
    x0 = np.zeros(6)
    samples = np.array([model.step(x0, np.zeros(3), 0.5, gen.standard_normal(6)) for _ in range(20000)])
    # Whitened by the Van Loan Q_d the draws must have unit covariance (sampling std ≈ 1 %).
    L = np.linalg.cholesky(model.discrete(0.5).qd)
    white = np.linalg.solve(L, samples.T)
    assert np.abs(np.cov(white) - np.eye(6)).max() < 0.05
    # Zero process noise: the step is deterministic even when a noise vector is passed.
    quiet = PointMass(0.1, 0.0)
    np.testing.assert_array_equal(quiet.step(x0, np.ones(3), 0.5, np.ones(6)), quiet.step(x0, np.ones(3), 0.5))
