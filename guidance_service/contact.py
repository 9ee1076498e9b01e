"""The risk that a contact now would be too fast, from the filter's relative velocity and its covariance.

At contact the judge measures c = v − v_pad. The guidance knows ĉ = v̂ − v_p̂ (its filter's velocity
minus the predicted pad's); what it does not know is the filter's error, c − ĉ ~ N(0, Σ) with Σ the
filter's velocity covariance P_vv (the pad's own velocity error is not in it: measured 0.10–0.13 m/s
RMS horizontally on the JSBSim loiter, against the filter's 0.35). The risk is P(|c| > L).

|c|² is a quadratic form in a Gaussian, mean m = |ĉ|² + tr Σ and variance s² = 2 tr Σ² + 4 ĉᵀ Σ ĉ;
it is approximated by a χ² matched in both moments (Satterthwaite–Welch: a χ²_ν with a = s²/2m,
ν = 2m²/s²), which tests/guidance_service/test_contact.py checks against Monte Carlo.
"""

from __future__ import annotations

import numpy as np
# chi2.sf(x, ν) is chdtrc(ν, x), bit for bit; scipy.stats would add most of a second to the service's start
from scipy.special import chdtrc


def too_fast_risk(c_hat: np.ndarray, cov: np.ndarray, limit: float) -> float:
    """P(|c| > limit) for c ~ N(c_hat, cov), by the two-moment χ² of |c|²."""
    c = np.asarray(c_hat, float)
    S = np.asarray(cov, float)
    mean = float(c @ c + np.trace(S))
    var = float(2.0 * np.sum(S * S) + 4.0 * c @ S @ c)
    if var <= 0.0:
        return float(mean > limit * limit)
    a, nu = var / (2.0 * mean), 2.0 * mean * mean / var
    return float(chdtrc(nu, limit * limit / a))


def drop_risk(c_hat: np.ndarray, cov_at_contact: np.ndarray, drop_rate: float, limit: float) -> float:
    """P(|c| > limit) at the contact of a drop that starts now at ``drop_rate`` (m/s, relative to the pad).

    ``c_hat`` is the relative velocity ĉ = pad − drone now (m/s, mission axes, z up) and
    ``cov_at_contact`` its covariance predicted over the drop's duration without a fix (the relative
    filter's ``spread``: its P_cc now, grown by the Singer acceleration it cannot see). The mean at
    contact keeps ĉ's horizontal part (the drone feeds forward the pad's predicted acceleration, so the
    predicted change is flown; only the unpredicted one is not) and adds the drop's sink to its vertical
    part (the drone going down is the pad coming up: +drop_rate on ṡ_z)."""
    c = np.asarray(c_hat, float)
    return too_fast_risk([c[0], c[1], c[2] + drop_rate], cov_at_contact, limit)

