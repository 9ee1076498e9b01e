"""The contact of a drop through the camera's blind zone: the relative filter's spread over the drop and
the drop's P(too fast), against a seeded Monte Carlo of the Singer model, and the trade-off of the drop
rate (guidance_service.contact.drop_risk, target_filter.RelativeTargetFilter.spread)."""

import numpy as np
import pytest

from guidance_service import contact
from guidance_service import target_filter as tf
from roost import rng

OMEGA = 33.0 / 500.0                                                     # the scheduled loiter's turn rate
MODEL = tf.Model(tau=0.15, sigma_b=np.array([1.2, 1.2, 0.6]), q_c=0.05 ** 2, q_beta=0.01 ** 2)   # moderate's
# a tracked pad at the hold: P of s, c, b, β (σ 3 cm, 0.2 m/s, the Singer's stationary σ_b, 0.1 m/s²)
P_HOLD = np.diag([0.03] * 3 + [0.2] * 3 + [1.2, 1.2, 0.6] + [0.1] * 3) ** 2


def _filter(P0=P_HOLD, x0=None) -> tf.RelativeTargetFilter:
    f = tf.RelativeTargetFilter(MODEL, tf.Inputs(), 0.0, np.zeros(tf.N) if x0 is None else x0, P0)
    f.inputs.set(0.0, np.zeros(3), OMEGA)
    return f


def _singer_paths(x0, P0, T, runs, seed, dt=2.5e-3):
    """The relative state after T s of the continuous model (ṡ = c, ċ = Ω c + b + β + w_c, ḃ = −b/τ +
    w_b, β̇ = w_β), by Euler–Maruyama at ``dt`` from N(x0, P0): (runs, 12)."""
    g = rng.stream(seed, "test.contact_drop")
    x = x0 + g.standard_normal((runs, tf.N)) @ np.linalg.cholesky(P0).T
    A, _, Qc = MODEL.matrices(OMEGA)
    sd = np.sqrt(np.diag(Qc) * dt)
    for _ in range(int(round(T / dt))):
        x = x + (x @ A.T) * dt + sd * g.standard_normal((runs, tf.N))
    return x


@pytest.mark.parametrize("T", [0.25, 0.7])
def test_the_spread_over_a_blind_drop_is_the_singer_models(T):
    """P_cc after T s without a fix, against 20 000 simulated paths: each variance within 4 % (the
    sample variance's 99.99 % band at this count is ±3.9 %)."""
    x = _singer_paths(np.zeros(tf.N), P_HOLD, T, 20_000, 11)
    mc = np.cov(x[:, 3:6].T)
    P = _filter().spread(0.0, T)[3:6, 3:6]
    np.testing.assert_allclose(np.diag(P), np.diag(mc), rtol=0.04)
    assert P[0, 0] > P_HOLD[3, 3]   # P_cc now, grown by b's and β's uncertainty and the new wander


@pytest.mark.parametrize("c_hat, drop_rate, T", [
    ([0.0, 0.0, 0.0], 0.6, 0.7),
    ([0.3, -0.1, 0.0], 0.6, 0.7),
    ([0.1, 0.1, 0.05], 0.5, 0.25),
    ([0.0, 0.0, 0.0], 0.8, 0.25),
])
def test_the_drops_risk_is_the_monte_carlo_probability(c_hat, drop_rate, T):
    """P(|c| > 1 m/s) at the contact of a drop starting now, against the simulated contacts: the drone
    flies the predicted change of c (it feeds the pad's predicted acceleration forward), so the contact's
    relative velocity is ĉ plus the unpredicted part, plus the drop's sink."""
    x0 = np.zeros(tf.N)
    x0[3:6] = c_hat
    x = _singer_paths(x0, P_HOLD, T, 20_000, 23)
    f = _filter(x0=x0)
    predicted = f.spread(0.0, T)
    mean_change = _propagated_mean(x0, T)[3:6] - x0[3:6]
    c = x[:, 3:6] - mean_change + [0.0, 0.0, drop_rate]
    mc = float(np.mean(np.linalg.norm(c, axis=1) > 1.0))
    p = contact.drop_risk(c_hat, predicted[3:6, 3:6], drop_rate, 1.0)
    assert abs(p - mc) <= 0.12 * mc + 0.005, (p, mc)


def _propagated_mean(x0, T):
    A, _, _ = MODEL.matrices(OMEGA)
    from scipy.linalg import expm
    return expm(A * T) @ x0


def test_a_shorter_blind_drop_is_less_risky_and_the_drop_rate_has_an_optimum():
    """The trade-off of the drop: faster is shorter (less wander) but spends more of the 1 m/s on the
    vertical. Over the 0.225 m a camera blind below 0.15 m × 1.5 leaves, on moderate's Singer model."""
    f = _filter()
    risk = {v: contact.drop_risk(np.zeros(3), f.spread(0.0, 0.225 / v)[3:6, 3:6], v, 1.0)
            for v in (0.3, 0.45, 0.6, 0.75, 0.9)}
    best = min(risk, key=risk.get)
    assert 0.45 <= best <= 0.75, risk
    assert risk[0.3] > risk[best] and risk[0.9] > risk[best]
    long = contact.drop_risk(np.zeros(3), f.spread(0.0, 0.75 / best)[3:6, 3:6], best, 1.0)
    assert long > 2.0 * risk[best]   # the default camera's 0.75 m blind drop


def test_the_point_mass_keeps_the_stiff_loop_to_the_pad_only_where_its_camera_sees_the_final_metre():
    """The tracking loop's gains by airframe and sensor (core.tracking_weights): the point mass flies
    Q = diag(16 I, I) down to the pad when its camera is blind only below half the final metre (the
    nested fiducial: 0.225 m), the softer Q = diag(4 I, I) in the final metre when it is blind below
    0.75 m (the single tag), and the octocopter the softer loop everywhere."""
    import dataclasses

    from guidance_service import core
    from roost import scenario
    from tests.support import SCENARIOS

    def weights(name, **sensor):
        scn = scenario.load(SCENARIOS / name)
        spec = dataclasses.replace(scn.drone.target_sensor, **sensor)
        return core.tracking_weights(scn.drone.model, spec, 1.0)

    assert weights("jsbsim_light_camera.yaml") == (16.0, 16.0)
    assert weights("jsbsim_light_camera.yaml", min_range=0.5) == (4.0, 16.0)
    assert weights("scenario1_camera.yaml") == (4.0, 16.0)
    assert weights("octocopter_windy_camera.yaml", min_range=0.15) == (4.0, 4.0)
    # and the core flies them: one gain from the final metre down when they are equal
    scn = scenario.load(SCENARIOS / "jsbsim_turbulent_camera.yaml")
    g = core.GuidanceCore(core.GuidanceConfig.from_scenario(scn))._gains
    np.testing.assert_array_equal(g[1], g[2])
