"""The drone's point-mass model (docs/problem.md), shared by the simulator and the filter.

    ṙ = v,  v̇ = u − C_d v + w,   Y = r + ε

State X = [r; v] in the seed frame. w is white acceleration noise of spectral density q² per axis
(``accel_noise_density`` = q, m/s²/√Hz): it stands for gusts and model error. The simulator draws
w from the very covariance the filter assumes, so a consistent filter is a testable claim (NEES).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from roost import lti

I3 = np.eye(3)
Z3 = np.zeros((3, 3))


def matrices(drag: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, C) of eq. 3–4: 6×6, 6×3, 3×6."""
    A = np.block([[Z3, I3], [Z3, -drag * I3]])
    B = np.vstack([Z3, I3])
    C = np.hstack([I3, Z3])
    return A, B, C


_C = np.hstack([I3, Z3])
_C.setflags(write=False)


def process_noise_psd(accel_noise_density: float) -> np.ndarray:
    """Q_c of the state: white noise enters the velocity only."""
    Qc = np.zeros((6, 6))
    Qc[3:, 3:] = accel_noise_density ** 2 * I3
    return Qc


@lru_cache(maxsize=64)
def _discrete(drag: float, q: float, dt: float) -> lti.Discrete:
    A, B, _ = matrices(drag)
    return lti.discretise(A, B, process_noise_psd(q), dt)


@dataclass(frozen=True)
class PointMass:
    drag: float
    accel_noise_density: float

    @property
    def A(self) -> np.ndarray:
        return matrices(self.drag)[0]

    @property
    def B(self) -> np.ndarray:
        return matrices(self.drag)[1]

    @property
    def C(self) -> np.ndarray:
        return _C     # the same for every drag; read-only, shared (the filter reads it per fix)

    @property
    def Qc(self) -> np.ndarray:
        return process_noise_psd(self.accel_noise_density)

    def discrete(self, dt: float) -> lti.Discrete:
        return _discrete(float(self.drag), float(self.accel_noise_density), float(dt))

    def step(self, x: np.ndarray, u: np.ndarray, dt: float, noise: np.ndarray | None = None) -> np.ndarray:
        """Exact step with u held over ``dt``; ``noise`` is a standard-normal 6-vector (or None for none)."""
        phi, gamma, chol = _step_matrices(self.drag, self.accel_noise_density, dt)
        out = phi @ x + gamma @ u
        if noise is not None and self.accel_noise_density > 0:
            out += chol @ noise
        return out


@lru_cache(maxsize=64)
def _step_matrices(drag: float, q: float, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    d = _discrete(float(drag), float(q), float(dt))
    return d.phi, d.gamma, (_chol(float(drag), float(q), float(dt)) if q > 0 else None)


@lru_cache(maxsize=64)
def _chol(drag: float, q: float, dt: float) -> np.ndarray:
    return np.linalg.cholesky(_discrete(drag, q, dt).qd)
