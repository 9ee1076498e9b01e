"""The aircraft's loiter circle (docs/problem.md, Problem 1a; "Frames and models").

q = (x0, y0, z0, ψ0, v, ρ) is the aircraft's state at t = 0 (also when a history starts later):

    φ(t) = ψ0 + ω t,  ω = v / ρ
    x(t) = x0 + ρ (sin φ − sin ψ0)
    y(t) = y0 + ρ (cos ψ0 − cos φ)
    z(t) = z0
    ψ(t) = φ(t)

ρ is signed: ρ > 0 turns right (clockwise seen from above, ψ increasing), ρ < 0 turns left. The
circle's centre is (x0 − ρ sin ψ0, y0 + ρ cos ψ0) and its radius |ρ|.

Everything here is vectorised over t and I/O-free; the simulator, the estimator, the guidance
feed-forward and the prediction-error analysis all call it.
"""

from __future__ import annotations

import math

import numpy as np

PARAMS = ("x0", "y0", "z0", "psi0", "v", "rho")
CHANNELS = ("x", "y", "z", "psi")


def wrap_angle(a):
    """Wrap to (−π, π]."""
    if type(a) is float or type(a) is np.float64:    # scalar fast path, the same arithmetic as np.mod
        w = (a + math.pi) % (2 * math.pi) - math.pi
        return math.pi if w == -math.pi else float(w)
    w = np.mod(np.asarray(a, dtype=float) + math.pi, 2 * math.pi) - math.pi
    w = np.where(w == -math.pi, math.pi, w)
    return w if np.ndim(w) else float(w)


def measure(q, t) -> np.ndarray:
    """Noise-free measurement h(q, t) = [x, y, z, ψ] (ψ unwrapped), shape (len(t), 4)."""
    x0, y0, z0, psi0, v, rho = q
    t = np.atleast_1d(np.asarray(t, dtype=float))
    phi = psi0 + (v / rho) * t
    out = np.empty((t.size, 4))
    out[:, 0] = x0 + rho * (np.sin(phi) - math.sin(psi0))
    out[:, 1] = y0 + rho * (math.cos(psi0) - np.cos(phi))
    out[:, 2] = z0
    out[:, 3] = phi
    return out


def jacobian(q, t) -> np.ndarray:
    """∂h/∂q, shape (len(t), 4, 6): rows x, y, z, ψ; columns x0, y0, z0, ψ0, v, ρ."""
    _, _, _, psi0, v, rho = q
    t = np.atleast_1d(np.asarray(t, dtype=float))
    w = v / rho
    phi = psi0 + w * t
    s, c = np.sin(phi), np.cos(phi)
    s0, c0 = math.sin(psi0), math.cos(psi0)
    J = np.zeros((t.size, 4, 6))
    J[:, 0, 0] = 1.0
    J[:, 0, 3] = rho * (c - c0)
    J[:, 0, 4] = t * c
    J[:, 0, 5] = (s - s0) - w * t * c
    J[:, 1, 1] = 1.0
    J[:, 1, 3] = rho * (s - s0)
    J[:, 1, 4] = t * s
    J[:, 1, 5] = (c0 - c) - w * t * s
    J[:, 2, 2] = 1.0
    J[:, 3, 3] = 1.0
    J[:, 3, 4] = t / rho
    J[:, 3, 5] = -w * t / rho
    return J


def measure_and_jacobian(q, t, scale=None) -> tuple[np.ndarray, np.ndarray]:
    """h(q, t) (N, 4) and ∂h/∂q (N, 4, 6) together, rows scaled by ``scale`` (4,) per channel if given:
    :func:`measure` and :func:`jacobian` in one pass (one sin and one cos per sample). For repeated
    evaluations at the same times use :class:`Evaluator`, which also reuses its arrays."""
    h, J = Evaluator(t, scale)(q)
    return h, J


