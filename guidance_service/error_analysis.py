"""Error analysis of the guidance loop (docs/problem.md, Problems 4b, 5b, 5d). Pure: arrays in, arrays out.

Definitions (the signs used throughout Roost): estimation error X̃ = X − X̂, guidance error
δX = X − X_l, landing-point state X_l = [r_l; ṙ_l]. With the truth Ẋ = AX + Bu + w, the filter
dX̂/dt = AX̂ + Bu + K(Y − CX̂), Y = CX + ε, the law u = u0 + F(X̂ − X_l) = u0 + F(δX − X̃) and the
exact feed-forward Ẋ_l = AX_l + Bu0:

    [δẊ]   [A + BF   −BF  ] [δX]   [I   0] [w]
    [X̃̇ ] = [  0     A − KC] [X̃ ] + [I  −K] [ε],    E[w wᵀ] = Q_c δ,  E[ε εᵀ] = R_c δ.

(The worked answer writes the lower block A + GC with G = −K.) The loop is block-triangular, so its poles are
those of A + BF and of A − KC (separation).

P5b, why the worked answer's "P_δX = 0" is wrong. Its argument assumes Q = 0 and a steady-state gain. But with
Q = 0 the Riccati solution P(t) decays to 0 and so does the gain K(t) (guidance_service.kalman): there
is no stabilising steady-state gain, A − K∞C = A has eigenvalues at 0, and the Lyapunov equation
𝒜P + P𝒜ᵀ + 𝒢W𝒢ᵀ = 0 has no unique solution (𝒜 has eigenvalues λ_i + λ_j = 0), so "P_δX = 0" is one
of infinitely many solutions of a singular equation, not the steady state. With any process noise
(gusts, model error: ``accel_noise_density`` > 0) K∞ exists, 𝒜 is Hurwitz and P_δX is the non-zero
upper-left block of the unique solution, computed here and checked by Monte Carlo
(:func:`monte_carlo_covariance`).

Sampled data. What flies is a filter updated by GPS fixes at ``rate_hz`` and a law held over control
steps h; :func:`sampled_error_map` lifts that loop over one GPS period and
:func:`sampled_covariance` solves its discrete Lyapunov equation (covariance just after a fix).
The continuous analysis is its h → 0 limit with R_c = R_ε T.

P5d. After comms loss the landing point is predicted from q̂; its error r_l(q) − r_l(q̂) ≈ G(t) q̃
with G = ∂r/∂q (roost.circle.position_jacobian), so its covariance is G(t) P_q G(t)ᵀ. The part along
the track grows about linearly, at |ρ|·σ_ω, because a wrong ω makes the predicted aircraft drift out
of phase; the true error cannot exceed the chord between two points of the circle, 2|ρ| (the worked answer's
≈ 1000 m "bound"), and for a Gaussian phase error Δφ ~ N(0, s²) its RMS is |ρ|√(2(1 − e^{−s²/2})),
which saturates at √2|ρ|.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_continuous_lyapunov, solve_discrete_are, solve_discrete_lyapunov

from guidance_service import kalman
from roost import circle, loiter, rng
from roost.pointmass import PointMass

# --------------------------------------------------------------------------------------------------
# P4b: the combined guidance / estimation error system
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ErrorSystem:
    """ż = 𝒜 z + 𝒢 n, z = [δX; X̃] (12), n = [w; ε] (9) white with density 𝒲 = blockdiag(Q_c, R_c)."""

    A: np.ndarray   # 12×12
    G: np.ndarray   # 12×9
    W: np.ndarray   # 9×9

    @property
    def poles(self) -> np.ndarray:
        return np.linalg.eigvals(self.A)

    def covariance(self) -> np.ndarray:
        """Steady-state covariance of z: the solution of 𝒜P + P𝒜ᵀ + 𝒢𝒲𝒢ᵀ = 0 (𝒜 must be Hurwitz)."""
        if self.poles.real.max() >= 0:
            raise kalman.NoSteadyState("the combined error system is not asymptotically stable: "
                                       "its Lyapunov equation has no unique steady-state solution")
        P = solve_continuous_lyapunov(self.A, -self.G @ self.W @ self.G.T)
        return 0.5 * (P + P.T)


def error_system(model: PointMass, F: np.ndarray, K: np.ndarray, R_c: np.ndarray) -> ErrorSystem:
    """The P4b matrices for guidance gain F (3×6), filter gain K (6×3) and measurement density R_c."""
    A, B, C = model.A, model.B, model.C
    Z = np.zeros((6, 6))
    I6 = np.eye(6)
    AA = np.block([[A + B @ F, -B @ F], [Z, A - K @ C]])
    GG = np.block([[I6, np.zeros((6, 3))], [I6, -K]])
    W = np.zeros((9, 9))
    W[:6, :6] = model.Qc
    W[6:, 6:] = R_c
    return ErrorSystem(A=AA, G=GG, W=W)


def steady_error_system(model: PointMass, F: np.ndarray, R_c: np.ndarray) -> ErrorSystem:
    """The error system with the continuous steady-state gain K∞ (raises NoSteadyState for Q = 0)."""
    _, K = kalman.steady_state(model, R_c)
    return error_system(model, F, K, R_c)


def guidance_covariance(model: PointMass, F: np.ndarray, R_c: np.ndarray) -> np.ndarray:
    """P5b: steady-state P_δX (6×6) of the loop with K∞."""
    return steady_error_system(model, F, R_c).covariance()[:6, :6]


# --------------------------------------------------------------------------------------------------
# The sampled-data loop: discrete Lyapunov over one GPS period
# --------------------------------------------------------------------------------------------------


def discrete_gain(model: PointMass, R_eps: np.ndarray, period: float) -> np.ndarray:
    """Steady-state gain K_d (6×3) of the sampled filter with fixes every ``period`` s (DARE)."""
    d = model.discrete(period)
    P = solve_discrete_are(d.phi.T, model.C.T, d.qd, R_eps)
    return np.linalg.solve(P[:3, :3] + R_eps, P[:3, :]).T


@dataclass(frozen=True)
class SampledErrorMap:
    """z_{k+1} = M z_k + noise with covariance Q, z = [δX; X̃] just after fix k."""

    M: np.ndarray
    Q: np.ndarray

    def covariance(self) -> np.ndarray:
        if np.abs(np.linalg.eigvals(self.M)).max() >= 1:
            raise kalman.NoSteadyState("the sampled error map is not stable")
        P = solve_discrete_lyapunov(self.M, self.Q)
        return 0.5 * (P + P.T)


def sampled_error_map(model: PointMass, F: np.ndarray, L: np.ndarray, R_m: np.ndarray, h: float,
                      substeps: int) -> SampledErrorMap:
    """The loop as simulated: ``substeps`` control steps of h (u held, exact ZOH truth, filter
    prediction with the same Φ, Γ), then a fix y = r + ε, E[εεᵀ] = R_m, fused with constant gain L.

    Per control step δX' = (Φ + ΓF)δX − ΓF X̃ + w, X̃' = ΦX̃ + w; at the fix X̃ ← (I − LC)X̃ − Lε.
    ``model`` may carry states beyond [r; v] (DisturbedPointMass: the push d); F (3 × n) then acts on
    all n of them (F̄ = [F, −I] feeds the estimated push back, :func:`contact_covariance`).
    """
    d = model.discrete(h)
    n = d.phi.shape[0]
    In, Z = np.eye(n), np.zeros((n, n))
    step = np.block([[d.phi + d.gamma @ F, -d.gamma @ F], [Z, d.phi]])
    Ein = np.vstack([In, In])
    M = np.eye(2 * n)
    Q = np.zeros((2 * n, 2 * n))
    for _ in range(substeps):
        M = step @ M
        Q = step @ Q @ step.T + Ein @ d.qd @ Ein.T
    U = np.eye(2 * n)
    U[n:, n:] -= L @ model.C
    Lin = np.vstack([np.zeros((n, 3)), -L])
    return SampledErrorMap(M=U @ M, Q=U @ Q @ U.T + Lin @ R_m @ Lin.T)


def sampled_covariance(model: PointMass, F: np.ndarray, R_eps: np.ndarray, rate_hz: float,
                       control_rate_hz: float) -> np.ndarray:
    """Steady-state covariance (2n × 2n) of [δX; X̃] just after a fix, for the sampled filter with its
    steady-state gain, GPS at ``rate_hz`` and the law held over 1/``control_rate_hz``."""
    substeps = _substeps(rate_hz, control_rate_hz)
    period = 1.0 / rate_hz
    L = discrete_gain(model, R_eps, period)
    return sampled_error_map(model, F, L, R_eps, period / substeps, substeps).covariance()


def contact_covariance(model, F: np.ndarray, R_eps: np.ndarray, rate_hz: float,
                       control_rate_hz: float) -> np.ndarray:
    """The drone's own position error at contact, 3×3: the covariance of r − r_l (true drone minus
    the predicted pad it rides) in the steady sampled loop, which is the filter's error and the
    tracking lag it and the process noise leave. ``model`` is the filter's (PointMass, or
    DisturbedPointMass whose estimated push the law cancels: u = u0 + F(X̂ − X_l) − d̂), F the 3×6 law.
    It is the truth's too: the scenario's gusts are the Gauss–Markov push the filter models."""
    n = model.A.shape[0]
    Fbar = F if n == 6 else np.hstack([F, -np.eye(3)])
    # the law is held over the control period nearest to a whole fraction of the GPS period
    substeps = max(1, int(round(control_rate_hz / rate_hz)))
    period = 1.0 / rate_hz
    L = discrete_gain(model, R_eps, period)
    return sampled_error_map(model, Fbar, L, R_eps, period / substeps, substeps).covariance()[:3, :3]


def _substeps(rate_hz: float, control_rate_hz: float) -> int:
    n = control_rate_hz / rate_hz
    if abs(n - round(n)) > 1e-9 or round(n) < 1:
        raise ValueError(f"control rate {control_rate_hz} Hz must be a multiple of the GPS rate {rate_hz} Hz")
    return int(round(n))


# --------------------------------------------------------------------------------------------------
# Monte Carlo of the loop itself (truth, filter, law tracking the landing point of a circle)
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class MonteCarloCovariance:
    P: np.ndarray        # 2n × 2n sample covariance of [δX; X̃] (n = 6, or 9 with the push d)
    mean: np.ndarray     # 2n sample mean
    samples: int         # paths × sample times pooled
    max_accel: float     # largest |u| commanded (the analysis is linear: it must stay below the limit)


def monte_carlo_covariance(model: PointMass, F: np.ndarray, L: np.ndarray, R_m: np.ndarray, h: float,
                           substeps: int, q: np.ndarray, pad_offset: float, *, paths: int, duration: float,
                           burn_in: float, sample_every: float, seed: int) -> MonteCarloCovariance:
    """Simulate ``paths`` independent loops tracking the landing point of circle ``q`` and pool
    [δX; X̃] over the times after ``burn_in`` (every ``sample_every`` s, just after a fix).

    The truth steps exactly (Φ, Γ, Van Loan Q_d of roost.pointmass) with u held over h; the filter
    predicts with the same Φ, Γ and fuses r + ε (E[εεᵀ] = R_m) every ``substeps`` steps with gain L.
    The continuous filter of the P5b analysis is the case substeps = 1, L = K∞h, R_m = R_c/h with a
    small h; the sampled filter that flies is L = K_d, R_m = R_ε. A model with more states than [r; v]
    (DisturbedPointMass) simulates its truth (the push d) with the same exact step, F (3 × n) acting on
    all of them; the landing point's extra states are 0.
    """
    d = model.discrete(h)
    n = d.phi.shape[0]
    chol_w = np.linalg.cholesky(d.qd) if np.any(d.qd) else np.zeros((n, n))
    chol_e = np.linalg.cholesky(R_m)
    gen = rng.stream(seed, "error_analysis.monte_carlo")
    n_steps = int(round(duration / h))
    fix_period = substeps
    sample_stride = max(1, int(round(sample_every / (h * substeps)))) * substeps
    first = int(math.ceil(burn_in / h / sample_stride)) * sample_stride

    t = np.arange(n_steps + 1) * h
    pos, vel, acc = circle.kinematics(q, t)
    pos = pos + np.array([0.0, 0.0, pad_offset])
    xl = np.concatenate([pos, vel, np.zeros((t.size, n - 6))], axis=1)
    u0 = acc + model.drag * vel    # guidance.feedforward, vectorised over t

    x = np.tile(xl[0], (paths, 1))
    xhat = x.copy()
    pooled = []
    max_u = 0.0
    for k in range(n_steps):
        u = u0[k] + (xhat - xl[k]) @ F.T
        max_u = max(max_u, float(np.sqrt((u * u).sum(axis=1)).max()))
        x = x @ d.phi.T + u @ d.gamma.T + gen.standard_normal((paths, n)) @ chol_w.T
        xhat = xhat @ d.phi.T + u @ d.gamma.T
        if (k + 1) % fix_period == 0:
            y = x[:, :3] + gen.standard_normal((paths, 3)) @ chol_e.T
            xhat = xhat + (y - xhat[:, :3]) @ L.T
            if k + 1 >= first and (k + 1) % sample_stride == 0:
                pooled.append(np.hstack([x - xl[k + 1], x - xhat]))
    z = np.concatenate(pooled)
    return MonteCarloCovariance(P=np.cov(z.T), mean=z.mean(axis=0), samples=z.shape[0], max_accel=max_u)


# --------------------------------------------------------------------------------------------------
# P5d: the landing point predicted from q̂
# --------------------------------------------------------------------------------------------------


def prediction_covariance(q, P_q, t, model: str = "circle") -> np.ndarray:
    """G(t) P_q G(t)ᵀ, shape (len(t), 3, 3): covariance of the predicted aircraft position (q of the
    loiter ``model``, roost.loiter)."""
    q = np.asarray(q, float)
    G = circle.position_jacobian(q, t) if model == "circle" else loiter.get(model).position_jacobian(q, t)
    return G @ np.asarray(P_q, float) @ np.swapaxes(G, 1, 2)


def predicted_miss_sigma(q, P_q, t, model: str = "circle"):
    """√trace of the horizontal 2×2 block of G(t) P_q G(t)ᵀ (the run summary): the RMS horizontal miss that
    the estimate's uncertainty alone predicts. A float for scalar ``t``, else an array."""
    P = prediction_covariance(q, P_q, t, model)
    s = np.sqrt(np.maximum(P[:, 0, 0] + P[:, 1, 1], 0.0))
    return float(s[0]) if np.ndim(t) == 0 else s


