"""The drone's point-mass model (docs/problem.md), shared by the simulator and the filter.

    ṙ = v,  v̇ = u − C_d v + w,   Y = r + ε

State X = [r; v] in the mission frame. w is white acceleration noise of spectral density q² per axis
(``accel_noise_density`` = q, m/s²/√Hz): it stands for gusts and model error. The simulator draws
w from the very covariance the filter assumes, so a consistent filter is a testable claim (NEES).

The filter may also carry an acceleration disturbance d (``DisturbedPointMass``, scenario key
``guidance.disturbance``): gusts are not white but correlated over seconds, per axis first-order
Gauss–Markov as the simulator's wind (sitl.wind),

    ṙ = v,  v̇ = u − C_d v + d + w,  ḋ = −d/τ + √(2/τ) σ η,   X = [r; v; d],

so that E[d(t) d(t+s)] = σ² e^{−|s|/τ}. Both models are discretised by the same roost.lti.

The simulator steps the true drone four times per control tick, so ``PointMass.propagate`` (and
``step``, one step of it) is a compiled kernel (roost.jit): plain loops over Φ, Γ and the noise's
Cholesky factor. Its sums run in index order, so they agree with a matrix product to rounding, not
necessarily to the last bit.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from roost import jit, lti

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
        return self.propagate(x, u, dt, None if noise is None else np.asarray(noise, float).reshape(1, 6), 1)[1]

    def propagate(self, x: np.ndarray, u: np.ndarray, dt: float, noise: np.ndarray | None = None,
                  steps: int | None = None) -> np.ndarray:
        """The states after each of ``steps`` exact steps of ``dt`` from x: shape (steps + 1, 6), row 0
        being x. u is held over every step (shape (3,)) or is one row per step ((steps, 3)); noise[k]
        is step k's standard-normal 6-vector (None for none). ``steps`` defaults to len(noise) or 1."""
        phi, gamma, chol = _step_matrices(self.drag, self.accel_noise_density, dt)
        u = np.asarray(u, dtype=float)
        if steps is None:
            steps = len(u) if u.ndim == 2 else 1 if noise is None else len(noise)
        if noise is None or chol is None:
            chol, noise = _NO_CHOL, _NO_NOISE
        noise = np.ascontiguousarray(noise, dtype=float)
        rows = u.reshape(-1, 3).shape[0]
        # The kernel does not check its indices: a short u or noise would be read past its end.
        if rows not in (1, steps) or (noise.shape[0] and noise.shape != (steps, 6)):
            raise ValueError(f"propagate: {steps} steps need u of 1 or {steps} rows and noise of ({steps}, 6), "
                             f"got {rows} rows and {noise.shape}")
        out = np.empty((steps + 1, 6))
        _propagate(phi, gamma, chol, np.asarray(x, dtype=float), u.reshape(-1, 3), noise, out)
        return out


def disturbance_matrices(drag: float, tau) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, C) of the model with the disturbance state: 9×9, 9×3, 3×9."""
    A = np.zeros((9, 9))
    A[:6, :6] = matrices(drag)[0]
    A[3:6, 6:] = I3
    A[6:, 6:] = -np.diag(1.0 / np.asarray(tau, float))
    B = np.zeros((9, 3))
    B[3:6] = I3
    return A, B, _C9


_C9 = np.hstack([I3, Z3, Z3])
_C9.setflags(write=False)


def disturbance_noise_psd(accel_noise_density: float, tau, accel_std) -> np.ndarray:
    """Q_c of [r; v; d]: the white noise on v, and 2σ²/τ on d (its stationary variance is then σ²)."""
    Qc = np.zeros((9, 9))
    Qc[:6, :6] = process_noise_psd(accel_noise_density)
    Qc[6:, 6:] = np.diag(2.0 * np.asarray(accel_std, float) ** 2 / np.asarray(tau, float))
    return Qc


@lru_cache(maxsize=64)
def _discrete_disturbed(drag: float, q: float, tau: tuple, std: tuple, dt: float) -> lti.Discrete:
    A, B, _ = disturbance_matrices(drag, tau)
    return lti.discretise(A, B, disturbance_noise_psd(q, tau, std), dt)


@dataclass(frozen=True)
class DisturbedPointMass:
    """The filter's model [r; v; d] (module docstring): ``tau`` and ``accel_std`` per axis (s, m/s²)."""

    drag: float
    accel_noise_density: float
    tau: tuple[float, float, float]
    accel_std: tuple[float, float, float]

    @property
    def A(self) -> np.ndarray:
        return disturbance_matrices(self.drag, self.tau)[0]

    @property
    def B(self) -> np.ndarray:
        return disturbance_matrices(self.drag, self.tau)[1]

    @property
    def C(self) -> np.ndarray:
        return _C9

    @property
    def Qc(self) -> np.ndarray:
        return disturbance_noise_psd(self.accel_noise_density, self.tau, self.accel_std)

    @property
    def stationary_cov(self) -> np.ndarray:
        """diag σ²: the covariance of d in its stationary law (the filter's prior on it)."""
        return np.asarray(self.accel_std, float) ** 2

    def discrete(self, dt: float) -> lti.Discrete:
        return _discrete_disturbed(float(self.drag), float(self.accel_noise_density),
                                   tuple(map(float, self.tau)), tuple(map(float, self.accel_std)), float(dt))


_NO_CHOL = np.zeros((6, 6))
_NO_NOISE = np.zeros((0, 6))


@jit.kernel
def _propagate(phi, gamma, chol, x, u, noise, out):
    """out[0] = x, out[k+1] = (Φ out[k] + Γ u[k]) + L noise[k]: u of one row is held over every step;
    without noise rows the last term is left out."""
    n = phi.shape[0]
    for i in range(n):
        out[0, i] = x[i]
    noisy = noise.shape[0] > 0
    for k in range(out.shape[0] - 1):
        uk = u[k] if u.shape[0] > 1 else u[0]
        for i in range(n):
            a = 0.0
            for j in range(n):
                a += phi[i, j] * out[k, j]
            b = 0.0
            for j in range(uk.shape[0]):
                b += gamma[i, j] * uk[j]
            a += b
            if noisy:
                c = 0.0
                for j in range(i + 1):   # L is lower-triangular
                    c += chol[i, j] * noise[k, j]
                a += c
            out[k + 1, i] = a


@lru_cache(maxsize=64)
def _step_matrices(drag: float, q: float, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    d = _discrete(float(drag), float(q), float(dt))
    chol = np.ascontiguousarray(_chol(float(drag), float(q), float(dt))) if q > 0 else None
    return np.ascontiguousarray(d.phi), np.ascontiguousarray(d.gamma), chol


@lru_cache(maxsize=64)
def _chol(drag: float, q: float, dt: float) -> np.ndarray:
    return np.linalg.cholesky(_discrete(drag, q, dt).qd)
