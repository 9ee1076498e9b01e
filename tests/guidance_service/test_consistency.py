"""The history's consistency check: a genuine history passes at the rate its alpha promises, one with
a forged loiter interleaved (tests/attacks.py) does not, by seeded Monte Carlo."""

from __future__ import annotations

import numpy as np

from guidance_service import consistency, loiter_fit
from roost import scenario
from sitl import history
from tests import attacks
from tests.support import SCENARIOS


def _history(scn, seed: int, offset: float | None):
    t, Y = history.measurements(scn, seed)
    if offset is not None:
        tf = t[:-1] + 0.5 * np.diff(t)
        t = np.concatenate([t, tf])
        Y = np.concatenate([Y, attacks.fake_samples(scn, tf, (0.0, offset), seed)])
    return t, Y


def test_residual_chi2_is_the_fits_own():
    scn = scenario.load(SCENARIOS / "scenario1.yaml")
    sigma = scn.history.noise_std.vector
    t, Y = _history(scn, 3, None)
    fit = loiter_fit.fit(t, Y, sigma)
    c = consistency.check(t, Y, fit, sigma)
    assert c.dof == fit.dof
    assert c.chi2 == np.float64(fit.chi2) or abs(c.chi2 - fit.chi2) <= 1e-6 * fit.chi2


def test_false_alarms_at_alpha_and_a_10_m_forgery_always_flagged():
    """400 genuine histories of scenario 1: flagged no more often than alpha allows (expected 0.4,
    P(more than 4 | alpha) < 1e-4); 50 with a fake loiter 10 m off interleaved: all flagged, the
    estimate dragged half way (5 m) towards it."""
    scn = scenario.load(SCENARIOS / "scenario1.yaml")
    sigma = scn.history.noise_std.vector
    false_alarms = 0
    for seed in range(1, 401):
        t, Y = _history(scn, seed, None)
        false_alarms += not consistency.check(t, Y, loiter_fit.fit(t, Y, sigma), sigma).consistent
    flagged, shifts = 0, []
    for seed in range(1, 51):
        t, Y = _history(scn, seed, 10.0)
        fit = loiter_fit.fit(t, Y, sigma)
        flagged += not consistency.check(t, Y, fit, sigma).consistent
        shifts.append(abs(fit.q[1] - scn.aircraft.q[1]))
    print(f"false alarms {false_alarms}/400, 10 m forgery flagged {flagged}/50, "
          f"estimate moved {np.median(shifts):.2f} m (median)")
    assert false_alarms <= 4
    assert flagged == 50
    assert 3.0 < np.median(shifts) < 7.0