def along_track_rate(q, P_q) -> float:
    """|ρ|·σ_ω (m/s): the slope of the along-track σ once the initial phase error is outgrown."""
    _, _, _, _, v, rho = np.asarray(q, float)
    grad = np.array([0, 0, 0, 0, 1 / rho, -v / rho ** 2])
    return abs(rho) * math.sqrt(max(grad @ np.asarray(P_q, float) @ grad, 0.0))


def saturated_rms(rho: float, phase_std) -> np.ndarray:
    """RMS distance between two points of a circle of radius |ρ| whose phases differ by N(0, s²):
    |ρ|√(2(1 − e^{−s²/2})) — ≈ |ρ|s for small s, → √2|ρ| (the bound itself is 2|ρ|)."""
    s = np.asarray(phase_std, float)
    return abs(rho) * np.sqrt(2.0 * (1.0 - np.exp(-0.5 * s * s)))


@dataclass(frozen=True)
class Envelope:
    """1σ of the predicted-position error over a horizon, resolved along / across the predicted track."""

    t: np.ndarray
    along: np.ndarray          # linearised, grows ≈ |ρ|σ_ω t without bound
    cross: np.ndarray          # linearised, stays bounded (centre and radius errors)
    vertical: np.ndarray
    horizontal: np.ndarray     # √(along² + cross²) = predicted_miss_sigma
    saturated: np.ndarray      # √(saturated_rms(ρ, along/|ρ|)² + cross²): the RMS of the true, bounded error
    bound: float               # 2|ρ|: two points of the same circle are never further apart
    rate: float                # |ρ|σ_ω, m/s