class Evaluator:
    """Fused h(q, t) and ∂h/∂q at fixed sample times t, written into arrays allocated once.

    ``scale`` (4,), optional, multiplies each channel's row of h and of ∂h/∂q (whitening: 1/σ).
    Everything lives in one buffer ``buf`` (7, 4, N): buf[p, c, i] = scale_c ∂h_c(q, t_i)/∂q_p for
    p < 6, and buf[6, c, i] = scale_c h_c(q, t_i), so that each (parameter, channel) row is contiguous
    and x and y are computed together. The entries of ∂h/∂q that do not depend on q (the zeros and
    ∂(x, y, z, ψ)/∂(x0, y0, z0, ψ0) = I) are written once, here; a caller may reuse buf[6] between
    calls (the estimator keeps its residual there, so that [J | r] is one array) but must leave the
    rest alone. A call returns views (N, 4) and (N, 4, 6) of ``buf``, overwritten by the next call.
    """

    def __init__(self, t, scale=None):
        n = np.size(t)
        b = self.buf = np.zeros((7, 4, n))
        self.h = b[6].T
        self.J = b[:6].transpose(2, 1, 0)
        # Scratch rows, and every view the evaluation writes through, made once (a view costs as
        # much as a small ufunc call).
        self._phi = np.empty(n)
        self._sc = np.empty((2, n))                # sin φ, cos φ
        self._sin, self._cos = self._sc
        self._u = self._sc[::-1]                   # cos φ, sin φ
        self._d = np.empty((2, n))                 # sin φ − sin ψ0, cos φ − cos ψ0
        self._d_rev = self._d[::-1]
        self._col = np.empty((2, 6))               # (x, y) coefficients, as columns
        self._c_sc0, self._c_kr_sign, self._c_kxy0, self._c_kr, self._ksign, self._k2 = (
            self._col[:, j:j + 1] for j in range(6))
        self._kt = np.empty((2, n))                # scale_c · t for x, y
        self._h_xy, self._h_z, self._h_psi = b[6, :2], b[6, 2], b[6, 3]
        self._dpsi0_xy, self._dv_xy, self._drho_xy = b[3, :2], b[4, :2], b[5, :2]
        self._dv_psi, self._drho_psi = b[4, 3], b[5, 3]
        self._diag = [b[c, c] for c in range(4)]   # ∂h_c/∂q_c, the constant entries
        self.reset(t, scale)

    def reset(self, t, scale=None) -> None:
        """Re-target at other sample times (as many as before) and scale, reusing the arrays."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        if t.shape != self._phi.shape:
            raise ValueError(f"sample times must have shape {self._phi.shape}, got {t.shape}")
        k = [1.0] * 4 if scale is None else np.asarray(scale, dtype=float).reshape(4).tolist()
        self.t, self.scale = t, np.array(k)
        self._kx, self._ky, self._kz, self._kpsi = k
        for row, kc in zip(self._diag, k):
            row.fill(kc)
        col = self._col
        col[0, 4], col[1, 4] = k[0], -k[1]
        col[0, 5], col[1, 5] = k[0], k[1]
        np.multiply(self._k2, t, out=self._kt)

    def _position(self, x0, y0, z0, psi0, v, rho) -> float:
        """φ, sin φ, cos φ, and the scaled h; returns ω."""
        phi, d, col, kx, ky = self._phi, self._d, self._col, self._kx, self._ky
        w = v / rho
        np.multiply(self.t, w, out=phi)
        phi += psi0
        np.sin(phi, out=self._sin)
        np.cos(phi, out=self._cos)
        col[0, 0], col[1, 0] = math.sin(psi0), math.cos(psi0)
        col[0, 1], col[1, 1] = kx * rho, -ky * rho
        col[0, 2], col[1, 2] = kx * x0, ky * y0
        np.subtract(self._sc, self._c_sc0, out=d)
        # x − x0 = ρ (sin φ − sin ψ0), y − y0 = −ρ (cos φ − cos ψ0)
        np.multiply(d, self._c_kr_sign, out=self._h_xy)
        self._h_xy += self._c_kxy0
        self._h_z.fill(self._kz * z0)
        np.multiply(phi, self._kpsi, out=self._h_psi)
        return w

    def measure(self, q) -> np.ndarray:
        """Only the (scaled) h, into buf[6]; returns its (N, 4) view."""
        self._position(*(q.tolist() if isinstance(q, np.ndarray) else q))
        return self.h

    def __call__(self, q) -> tuple[np.ndarray, np.ndarray]:
        x0, y0, z0, psi0, v, rho = q.tolist() if isinstance(q, np.ndarray) else q
        w = self._position(x0, y0, z0, psi0, v, rho)
        col, d = self._col, self._d
        col[0, 3], col[1, 3] = self._kx * rho, self._ky * rho
        # ∂(x, y)/∂ψ0 = ρ (cos φ − cos ψ0, sin φ − sin ψ0)
        np.multiply(self._d_rev, self._c_kr, out=self._dpsi0_xy)
        # ∂(x, y)/∂v = t (cos φ, sin φ)
        np.multiply(self._u, self._kt, out=self._dv_xy)
        # ∂(x, y)/∂ρ = (sin φ − sin ψ0, cos ψ0 − cos φ) − ω t (cos φ, sin φ)
        #            = (h_xy − (x0, y0)) / ρ − ω ∂(x, y)/∂v
        np.multiply(self._dv_xy, w, out=self._drho_xy)
        np.multiply(d, self._ksign, out=d)
        np.subtract(d, self._drho_xy, out=self._drho_xy)
        # ∂ψ/∂v = t / ρ, ∂ψ/∂ρ = −ω t / ρ
        np.multiply(self.t, self._kpsi / rho, out=self._dv_psi)
        np.multiply(self._dv_psi, -w, out=self._drho_psi)
        return self.h, self.J


def measure_at(q, t: float) -> tuple[float, float, float, float]:
    """h(q, t) at one time, (x, y, z, ψ): the scalar fast path of :func:`measure`."""
    x0, y0, z0, psi0, v, rho = q.tolist() if isinstance(q, np.ndarray) else map(float, q)
    phi = psi0 + (v / rho) * t
    return (x0 + rho * (math.sin(phi) - math.sin(psi0)), y0 + rho * (math.cos(psi0) - math.cos(phi)), z0, phi)


def jacobian_at(q, t: float) -> np.ndarray:
    """∂h/∂q at one time, (4, 6): the scalar fast path of :func:`jacobian`."""
    _, _, _, psi0, v, rho = q.tolist() if isinstance(q, np.ndarray) else map(float, q)
    w = v / rho
    phi = psi0 + w * t
    s, c = math.sin(phi), math.cos(phi)
    s0, c0 = math.sin(psi0), math.cos(psi0)
    return np.array([[1.0, 0.0, 0.0, rho * (c - c0), t * c, (s - s0) - w * t * c],
                     [0.0, 1.0, 0.0, rho * (s - s0), t * s, (c0 - c) - w * t * s],
                     [0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
                     [0.0, 0.0, 0.0, 1.0, t / rho, -w * t / rho]])


def position(q, t) -> np.ndarray:
    """Aircraft position (x, y, z), shape (len(t), 3)."""
    return measure(q, t)[:, :3]


def kinematics(q, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Position, velocity and acceleration of the aircraft, each shape (len(t), 3)."""
    _, _, _, psi0, v, rho = q
    t = np.atleast_1d(np.asarray(t, dtype=float))
    w = v / rho
    phi = psi0 + w * t
    s, c = np.sin(phi), np.cos(phi)
    pos = measure(q, t)[:, :3]
    vel = np.stack([v * c, v * s, np.zeros_like(t)], axis=1)
    acc = np.stack([-v * w * s, v * w * c, np.zeros_like(t)], axis=1)
    return pos, vel, acc


def state_at(q, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Position, velocity and acceleration at one time, each shape (3,): the scalar fast path of
    :func:`kinematics` for per-step loops (the judge, the guidance tick)."""
    x0, y0, z0, psi0, v, rho = q.tolist() if isinstance(q, np.ndarray) else map(float, q)
    w = v / rho
    phi = psi0 + w * t
    s, c = math.sin(phi), math.cos(phi)
    pos = np.array([x0 + rho * (s - math.sin(psi0)), y0 + rho * (math.cos(psi0) - c), z0])
    return pos, np.array([v * c, v * s, 0.0]), np.array([-v * w * s, v * w * c, 0.0])


def centre(q) -> np.ndarray:
    """Centre of the circle (x, y)."""
    x0, y0, _, psi0, _, rho = q
    return np.array([x0 - rho * math.sin(psi0), y0 + rho * math.cos(psi0)])


def position_jacobian(q, t) -> np.ndarray:
    """∂(x, y, z)/∂q: G(t) of the prediction-error covariance G P_q Gᵀ, shape (len(t), 3, 6)."""
    return jacobian(q, t)[:, :3, :]
