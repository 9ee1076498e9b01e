"""The drone's Kalman filter (docs/problem.md, Problem 3): continuous design, sampled-data implementation.

Continuous design. With X = [r; v], Ẋ = AX + Bu + w, Y = CX + ε (roost.pointmass), E[w wᵀ] = Q_c δ,
E[ε εᵀ] = R_c δ, the covariance obeys the Riccati equation

    Ṗ = AP + PAᵀ + Q_c − P Cᵀ R_c⁻¹ C P,   K = P Cᵀ R_c⁻¹,

and with process noise present (Q_c ≠ 0) it converges to the stabilising solution of the algebraic
equation (``steady_state``, from scipy.linalg.solve_continuous_are). With Q_c = 0 there is no such
solution: the pair (A, Q_c^½) is not stabilisable (A's eigenvalues at 0 are untouched by noise), P(t)
decays to 0 (for a double integrator P_rr → 4R_c/t, P_vv → 12R_c/t³) and so does the gain — the filter
ends up trusting its model completely. That is why the seed's "P_δX = 0" is a degenerate limit, not an
answer.

Sampled-data implementation. GPS gives r + ε_k at ``gps.rate_hz`` with E[ε_k ε_kᵀ] = R_ε (a discrete
covariance, m²); between fixes the state is propagated with the exact Φ, Γ and Van Loan Q_d of
roost.lti. The continuous-equivalent measurement density of a sampler at period T is R_c = R_ε T.

With a roost.pointmass.DisturbedPointMass the state is [r; v; d], d the Gauss–Markov acceleration
disturbance, started from its stationary law (d̂ = 0, P_dd = diag σ²); the same predict and update.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_continuous_are

from roost.pointmass import DisturbedPointMass, PointMass


class NoSteadyState(ValueError):
    """The algebraic Riccati equation has no stabilising solution (e.g. zero process noise)."""


def steady_state(model: PointMass, R_c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(P∞, K∞) of the continuous filter for measurement noise density R_c (m²·s)."""
    if model.accel_noise_density <= 0:
        raise NoSteadyState(
            "zero process noise: P(t) -> 0 and the Kalman gain decays to 0; there is no stabilising "
            "steady-state gain (use the time-varying filter)")
    A, _, C = model.A, model.B, model.C
    P = solve_continuous_are(A.T, C.T, model.Qc, R_c)
    P = 0.5 * (P + P.T)
    return P, P @ C.T @ np.linalg.inv(R_c)


def riccati(model: PointMass, R_c: np.ndarray, P0: np.ndarray, t: np.ndarray) -> np.ndarray:
    """P(t) of the continuous filter from P(0) = P0, at the times ``t`` (shape (len(t), 6, 6))."""
    from scipy.integrate import solve_ivp   # design-time only: keep it out of the services' start-up
    A, C, Qc = model.A, model.C, model.Qc
    Rinv = np.linalg.inv(R_c)

    def rhs(_, p):
        P = p.reshape(6, 6)
        dP = A @ P + P @ A.T + Qc - P @ C.T @ Rinv @ C @ P
        return dP.ravel()

    sol = solve_ivp(rhs, (0.0, float(t[-1])), P0.ravel(), t_eval=t, rtol=1e-9, atol=1e-12, method="LSODA")
    return sol.y.T.reshape(-1, 6, 6)


def continuous_measurement_density(R_eps: np.ndarray, rate_hz: float) -> np.ndarray:
    """R_c = R_ε T: the spectral density whose continuous filter a sampler at ``rate_hz`` approximates."""
    return np.asarray(R_eps, dtype=float) / rate_hz


@dataclass
class KalmanFilter:
    """Sampled-data filter: exact prediction between fixes, Joseph-form update at each fix."""

    model: PointMass | DisturbedPointMass
    R: np.ndarray      # R_ε, discrete measurement covariance, m²
    x: np.ndarray      # X̂ = [r̂; v̂] (or [r̂; v̂; d̂])
    P: np.ndarray      # its covariance

    @classmethod
    def from_initial(cls, model: PointMass | DisturbedPointMass, R: np.ndarray, r0, v0, Pr0_diag,
                     Pv0_diag) -> "KalmanFilter":
        x = [np.asarray(r0, float), np.asarray(v0, float)]
        P = [np.asarray(Pr0_diag, float), np.asarray(Pv0_diag, float)]
        if isinstance(model, DisturbedPointMass):
            x.append(np.zeros(3))
            P.append(model.stationary_cov)
        return cls(model=model, R=np.asarray(R, float), x=np.concatenate(x), P=np.diag(np.concatenate(P)))

    def predict(self, u: np.ndarray, dt: float) -> None:
        if dt <= 0:
            return
        d = self.model.discrete(dt)
        self.x = d.phi @ self.x + d.gamma @ np.asarray(u, float)
        P = d.phi @ self.P @ d.phi.T + d.qd
        self.P = 0.5 * (P + P.T)

    def update(self, y: np.ndarray) -> float:
        """Fuse a position fix; returns the normalised innovation squared (χ²₃ when consistent)."""
        C = self.model.C
        innovation = np.asarray(y, float) - self.x[:3]
        S = self.P[:3, :3] + self.R
        K = np.linalg.solve(S, self.P[:3, :]).T   # P Cᵀ S⁻¹ (S symmetric)
        self.x = self.x + K @ innovation
        IKC = np.eye(self.x.size) - K @ C
        P = IKC @ self.P @ IKC.T + K @ self.R @ K.T
        self.P = 0.5 * (P + P.T)
        return float(innovation @ np.linalg.solve(S, innovation))

    @property
    def position_sigma(self) -> float:
        """RMS position uncertainty √trace(P_rr), m."""
        P = self.P
        return math.sqrt(P[0, 0] + P[1, 1] + P[2, 2])   # trace of P_rr, without np.trace's overhead