def prediction_envelope(q, P_q, t) -> Envelope:
    q = np.asarray(q, float)
    t = np.atleast_1d(np.asarray(t, float))
    P = prediction_covariance(q, P_q, t)
    psi = q[3] + q[4] / q[5] * t
    ea = np.stack([np.cos(psi), np.sin(psi)], axis=1)
    ec = np.stack([-np.sin(psi), np.cos(psi)], axis=1)
    H = P[:, :2, :2]
    along = np.sqrt(np.maximum(np.einsum("ti,tij,tj->t", ea, H, ea), 0.0))
    cross = np.sqrt(np.maximum(np.einsum("ti,tij,tj->t", ec, H, ec), 0.0))
    # The along-track error is arc length: as a phase error along/|ρ| it saturates on the circle.
    sat = np.sqrt(saturated_rms(q[5], along / abs(q[5])) ** 2 + cross ** 2)
    return Envelope(t=t, along=along, cross=cross, vertical=np.sqrt(np.maximum(P[:, 2, 2], 0.0)),
                    horizontal=np.sqrt(np.maximum(H[:, 0, 0] + H[:, 1, 1], 0.0)), saturated=sat,
                    bound=2.0 * abs(float(q[5])), rate=along_track_rate(q, P_q))


def monte_carlo_prediction(q, P_q, t, runs: int, seed: int) -> np.ndarray:
    """Errors circle.position(q_i, t) − circle.position(q, t) for q_i ~ N(q, P_q), shape (runs, len(t), 3)."""
    q = np.asarray(q, float)
    gen = rng.stream(seed, "error_analysis.prediction")
    draws = gen.multivariate_normal(q, np.asarray(P_q, float), size=runs, method="cholesky")
    ref = circle.position(q, t)
    return np.stack([circle.position(qi, t) - ref for qi in draws])
