"""P4b/P5b/P5d error analysis: the combined error system, its Lyapunov covariance against Monte Carlo
of the loop itself (continuous and sampled filter), and the predicted-position covariance against q
drawn from N(q̂, P_q) and pushed through the circle."""

import numpy as np
import pytest

from guidance_service import error_analysis as ea
from guidance_service import guidance, kalman
from tests.support import SCENARIOS
from roost import circle
from roost import scenario
from roost.pointmass import DisturbedPointMass, PointMass


@pytest.fixture
def loop(scenario1):
    d = scenario1.drone
    model = PointMass(d.drag, d.accel_noise_density)
    R_c = kalman.continuous_measurement_density(d.gps.noise_cov, d.gps.rate_hz)
    return scenario1, model, guidance.lqr_gain(model), R_c


@pytest.fixture
def P_q(scenario1):
    """CRLB of scenario 1's history (50 samples on [0, 130] s), from the circle's Jacobian."""
    t = np.linspace(scenario1.history.t_start, scenario1.history.t_comms_loss, scenario1.history.samples)
    J = (circle.jacobian(scenario1.aircraft.q, t) / scenario1.history.noise_std.vector[None, :, None]).reshape(-1, 6)
    return np.linalg.inv(J.T @ J)


def test_error_system_is_triangular_with_separated_poles_and_filter_block_p_inf(loop):
    scn, model, F, R_c = loop
    P_inf, K = kalman.steady_state(model, R_c)
    es = ea.error_system(model, F, K, R_c)
    np.testing.assert_array_equal(es.A[6:, :6], 0.0)
    expected = np.concatenate([np.linalg.eigvals(model.A + model.B @ F), np.linalg.eigvals(model.A - K @ model.C)])
    np.testing.assert_allclose(np.sort_complex(es.poles), np.sort_complex(expected), atol=1e-9)
    P = es.covariance()
    residual = es.A @ P + P @ es.A.T + es.G @ es.W @ es.G.T
    assert np.abs(residual).max() < 1e-12
    # The X̃ block of the Lyapunov solution is the Riccati solution P∞: the same filter, two routes.
    np.testing.assert_allclose(P[6:, 6:], P_inf, rtol=1e-8, atol=1e-12)
    # Process noise present: P_δX is not zero (the worked answer's answer), and larger than the filter's own P∞.
    P_dx = ea.guidance_covariance(model, F, R_c)
    assert np.all(np.diag(P_dx) > np.diag(P_inf))


def test_zero_process_noise_has_no_steady_state_covariance(loop):
    scn, model, F, R_c = loop
    quiet = PointMass(model.drag, 0.0)
    with pytest.raises(kalman.NoSteadyState):
        ea.guidance_covariance(quiet, F, R_c)
    # The gain it decays to, K = 0, leaves A − KC = A with poles at 0: the Lyapunov equation is singular.
    with pytest.raises(kalman.NoSteadyState):
        ea.error_system(quiet, F, np.zeros((6, 3)), R_c).covariance()


def test_p5b_lyapunov_matches_monte_carlo_of_the_continuous_loop(loop):
    """Fine-step (5 ms) simulation of truth + continuous filter with K∞ + law, tracking scenario 1's
    landing point; 2000 paths pooled every 2 s after 20 s. Required: within 10 % on the diagonal."""
    scn, model, F, R_c = loop
    P = ea.steady_error_system(model, F, R_c).covariance()
    _, K = kalman.steady_state(model, R_c)
    h = 0.005
    mc = ea.monte_carlo_covariance(model, F, K * h, R_c / h, h, 1, scn.aircraft.q, scn.aircraft.pad_offset,
                                   paths=2000, duration=36.0, burn_in=20.0, sample_every=2.0, seed=11)
    ratio = np.diag(mc.P) / np.diag(P)
    assert np.all(np.abs(ratio - 1) < 0.10), ratio
    # Unbiased: the mean error is within 4 standard errors of zero.
    assert np.all(np.abs(mc.mean) < 4 * np.sqrt(np.diag(P) / 2000))
    assert mc.max_accel < scn.drone.accel_limit    # the linear analysis applies: no saturation


def test_sampled_loop_discrete_lyapunov_matches_its_monte_carlo_and_the_continuous_limit(loop):
    """The loop that flies: GPS fixes at 10 Hz with the steady-state sampled gain, law held at 50 Hz."""
    scn, model, F, R_c = loop
    d = scn.drone
    Ps = ea.sampled_covariance(model, F, d.gps.noise_cov, d.gps.rate_hz, scn.sim.control_rate_hz)
    L = ea.discrete_gain(model, d.gps.noise_cov, 1.0 / d.gps.rate_hz)
    mc = ea.monte_carlo_covariance(model, F, L, d.gps.noise_cov, 1.0 / scn.sim.control_rate_hz, 5,
                                   scn.aircraft.q, scn.aircraft.pad_offset, paths=2000, duration=50.0,
                                   burn_in=20.0, sample_every=2.0, seed=12)
    ratio = np.diag(mc.P) / np.diag(Ps)
    assert np.all(np.abs(ratio - 1) < 0.10), ratio
    # The guidance error of the sampled loop is within 1 % of the continuous analysis (R_c = R_ε T).
    P = ea.steady_error_system(model, F, R_c).covariance()
    np.testing.assert_allclose(np.diag(Ps)[:6], np.diag(P)[:6], rtol=0.01)


