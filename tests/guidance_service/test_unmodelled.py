"""The unmodelled motion the history's misfit reveals (guidance_service.unmodelled): by seeded Monte
Carlo, a truth that wanders about scenario 1's circle as known Gauss–Markov processes along and across
the track; the predicted σ at a touchdown 40 s after the last broadcast must match the RMS of the
prediction's real error within its sampling error, and calm histories must keep the fit's own σ."""

import math

import numpy as np
import pytest

from guidance_service import loiter_fit, unmodelled
from guidance_service.error_analysis import predicted_miss_sigma
from roost import circle, rng

T_STAR = 170.0   # s: touchdown 40 s after the last sample, as on the JSBSim loiter


def _gauss_markov(gen, t, std, tau) -> np.ndarray:
    """Exact samples of a stationary first-order Gauss–Markov process at the (sorted) times t."""
    out = np.empty(t.size)
    out[0] = std * gen.standard_normal()
    for k in range(1, t.size):
        phi = math.exp(-(t[k] - t[k - 1]) / tau)
        out[k] = phi * out[k - 1] + std * math.sqrt(1.0 - phi * phi) * gen.standard_normal()
    return out


def _history(scn, gen, wander: unmodelled.Wander | None):
    """(t, Y, true horizontal position at T_STAR) of one history whose truth wanders by ``wander``."""
    h = scn.history
    t = np.linspace(h.t_start, h.t_comms_loss, h.samples)
    tt = np.r_[t, T_STAR]
    q = scn.aircraft.q
    pos, vel, _ = circle.kinematics(q, tt)
    psi = q[3] + q[4] / q[5] * tt
    if wander is not None:
        a, c, z, hd = (_gauss_markov(gen, tt, s, tau) for s, tau in zip(wander.std, wander.tau))
        chi = np.arctan2(vel[:, 1], vel[:, 0])
        pos = pos + np.stack([np.cos(chi) * a - np.sin(chi) * c, np.sin(chi) * a + np.cos(chi) * c, z], axis=1)
        psi = psi + hd
    Y = np.column_stack([pos[:-1], psi[:-1]]) + gen.standard_normal((t.size, 4)) * h.noise_std.vector
    Y[:, 3] = circle.wrap_angle(Y[:, 3])
    return t, Y, pos[-1, :2]


def _campaign(scn, wander, histories: int, seed: int, known: bool = False):
    """Errors, predicted σ (estimated wander, or the true one with ``known``) and the estimates."""
    gen = rng.stream(seed, "tests.unmodelled")
    sigma = scn.history.noise_std.vector
    err, sig, est = [], [], []
    for _ in range(histories):
        t, Y, truth = _history(scn, gen, wander)
        fit = loiter_fit.fit(t, Y, sigma, "circle")
        w = wander if known else unmodelled.estimate(t, Y, fit, sigma)
        P = unmodelled.prediction_covariance(t, fit, sigma, w, T_STAR)
        err.append(float(np.hypot(*(fit.state_at(T_STAR)[0][:2] - truth))))
        sig.append(unmodelled.horizontal_sigma(P))
        est.append(w)
    return np.array(err), np.array(sig), est


def _rms(a) -> float:
    return float(np.sqrt(np.mean(np.square(a))))


WANDER = unmodelled.Wander(std=np.array([6.0, 2.0, 0.5, 0.03]), tau=np.array([20.0, 6.0, 8.0, 6.0]))


def test_propagation_with_the_true_wander_matches_the_error(scenario1):
    """The sandwich covariance alone (the wander known): 300 histories, RMS error ÷ RMS σ within
    ±3 sampling σ of 1 (the ratio of RMS over n Gaussian errors has a relative σ of ≈ 1/√(2n))."""
    err, sig, _ = _campaign(scenario1, WANDER, 300, seed=11, known=True)
    band = 3.0 / math.sqrt(2 * err.size)
    assert abs(_rms(err) / _rms(sig) - 1.0) < band
    # it is the wander that dominates: the fit's own G P Gᵀ (even Birge-widened) is several times too small
    assert _rms(sig) > 3.0 * 1.6


def test_estimated_wander_gives_an_honest_sigma(scenario1):
    """The whole chain (REML estimate from the residuals, then the propagation): 200 histories, RMS
    error ÷ RMS σ within ±3 sampling σ of 1; every history is flagged as misfit, the along-track
    wander's std is recovered to 15 % in the median and its correlation time within a factor 2 (a
    history of 130 s holds only a few correlation times of a 20 s wander: τ is the loose one)."""
    err, sig, est = _campaign(scenario1, WANDER, 200, seed=12)
    assert all(w is not None for w in est)
    band = 3.0 / math.sqrt(2 * err.size)
    assert abs(_rms(err) / _rms(sig) - 1.0) < band
    along = np.median([w.std[0] for w in est])
    assert along == pytest.approx(WANDER.std[0], rel=0.15)
    tau = np.median([w.tau[0] for w in est])
    assert WANDER.tau[0] / 2 < tau < 2 * WANDER.tau[0]


def test_calm_histories_keep_the_fits_own_sigma(scenario1):
    """No wander: χ² is what the noise explains in (almost) every history, and then the predicted
    covariance is G P_q Gᵀ to rounding."""
    gen = rng.stream(13, "tests.unmodelled")
    sigma = scenario1.history.noise_std.vector
    flagged = 0
    for _ in range(200):
        t, Y, _ = _history(scenario1, gen, None)
        fit = loiter_fit.fit(t, Y, sigma, "circle")
        w = unmodelled.estimate(t, Y, fit, sigma)
        if w is not None:
            flagged += 1
            continue
        s = unmodelled.horizontal_sigma(unmodelled.prediction_covariance(t, fit, sigma, w, T_STAR))
        assert s == pytest.approx(predicted_miss_sigma(fit.q, fit.cov, T_STAR), rel=1e-12)
    assert flagged <= 2   # the misfit test's false-alarm rate is 0.1 %
