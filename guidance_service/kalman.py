"""The drone's Kalman filter (docs/problem.md, Problem 3): continuous design, sampled-data implementation.

Continuous design. With X = [r; v], Ẋ = AX + Bu + w, Y = CX + ε (roost.pointmass), E[w wᵀ] = Q_c δ,
E[ε εᵀ] = R_c δ, the covariance obeys the Riccati equation

    Ṗ = AP + PAᵀ + Q_c − P Cᵀ R_c⁻¹ C P,   K = P Cᵀ R_c⁻¹,

and with process noise present (Q_c ≠ 0) it converges to the stabilising solution of the algebraic
equation (``steady_state``, from scipy.linalg.solve_continuous_are). With Q_c = 0 there is no such
solution: the pair (A, Q_c^½) is not stabilisable (A's eigenvalues at 0 are untouched by noise), P(t)
decays to 0 (for a double integrator P_rr → 4R_c/t, P_vv → 12R_c/t³) and so does the gain — the filter
ends up trusting its model completely. That is why the worked answer's "P_δX = 0" is a degenerate limit, not an
answer.

Sampled-data implementation. GPS gives r + ε_k at ``gps.rate_hz`` with E[ε_k ε_kᵀ] = R_ε (a discrete
covariance, m²); between fixes the state is propagated with the exact Φ, Γ and Van Loan Q_d of
roost.lti. The continuous-equivalent measurement density of a sampler at period T is R_c = R_ε T.

With a roost.pointmass.DisturbedPointMass the state is [r; v; d], d the Gauss–Markov acceleration
disturbance, started from its stationary law (d̂ = 0, P_dd = diag σ²); the same predict and update.

Both steps run at the control rate, so they are numba kernels with explicit loops (``predict_kernel``,
``update_kernel``): a handful of 6×6 or 9×9 products, where numpy's per-call overhead was most of the
cost. They are cached on disk (``cache=True``, in ``__pycache__`` beside this file), so only the first
process after an edit compiles them. tests/guidance_service/test_kalman.py holds them to the numpy formulas.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba
import numpy as np
from numba.extending import register_jitable as jitable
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


@numba.njit(cache=True)
def predict_kernel(x, P, M, u):
    """x ← Φx + Γu, P ← sym(Φ P Φᵀ + Q_d), in place; M = [Φ Γ Q_d] (n × (2n + m), ``transition``)."""
    n = x.size
    m = M.shape[1] - 2 * n
    xn = np.empty(n)
    for i in range(n):
        s = 0.0
        for j in range(n):
            s += M[i, j] * x[j]
        g = 0.0
        for j in range(m):
            g += M[i, n + j] * u[j]
        xn[i] = s + g
    for i in range(n):
        x[i] = xn[i]
    _abt_plus_into(_ab(M, P), M, M, n + m, P)   # Φ is M's first n columns, Q_d from column n + m


@jitable
def _ab(A, B):
    """A B (n × n, n = B's size; A may have more columns) as a new array."""
    n = B.shape[0]
    out = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            s = 0.0
            for k in range(n):
                s += A[i, k] * B[k, j]
            out[i, j] = s
    return out


@jitable
def _abt_plus_into(A, B, Q, q0, out):
    """out ← sym(A Bᵀ + Q[:, q0:q0 + n]) (n × n, n = out's size; B may have more columns)."""
    n = out.shape[0]
    for i in range(n):
        for j in range(n):
            s = 0.0
            for k in range(n):
                s += A[i, k] * B[j, k]
            out[i, j] = s + Q[i, q0 + j]
    for i in range(n):
        for j in range(i + 1, n):
            a = 0.5 * (out[i, j] + out[j, i])
            out[i, j] = a
            out[j, i] = a


def transition(d) -> np.ndarray:
    """[Φ Γ Q_d] of a roost.lti.Discrete, one array: the predict kernel's one argument for the model."""
    return np.ascontiguousarray(np.hstack([d.phi, d.gamma, d.qd]))


@jitable
def _cholesky3(S):
    """Lower-triangular L with L Lᵀ = S, for the 3×3 SPD innovation covariance."""
    l00 = math.sqrt(S[0, 0])
    l10 = S[1, 0] / l00
    l20 = S[2, 0] / l00
    l11 = math.sqrt(S[1, 1] - l10 * l10)
    l21 = (S[2, 1] - l20 * l10) / l11
    l22 = math.sqrt(S[2, 2] - l20 * l20 - l21 * l21)
    return l00, l10, l20, l11, l21, l22


@jitable
def _solve3(L, b0, b1, b2):
    """S⁻¹ b from S's Cholesky factor: forward, then back substitution."""
    l00, l10, l20, l11, l21, l22 = L
    z0 = b0 / l00
    z1 = (b1 - l10 * z0) / l11
    z2 = (b2 - l20 * z0 - l21 * z1) / l22
    y2 = z2 / l22
    y1 = (z1 - l21 * y2) / l11
    y0 = (z0 - l10 * y1 - l20 * y2) / l00
    return y0, y1, y2


@numba.njit(cache=True)
def update_kernel(x, P, R, y):
    """The Joseph-form update with a position fix y (C = [I₃ 0]), x and P in place; returns the NIS.

    K = P Cᵀ S⁻¹ with S = C P Cᵀ + R (SPD: solved by Cholesky), P⁺ = sym((I − KC) P (I − KC)ᵀ + K R Kᵀ),
    NIS = νᵀ S⁻¹ ν for the innovation ν = y − C x."""
    n = x.size
    S = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            S[i, j] = P[i, j] + R[i, j]
    L = _cholesky3(S)
    K = np.empty((n, 3))
    for i in range(n):   # row i of K is S⁻¹ P[:3, i] (S symmetric)
        K[i, 0], K[i, 1], K[i, 2] = _solve3(L, P[0, i], P[1, i], P[2, i])
    v0, v1, v2 = y[0] - x[0], y[1] - x[1], y[2] - x[2]
    for i in range(n):
        x[i] += K[i, 0] * v0 + K[i, 1] * v1 + K[i, 2] * v2
    IKC = np.eye(n)
    for i in range(n):
        for j in range(3):
            IKC[i, j] -= K[i, j]
    KRK = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            s = 0.0
            for k in range(3):
                s += K[i, k] * (K[j, 0] * R[k, 0] + K[j, 1] * R[k, 1] + K[j, 2] * R[k, 2])
            KRK[i, j] = s
    _abt_plus_into(_ab(IKC, P), IKC, KRK, 0, P)
    w0, w1, w2 = _solve3(L, v0, v1, v2)
    return v0 * w0 + v1 * w1 + v2 * w2


def warm_up() -> None:
    """Run both kernels once on scratch arrays, so that they are compiled (or loaded from the disk
    cache) now and not in the first control tick: the first call in a process costs about 0.2 s with
    the cache and seconds without, and the drone flies on without a setpoint after 0.5 s."""
    n = 6
    x, P = np.zeros(n), np.eye(n)
    predict_kernel(x, P, np.hstack([np.eye(n), np.zeros((n, 3)), np.zeros((n, n))]), np.zeros(3))
    update_kernel(x, P, np.eye(3), np.zeros(3))


@dataclass
class KalmanFilter:
    """Sampled-data filter: exact prediction between fixes, Joseph-form update at each fix.

    ``predict`` and ``update`` write into ``x`` and ``P`` in place (a new array per step cost more than
    the step's arithmetic): copy them to keep a value."""

    model: PointMass | DisturbedPointMass
    R: np.ndarray      # R_ε, discrete measurement covariance, m²
    x: np.ndarray      # X̂ = [r̂; v̂] (or [r̂; v̂; d̂])
    P: np.ndarray      # its covariance
    _transitions: dict = field(default_factory=dict, repr=False, compare=False)   # dt → [Φ Γ Q_d]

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
        M = self._transitions.get(dt)
        if M is None:
            # A few distinct steps recur (the control period, and its neighbours in the last bits of
            # the sim clock's sums): keep their matrices at hand, boundedly.
            if len(self._transitions) >= 64:
                self._transitions.clear()
            M = self._transitions[dt] = transition(self.model.discrete(dt))
        predict_kernel(self.x, self.P, M, np.asarray(u, float))

    def update(self, y: np.ndarray) -> float:
        """Fuse a position fix; returns the normalised innovation squared (χ²₃ when consistent)."""
        return update_kernel(self.x, self.P, self.R, np.asarray(y, float))

    @property
    def position_sigma(self) -> float:
        """RMS position uncertainty √trace(P_rr), m."""
        P = self.P
        return math.sqrt(P[0, 0] + P[1, 1] + P[2, 2])   # trace of P_rr, without np.trace's overhead
