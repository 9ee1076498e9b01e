"""The scheduled loiter's one-sided lag (guidance_service.schedule_lag), by seeded Monte Carlo: histories
of jsbsim_turbulent_camera's schedule model (its circle, speed and wind) in which the aircraft falls
behind its schedule by a lag that builds over the last 40 s before comms loss, as the JSBSim Cub does
into the headwind; at t = 160 s it is back on the schedule. The least-squares fit predicts it behind;
the fit without the lagging samples must be unbiased there and its own covariance honest (NEES);
and a history without a lag keeps the fit itself."""

import math

import numpy as np
import pytest
from scipy import stats

from guidance_service import loiter_fit, schedule_lag
from roost import circle, loiter, rng, scenario

T_STAR = 160.0
LAG = 40.0                   # m behind the schedule at the lag's plateau
RAMP = (90.0, 115.0)         # s: the lag builds over this, then holds to comms loss
RUNS = 200


@pytest.fixture(scope="module")
def scn():
    return scenario.load("scenarios/jsbsim_turbulent_camera.yaml")


def _truth_q(scn) -> np.ndarray:
    a, w = scn.aircraft, scn.wind.mean
    return np.array([a.x0, a.y0, a.z0, a.psi0, a.speed, a.radius, w[0], w[1]])


def _history(scn, gen, lag: float):
    h = scn.history
    t = np.linspace(h.t_start, h.t_comms_loss, h.samples)
    q = _truth_q(scn)
    H, _ = loiter.get("schedule").evaluate(q, t, jacobian=False)
    L = lag * np.clip((t - RAMP[0]) / (RAMP[1] - RAMP[0]), 0.0, 1.0)
    e = H[:, 4:6] / np.hypot(H[:, 4], H[:, 5])[:, None]
    Y = H[:, :4].copy()
    Y[:, :2] -= L[:, None] * e
    Y += gen.standard_normal((t.size, 4)) * h.noise_std.vector
    Y[:, 3] = circle.wrap_angle(Y[:, 3])
    truth = circle.kinematics(q[:6], [T_STAR])[0][0, :2]
    return t, Y, truth


def _along(fit, truth) -> float:
    p, v, _ = fit.state_at(T_STAR)
    return float((truth - p[:2]) @ v[:2] / math.hypot(v[0], v[1]))


def test_the_leading_fit_is_unbiased_where_the_least_squares_fit_lags(scn):
    gen = rng.stream(11, "tests.schedule_lag")
    sigma = scn.history.noise_std.vector
    plain, lead, nees, nees_plain = [], [], [], []
    for _ in range(RUNS):
        t, Y, truth = _history(scn, gen, LAG)
        fit = loiter_fit.fit(t, Y, sigma, "schedule")
        lf = schedule_lag.leading_fit(t, Y, sigma, fit)
        plain.append(_along(fit, truth))
        lead.append(_along(lf, truth))
        # the covariance the acquisition uses: the least-squares fit's, widened by its misfit
        G = loiter.get("schedule").position_jacobian(fit.q, [T_STAR])[0][:2]
        P = G @ (fit.cov * fit.misfit) @ G.T
        for f, out in ((lf, nees), (fit, nees_plain)):
            d = truth - f.state_at(T_STAR)[0][:2]
            out.append(float(d @ np.linalg.solve(P, d)))
    plain, lead, nees, nees_plain = map(np.array, (plain, lead, nees, nees_plain))
    se = lead.std(ddof=1) / math.sqrt(RUNS)
    print(f"\nalong-track error at {T_STAR:g} s, {RUNS} histories: least squares mean {plain.mean():+.2f} m "
          f"(RMS {np.sqrt(np.mean(plain ** 2)):.2f}), leading fit mean {lead.mean():+.2f} ± {se:.2f} m "
          f"(RMS {np.sqrt(np.mean(lead ** 2)):.2f}); NEES {nees.mean():.2f} (least squares {nees_plain.mean():.2f})")
    assert plain.mean() > 10.0                  # the aircraft ahead of the least-squares prediction
    assert abs(lead.mean()) < 3.0 * se + 0.5    # within the sampling error (and the kept ramp's half metre)
    lo, hi = stats.chi2.ppf([0.005, 0.995], 2 * RUNS) / RUNS
    # 2 dof: the widened covariance covers the leading fit's error, up to the bias its kept samples of the
    # ramp's start leave (measured 2.48: 0.86 m of mean against 2.9 m RMS); it does not cover the
    # least-squares fit's lag (measured 210)
    assert lo < nees.mean() < 1.25 * hi
    assert nees_plain.mean() > 20.0 * hi


def test_a_history_without_a_lag_keeps_its_fit(scn):
    gen = rng.stream(12, "tests.schedule_lag")
    sigma = scn.history.noise_std.vector
    kept = 0
    for _ in range(50):
        t, Y, _ = _history(scn, gen, 0.0)
        fit = loiter_fit.fit(t, Y, sigma, "schedule")
        kept += schedule_lag.leading_fit(t, Y, sigma, fit) is fit
    assert kept >= 48      # misfit > 1 (χ² beyond its 99.9 % point) in about 0.1 % of histories


def test_other_models_are_left_alone(scn):
    gen = rng.stream(13, "tests.schedule_lag")
    sigma = scn.history.noise_std.vector
    t, Y, _ = _history(scn, gen, LAG)
    fit = loiter_fit.fit(t, Y, sigma, "orbit")
    assert schedule_lag.leading_fit(t, Y, sigma, fit) is fit
