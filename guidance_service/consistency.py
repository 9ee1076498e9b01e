"""Is the history one loiter? A test of the loiter fit's residuals against what its noise model says.

An unsigned history can be forged: someone sends a second, plausible track as the aircraft, and the
samples the guidance service keeps are then two interleaved tracks, which no single loiter fits.
Two statistics of the whitened residuals r (channel c, sample k in time order) at the maximum-
likelihood fit of the loiter model the guidance flies on (guidance_service.loiter_fit):

- χ² = Σ r², against the χ² distribution with (channels × N − parameters) degrees of freedom: a
  second track far from the first (metres against the noise) inflates every residual it touches;
- the lag-1 correlation s = Σ_c Σ_k r_c,k r_c,k+1, standardised by its exact mean and variance under
  the noise model for the residuals of a least-squares fit (z ≈ N(0, 1) for independent noise):
  samples that alternate between two tracks leave residuals that alternate in sign (z ≪ 0), bursts
  of one track leave runs of one sign (z ≫ 0). It catches offsets below what χ² can see.

The history is ``consistent`` unless the smaller two-sided p-value, doubled (Bonferroni over the
two), falls below ``alpha``: by construction a genuine history is flagged with probability ≤ alpha
when the scenario's noise model is right (more often if the broadcasts are noisier than it says).
What the guidance service can do with a flag is say so (an event, the summary): the landing still
flies on the estimate, there is nothing better to fly on. studies/forged_history.py measures
the false-alarm rate and the detection rate against the forged loiter's offset, over seeds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.special import chdtrc

from guidance_service import loiter_fit
from roost import circle, loiter

ALPHA = 1e-3


@dataclass(frozen=True)
class HistoryCheck:
    chi2: float
    dof: int
    p_chi2: float
    lag1_z: float
    p_lag1: float
    p_value: float        # of the combined test
    consistent: bool

    def as_dict(self) -> dict:
        return {"chi2": self.chi2, "dof": self.dof, "p_chi2": self.p_chi2, "lag1_z": self.lag1_z,
                "p_lag1": self.p_lag1, "p_value": self.p_value, "consistent": self.consistent}


def _whitened(t, Y, fit, sigma) -> tuple[np.ndarray, np.ndarray]:
    """(N, C) residuals (Y − h(q, t)) / σ (ψ wrapped) of the fit's loiter model, and the whitened
    Jacobian (N·C, k) in the same order (sample-major), with σ floored as the fit floors it."""
    m = loiter.get(fit.model)
    sigma = np.asarray(sigma, float)
    ch = list(loiter.MEASURED if sigma.size == 4 else loiter.MEASURED_WITH_VELOCITY)
    w = 1.0 / loiter_fit.effective_sigma(sigma)
    H, J = m.evaluate(np.asarray(fit.q, float), t)
    r = np.asarray(Y, float)[:, :len(ch)] - H[:, ch]
    r[:, 3] = circle.wrap_angle(r[:, 3])
    return r * w, (J[:, ch, :] * w[None, :, None]).reshape(-1, m.size)


def _lag1_null(J: np.ndarray, channels: int) -> tuple[float, float]:
    """Mean and std of Σ r_k·r_k+1 (per channel, summed) under the noise model, for residuals of a
    least-squares fit: r = M e with M = I − QQᵀ (Q: orthonormal basis of the whitened J), e ~ N(0, I),
    so the sum is eᵀ M L M e (L: half on the lag-1 pairs), of mean tr(LM) = −tr(QᵀLQ) and variance
    2 tr((LM)²) = 2 (tr L² − 2‖LQ‖² + ‖QᵀLQ‖²). O(n k²): no n × n matrix (BLAS stalls on a busy machine)."""
    n, c = J.shape[0], channels
    Q, _ = np.linalg.qr(J)
    LQ = np.zeros_like(Q)
    LQ[:-c] += 0.5 * Q[c:]
    LQ[c:] += 0.5 * Q[:-c]
    QLQ = Q.T @ LQ
    var = 2.0 * (0.5 * (n - c) - 2.0 * float(np.sum(LQ * LQ)) + float(np.sum(QLQ * QLQ)))
    return -float(np.trace(QLQ)), math.sqrt(max(var, 1e-12))


def check(t, Y, fit, sigma, alpha: float = ALPHA) -> HistoryCheck:
    """The two statistics above for a history and its fit (any loiter model of roost.loiter)."""
    order = np.argsort(np.asarray(t, float), kind="stable")
    t, Y = np.asarray(t, float)[order], np.asarray(Y, float)[order]
    r, J = _whitened(t, Y, fit, sigma)
    chi2 = float((r * r).sum())
    dof = max(1, r.size - J.shape[1])
    p_chi2 = float(chdtrc(dof, chi2))
    mean, std = _lag1_null(J, r.shape[1])
    z = (float((r[:-1] * r[1:]).sum()) - mean) / std
    p_lag1 = math.erfc(abs(z) / math.sqrt(2.0))
    p = min(1.0, 2.0 * min(p_chi2, p_lag1))
    return HistoryCheck(chi2=chi2, dof=dof, p_chi2=p_chi2, lag1_z=z, p_lag1=p_lag1, p_value=p,
                        consistent=bool(p >= alpha))
