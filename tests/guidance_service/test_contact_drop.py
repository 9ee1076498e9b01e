"""The timed contact: the relative filter's spread over a blind drop and the drop's P(too fast) against
a seeded Monte Carlo of the Singer model, the drop timer's rules, and the Lander's hold and drop
(guidance_service.contact, target_filter.RelativeTargetFilter.spread, landing.Lander)."""

import numpy as np
import pytest

from guidance_service import contact, guidance, landing
from guidance_service import target_filter as tf
from roost import rng
from roost.pointmass import PointMass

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


def test_the_timer_drops_at_once_when_quiet():
    timer = contact.DropTimer(0.05, 3.0)
    assert timer.ready(10.0, 0.04)


def test_the_timer_waits_then_takes_a_moment_as_quiet_as_the_quietest_fifth_of_the_wait():
    timer = contact.DropTimer(0.05, 3.0)
    risks = [0.5, 0.3, 0.4, 0.6, 0.45, 0.7]   # during the wait: its quietest fifth, at or below 0.4
    assert not any(timer.ready(10.0 + 0.5 * i, r) for i, r in enumerate(risks))
    assert not timer.ready(13.0, 0.41)        # past the wait, but not as quiet
    assert timer.ready(13.1, 0.4)
    timer.reset()
    assert not timer.ready(20.0, 0.9)
    assert not timer.ready(23.0, 0.95)
    assert timer.ready(26.0, 0.95)            # two waits: the hold ends whatever the risk


class StillPad:
    def state_at(self, t):
        return np.zeros(3), np.zeros(3), np.zeros(3)

    def kinematics(self, t):
        n = np.size(t)
        return np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3))


def _descending(height: float) -> landing.Lander:
    cfg = landing.LandingConfig(pad_offset=0.0, drag=0.1, accel_limit=8.0, descent_rate=0.5,
                                max_touchdown_speed=1.0, drop_height=0.425, drop_rate=0.6)
    lander = landing.Lander(cfg, guidance.lqr_gain(PointMass(0.1, 0.0)), np.zeros(3))
    lander.path, lander.phase, lander.t_descent, lander.h_descent = StillPad(), landing.DESCENT, 0.0, height
    return lander


def test_the_descent_settles_to_the_hold_without_overshoot_and_waits_there():
    lander = _descending(1.0)
    heights, t = [], 0.0
    while t < 6.0:
        lander.setpoint(t, [0.0] * 6)
        if lander.holding_for_drop:
            heights.append(lander._approach_hold(t, 0.0, 0.0))
        t += 0.02
    h = np.array(heights)
    assert len(h) > 100 and np.all(np.diff(h[:, 0]) <= 1e-12) and np.all(h[:, 0] >= 0.425)
    assert h[0, 1] == pytest.approx(0.5, abs=0.02)   # entered at the descent's sink: continuous
    assert h[-1, 0] == pytest.approx(0.425, abs=0.005) and h[-1, 1] < 0.01


def test_the_drop_sinks_at_its_rate_from_the_hold_and_a_hold_for_navigation_restarts_it():
    lander = _descending(0.43)
    lander.setpoint(0.0, [0.0] * 6)
    assert lander.holding_for_drop
    lander.drop(1.0)
    assert lander.dropping and not lander.holding_for_drop and lander._sink == 0.6
    h0 = lander.h_descent
    assert 0.425 <= h0 < 0.43
    lander.waiting = True                    # the σ rule: climb back, the drop is off
    lander.setpoint(1.1, [0.0] * 6)
    assert not lander.dropping
    lander.waiting = False
    lander.setpoint(1.2, [0.0] * 6)
    lander.setpoint(1.3, [0.0] * 6)
    assert lander.holding_for_drop


def test_in_the_blind_zone_the_commit_is_the_drop():
    lander = _descending(0.3)               # a descent that starts below the hold holds where it is
    lander.setpoint(0.0, [0.0] * 6)
    assert lander.holding_for_drop and lander._hold_height == pytest.approx(0.3)
    lander.commit(0.5)
    assert lander.dropping and lander._sink == 0.6
