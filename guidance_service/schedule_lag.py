"""The scheduled loiter's one-sided lag, and the fit that leaves it out. Pure: arrays in, arrays out.

An aircraft holding a position-against-time schedule on its circle (``guidance.estimator: schedule``,
docs/jsbsim.md, "A scheduled loiter") can always slow down to its schedule but cannot always catch
up: into the headwind and in a downdraft it is at full throttle with its airspeed bleeding, and it
falls behind by tens of metres (up to hundreds) until the air relents; then its position loop brings
it back onto the schedule within seconds. Its along-track error from the schedule is therefore not a
zero-mean wander: it is zero most of the time and behind by a lag L(t) ≥ 0 the rest.

A least-squares fit of the history averages the lag into its parameters: its phase and its speed
come out behind the schedule, and the prediction lags the aircraft whenever the aircraft is back on
it — which is most of the time, and why at the first search of a precision landing the pad was ahead
of the prediction in 29 of 30 runs (docs/precision_landing.md, "Where the pad is").

:func:`leading_fit` fits the schedule to the samples that are on it: the model is
y_k = h(q, t_k) − L_k e_along + n_k with L_k ≥ 0 unknown, and a sample whose along-track residual is
more than ``LAG_SIGMAS`` of its noise behind the fit is taken as lagging and left out. Refitting moves
the fit ahead, which can expose more lagging samples, so the two steps alternate until the set stops
changing (a fixed point: each step only lowers the cost of the samples kept). The result is the
schedule the aircraft returns to, which is the best guess of where it will be once back on it.
"""

from __future__ import annotations

import numpy as np

from guidance_service import loiter_fit
from guidance_service.estimation import EstimationError
from roost import loiter

LAG_SIGMAS = 2.0      # a sample this many σ (its along-track noise) behind the fit is lagging
MIN_SHARE = 0.5       # at least this share of the samples stays in the fit: otherwise there is no schedule to find
MAX_ROUNDS = 20


def along_residuals(fit, t, Y) -> np.ndarray:
    """The samples' horizontal residuals along the fitted ground course (m, > 0: ahead of the fit)."""
    t = np.asarray(t, float)
    H, _ = loiter.get(fit.model).evaluate(np.asarray(fit.q, float), t, jacobian=False)
    r = np.asarray(Y, float)[:, :2] - H[:, :2]
    return (r[:, 0] * H[:, 4] + r[:, 1] * H[:, 5]) / np.maximum(np.hypot(H[:, 4], H[:, 5]), 1e-9)


def lagging(fit, t, Y, sigma) -> np.ndarray:
    """Boolean mask of the samples more than LAG_SIGMAS behind ``fit`` along its track."""
    s = loiter_fit.effective_sigma(np.asarray(sigma, float))
    return along_residuals(fit, t, Y) < -LAG_SIGMAS * float(np.hypot(s[0], s[1])) / np.sqrt(2.0)


def leading_fit(t, Y, sigma, fit):
    """``fit`` refitted without its lagging samples (module docstring). ``fit`` itself when the model is
    not the schedule, when its χ² is what the broadcast noise explains (``fit.misfit`` = 1: nothing
    lags beyond the noise) or when no sample lags; the last fit with at least MIN_SHARE of the
    samples when more would be left out."""
    if fit.model != "schedule" or fit.misfit <= 1.0:
        return fit
    t, Y = np.asarray(t, float), np.asarray(Y, float)
    out, drop = fit, lagging(fit, t, Y, sigma)
    for _ in range(MAX_ROUNDS):
        if not drop.any() or (~drop).sum() < MIN_SHARE * t.size:
            break
        try:
            new = loiter_fit.fit(t[~drop], Y[~drop], sigma, fit.model)
        except EstimationError:
            break
        nxt = lagging(new, t, Y, sigma)
        out = new
        if np.array_equal(nxt, drop):
            break
        drop = nxt
    return out