def test_prediction_covariance_matches_monte_carlo_while_linear(scenario1, P_q):
    q = scenario1.aircraft.q
    t = np.array([0.0, 130.0, 175.0, 300.0, 1000.0])
    E = ea.monte_carlo_prediction(q, P_q, t, runs=4000, seed=5)
    P = ea.prediction_covariance(q, P_q, t)
    for k in range(t.size):
        mc = np.cov(E[:, k, :].T)
        # Sampling std of a variance from 4000 draws: 2.2 %.
        np.testing.assert_allclose(np.diag(mc), np.diag(P[k]), rtol=0.08)
    rms = np.sqrt((E[:, :, :2] ** 2).sum(axis=2).mean(axis=0))
    np.testing.assert_allclose(rms, ea.predicted_miss_sigma(q, P_q, t), rtol=0.04)
    assert isinstance(ea.predicted_miss_sigma(q, P_q, 175.0), float)


def test_along_track_grows_at_rho_sigma_omega_then_saturates_at_the_geometric_bound(scenario1, P_q):
    q = scenario1.aircraft.q
    t = np.array([1e3, 2e3, 1e4, 3e4, 1e5, 1e6])
    env = ea.prediction_envelope(q, P_q, t)
    # Linear growth at |ρ|σ_ω (plus bounded terms of ~|ρ|σ_ψ0 that oscillate with the phase, which is
    # why the ratio is taken late); the cross-track σ stays under a metre.
    np.testing.assert_allclose(env.along[2:] / t[2:], env.rate, rtol=0.02)
    assert env.cross.max() < 1.0
    np.testing.assert_allclose(env.horizontal, ea.predicted_miss_sigma(q, P_q, t), rtol=1e-12)
    assert env.bound == 2 * abs(q[5])
    E = ea.monte_carlo_prediction(q, P_q, t, runs=3000, seed=6)
    dist = np.sqrt((E[:, :, :2] ** 2).sum(axis=2))
    rms = np.sqrt((dist ** 2).mean(axis=0))
    # The linearised σ grows without bound; the true error saturates, as the saturated model says.
    np.testing.assert_allclose(rms, env.saturated, rtol=0.05)
    assert env.along[-1] > 10 * env.bound
    np.testing.assert_allclose(rms[-1], np.sqrt(2) * abs(q[5]), rtol=0.05)
    # Two points of (nearly) the same circle are never further apart than its diameter.
    assert dist.max() <= 1.01 * env.bound
    assert dist.max() > 0.99 * env.bound


def test_contact_covariance_matches_monte_carlo_with_the_gusts_push():
    """The drone's own error at contact (filter + tracking lag) with the disturbance state: the
    discrete Lyapunov answer against a Monte Carlo of the loop whose truth carries the Gauss–Markov
    push the filter models (jsbsim_windy_scheduled's: C_d × 2.1, 2.1, 1.5 m/s, τ 10 s); 1000 paths
    pooled every 2 s after 30 s. The steady-wind campaign measured 0.48 m for the filter's part."""
    scn = scenario.load(SCENARIOS / "jsbsim_windy_scheduled.yaml")
    d, dist = scn.drone, scn.guidance.disturbance
    model = DisturbedPointMass(d.drag, d.accel_noise_density, dist.tau, dist.accel_std)
    F = guidance.lqr_gain(PointMass(d.drag, d.accel_noise_density))
    P = ea.contact_covariance(model, F, d.gps.noise_cov, d.gps.rate_hz, scn.sim.control_rate_hz)
    L = ea.discrete_gain(model, d.gps.noise_cov, 1.0 / d.gps.rate_hz)
    mc = ea.monte_carlo_covariance(model, np.hstack([F, -np.eye(3)]), L, d.gps.noise_cov,
                                   1.0 / scn.sim.control_rate_hz, 5, scn.aircraft.q, scn.aircraft.pad_offset,
                                   paths=1000, duration=90.0, burn_in=30.0, sample_every=2.0, seed=14)
    ratio = np.diag(mc.P)[:3] / np.diag(P)
    assert np.all(np.abs(ratio - 1) < 0.10), ratio
    # the gusts' push makes it about twice scenario 1's (white process noise only)
    calm = ea.contact_covariance(PointMass(d.drag, d.accel_noise_density), F, d.gps.noise_cov, d.gps.rate_hz,
                                 scn.sim.control_rate_hz)
    assert np.trace(P[:2, :2]) > 3.0 * np.trace(calm[:2, :2])
