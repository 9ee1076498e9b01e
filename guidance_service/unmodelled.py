"""The motion the loiter model does not capture, read off the history's misfit, and what it does to the
prediction. Pure: arrays in, arrays out.

A real aircraft in turbulence is not on any loiter of roost.loiter: around the model's path it wanders,
along the track (the autopilot's speed loop), across it (its track loop), in height and in heading.
When the fit's χ² is beyond what the broadcast noise explains (``loiter_fit.misfit_scale`` > 1),
each of these four is modelled as a stationary first-order Gauss–Markov process e_j(t) of variance
s_j² and correlation time τ_j, independent of the others and of the noise:

    truth(t_k) = h(q, t_k) + E_k e(t_k),    y_k = truth(t_k) + n_k,    E[n nᵀ] = diag σ²,

E_k rotating (along, cross) into (x, y) by the fitted ground course at t_k.

Estimation (``estimate``). Per channel, the residuals r_j of the fit are Gaussian with covariance
σ_j² I + s_j² K(τ_j), K_ik = exp(−|t_i − t_k|/τ), less what the fit absorbs. What it absorbs is the
span of that channel's whitened Jacobian columns, so (s_j², τ_j) are the restricted maximum likelihood
(REML) estimate: the likelihood of the residuals' projection onto the complement of that span, whose
law does not depend on q. Without it a slow wander (τ of the order of the history) would be absorbed
into the parameters and missed.

Propagation (``prediction_covariance``). Linearised, the fit's error is q̂ − q = K (n + E e_hist) with
K = P_q Jᵀ W (the fit's own gain; P_q = (JᵀWJ)⁻¹). The prediction's error at t* is
Δ = G(t*) (q̂ − q) − e*(t*), so

    Cov Δ = G K Σ Kᵀ Gᵀ + S* − G K C − (G K C)ᵀ,   Σ = diag σ² + E S_hist Eᵀ,  C = Cov(E e_hist, e*):

the noise part G P_q Gᵀ (the calm answer), the wander's leverage on the parameters (a correlated
wander is worth far fewer samples than white noise of its size: why the Birge ratio √(χ²/dof)
falls short), the wander at t* itself, and their correlation, which fades as exp(−(t* − t_k)/τ):
the prediction's error grows with the time since the last broadcast, from the size the residuals
show near the end of the history to the stationary s² plus the parameters' extrapolated error.

The velocity channels, when the history carries them, are taken at their noise (an OU position has
no derivative to model); no scenario with turbulence broadcasts them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize_scalar

from guidance_service import loiter_fit
from roost import circle, loiter

CHANNELS = ("along", "cross", "vertical", "heading")
TAU_MIN = 0.5          # s: the shortest correlation time the REML profile tries
TAU_POINTS = 25        # its grid, geometric from TAU_MIN to the history's span
_MAX_RATIO = 1e4                            # s² ≤ this × σ²: a bound for the 1-D search, never reached


@dataclass(frozen=True)
class Wander:
    """The unmodelled motion: per channel (along, cross, vertical in m; heading in rad) its stationary
    standard deviation and its correlation time (s)."""

    std: np.ndarray   # (4,)
    tau: np.ndarray   # (4,)

    def as_dict(self) -> dict:
        return {name: {"std": float(s), "tau": float(t)} for name, s, t in zip(CHANNELS, self.std, self.tau)}


def _courses(fit, t) -> np.ndarray:
    _, vel, _ = fit.kinematics(t)
    return np.arctan2(vel[:, 1], vel[:, 0])


def _channels(fit, t, Y, sigma):
    """Residuals (N, 4), their noise variances (N, 4) and Jacobians (N, 4, k) in the channels
    (along, cross, vertical, heading) at the fit, and the courses (N,)."""
    m = loiter.get(fit.model)
    H, J = m.evaluate(np.asarray(fit.q, float), t)
    r = np.asarray(Y, float)[:, :4] - H[:, :4]
    r[:, 3] = circle.wrap_angle(r[:, 3])
    J = J[:, :4, :].copy()
    var = np.tile(loiter_fit.effective_sigma(sigma)[:4] ** 2, (t.size, 1))
    chi = _courses(fit, t)
    c, s = np.cos(chi), np.sin(chi)
    rot = lambda a, b: (c * a + s * b, -s * a + c * b)
    r[:, 0], r[:, 1] = rot(r[:, 0], r[:, 1])
    Ja, Jc = rot(J[:, 0, :].T, J[:, 1, :].T)
    J[:, 0, :], J[:, 1, :] = Ja.T, Jc.T
    # diagonal noise in (x, y) seen along / across: its variances (the small cross term is dropped)
    vx, vy = var[:, 0].copy(), var[:, 1].copy()
    var[:, 0], var[:, 1] = c * c * vx + s * s * vy, s * s * vx + c * c * vy
    return r, var, J, chi


def _kernel(t, tau: float) -> np.ndarray:
    return np.exp(-np.abs(t[:, None] - t[None, :]) / tau)


def _reml(t, r, var, J) -> tuple[float, float]:
    """(s², τ) of one channel: REML over the complement of span(J) (whitened), τ on a geometric grid
    from TAU_MIN to the history's span. Beyond the span the likelihood is flat along s²/τ (over the
    history a slower wander is a random walk of the same diffusion): τ stops there."""
    w = 1.0 / np.sqrt(var)
    Jw = J * w[:, None]
    U, sv, _ = np.linalg.svd(Jw, full_matrices=True)
    rank = int((sv > sv[0] * 1e-10).sum()) if sv.size else 0
    B = U[:, rank:]                                   # orthonormal basis of the complement
    z = B.T @ (r * w)
    grid = np.geomspace(TAU_MIN, max(float(t[-1] - t[0]), 2.0 * TAU_MIN), TAU_POINTS)
    best = (math.inf, 0.0, float(grid[0]))
    for tau in grid:
        # Cov z = I + s² Kb; with Kb = V Λ Vᵀ the −2 log-likelihood is Σ log(1 + s²λ) + Σ a²/(1 + s²λ),
        # a = Vᵀz: one eigendecomposition per τ, O(n) per s²
        lam, V = np.linalg.eigh(B.T @ (w[:, None] * _kernel(t, tau) * w[None, :]) @ B)
        lam = np.maximum(lam, 0.0)
        a2 = (V.T @ z) ** 2

        def nll(s2: float, lam=lam, a2=a2) -> float:
            d = 1.0 + s2 * lam
            return float(np.log(d).sum() + (a2 / d).sum())

        res = minimize_scalar(lambda ls: nll(math.exp(ls)), bounds=(-12.0, math.log(_MAX_RATIO)),
                              method="bounded", options={"xatol": 1e-4})
        for s2 in (0.0, math.exp(res.x)):
            f = nll(s2)
            if f < best[0]:
                best = (f, s2, float(tau))
    # Cov z = Bᵀ(I + s² wKw)B = I + s² Kb: s² is in the channel's own units
    return best[1], best[2]


def estimate(t, Y, fit, sigma) -> Wander | None:
    """The wander the history's misfit reveals, or None when its χ² is what the noise explains
    (``fit.misfit`` = 1: the prediction keeps the calm G P_q Gᵀ exactly)."""
    if fit.misfit <= 1.0:
        return None
    t = np.asarray(t, float)
    order = np.argsort(t, kind="stable")
    t, Y = t[order], np.asarray(Y, float)[order]
    r, var, J, _ = _channels(fit, t, Y, np.asarray(sigma, float))
    est = [_reml(t, r[:, j], var[:, j], J[:, j, :]) for j in range(4)]
    return Wander(std=np.sqrt([e[0] for e in est]), tau=np.array([e[1] for e in est]))


def prediction_covariance(t, fit, sigma, wander: Wander | None, t_star: float) -> np.ndarray:
    """Cov of the predicted aircraft position at ``t_star`` (3×3, mission frame), the wander included
    (module docstring); with ``wander`` None it is G P_q Gᵀ, the fit's own."""
    m = loiter.get(fit.model)
    q = np.asarray(fit.q, float)
    G = m.position_jacobian(q, [t_star])[0]
    base = G @ fit.cov @ G.T
    if wander is None:
        return base
    t = np.sort(np.asarray(t, float))
    sig = loiter_fit.effective_sigma(np.asarray(sigma, float))
    _, J = m.evaluate(q, t)
    ch = list(loiter.MEASURED if sig.size == 4 else loiter.MEASURED_WITH_VELOCITY)
    J = J[:, ch, :]                                   # (N, C, k)
    N, C, k = J.shape
    Wd = np.tile(1.0 / sig[:len(ch)] ** 2, N)         # W, sample-major
    Jf = J.reshape(N * C, k)
    Kg = fit.cov @ Jf.T * Wd[None, :]                 # K = P_q Jᵀ W  (k, N·C)
    var_s, tau = wander.std ** 2, wander.tau
    chi = _courses(fit, t)
    chi_star = _courses(fit, np.array([t_star]))[0]
    # E S_hist Eᵀ: the wander's covariance between samples, in the measured channels (x, y, z, ψ)
    S = np.zeros((N, C, N, C))
    ka, kc, kz, kh = (var_s[j] * _kernel(t, tau[j]) for j in range(4))
    c, s = np.cos(chi), np.sin(chi)
    # (x, y)_i = R_i (a, c)_i with R = [[cos, −sin], [sin, cos]]
    S[:, 0, :, 0] = np.outer(c, c) * ka + np.outer(s, s) * kc
    S[:, 0, :, 1] = np.outer(c, s) * ka - np.outer(s, c) * kc
    S[:, 1, :, 0] = np.outer(s, c) * ka - np.outer(c, s) * kc
    S[:, 1, :, 1] = np.outer(s, s) * ka + np.outer(c, c) * kc
    S[:, 2, :, 2] = kz
    S[:, 3, :, 3] = kh
    S = S.reshape(N * C, N * C)
    # C = Cov(E e_hist, e*), e* = (R* (a*, c*), z*)
    lag = t_star - t
    ra, rc, rz = (var_s[j] * np.exp(-np.abs(lag) / tau[j]) for j in range(3))
    cs, ss = math.cos(chi_star), math.sin(chi_star)
    Cx = np.zeros((N, C, 3))
    # rows (x_i, y_i) = R_i diag(ra, rc) R*ᵀ
    Cx[:, 0, 0] = c * ra * cs + s * rc * ss
    Cx[:, 0, 1] = c * ra * ss - s * rc * cs
    Cx[:, 1, 0] = s * ra * cs - c * rc * ss
    Cx[:, 1, 1] = s * ra * ss + c * rc * cs
    Cx[:, 2, 2] = rz
    Cx = Cx.reshape(N * C, 3)
    R_star = np.array([[cs, -ss], [ss, cs]])
    S_star = np.zeros((3, 3))
    S_star[:2, :2] = R_star @ np.diag(var_s[:2]) @ R_star.T
    S_star[2, 2] = var_s[2]
    GK = G @ Kg
    cross = GK @ Cx
    P = base + GK @ S @ GK.T + S_star - cross - cross.T
    return 0.5 * (P + P.T)


def horizontal_sigma(P: np.ndarray) -> float:
    """√trace of the horizontal 2×2 block: the RMS horizontal miss a covariance predicts."""
    return math.sqrt(max(float(P[0, 0] + P[1, 1]), 0.0))
