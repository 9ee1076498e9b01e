"""Linear time-invariant helpers shared by the drone's simulator and its Kalman filter.

The drone's point-mass model (docs/problem.md) is LTI; the simulator and the filter must discretise
it the same, exact way: Φ = e^{AT}, Γ = ∫₀ᵀ e^{As} ds B for a zero-order-hold input, and the process
noise covariance Q_d = ∫₀ᵀ e^{As} Q_c e^{Aᵀs} ds by Van Loan's method — not Φ = I + AT (the worked answer's
Euler step), which is only first-order accurate and mis-states the noise.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm


@dataclass(frozen=True)
class Discrete:
    phi: np.ndarray    # state transition e^{AT}
    gamma: np.ndarray  # zero-order-hold input matrix
    qd: np.ndarray     # process noise covariance over one step
    dt: float


def discretise(A: np.ndarray, B: np.ndarray, Qc: np.ndarray, dt: float) -> Discrete:
    """Exact ZOH discretisation of ẋ = Ax + Bu + w, E[w wᵀ] = Q_c δ(τ), over a step ``dt``."""
    n, m = B.shape
    # Input: expm([[A, B], [0, 0]] dt) = [[Φ, Γ], [0, I]].
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A
    M[:n, n:] = B
    E = expm(M * dt)
    phi, gamma = E[:n, :n], E[:n, n:]
    # Van Loan: expm([[-A, Qc], [0, Aᵀ]] dt) = [[·, Φ⁻¹Q_d], [0, Φᵀ]].
    V = np.zeros((2 * n, 2 * n))
    V[:n, :n] = -A
    V[:n, n:] = Qc
    V[n:, n:] = A.T
    F = expm(V * dt)
    qd = F[n:, n:].T @ F[:n, n:]
    qd = 0.5 * (qd + qd.T)
    return Discrete(phi=phi, gamma=gamma, qd=qd, dt=float(dt))
