"""The drift: a constant-bank turn in a moving air mass.

The aircraft flies the circle of :mod:`roost.circle` relative to the air — yaw φ = ψ0 + ω t,
ω = v / ρ, v its airspeed — while the air moves with the steady wind w = (w_x, w_y), so over the
ground it draws a trochoid:

    x = x0 + ρ (sin φ − sin ψ0) + w_x t,   y = y0 + ρ (cos ψ0 − cos φ) + w_y t,   z = z0,
    ψ = φ,   v_x = v cos φ + w_x,   v_y = v sin φ + w_y.

q = (x0, y0, z0, ψ0, v, ρ, w_x, w_y). With w = 0 it is the circle.
"""

from __future__ import annotations

import math

import numpy as np

PARAMS = ("x0", "y0", "z0", "psi0", "v", "rho", "wx", "wy")


def evaluate(q, t, jacobian: bool = True):
    """Channels [x, y, z, ψ, v_x, v_y, v_z, φ] (N, 8) and their derivatives by q (N, 8, 8)."""
    x0, y0, z0, psi0, v, rho, wx, wy = (float(a) for a in q)
    t = np.atleast_1d(np.asarray(t, float))
    w = v / rho
    phi = psi0 + w * t
    s, c = np.sin(phi), np.cos(phi)
    s0, c0 = math.sin(psi0), math.cos(psi0)
    n = t.size
    H = np.empty((n, 8))
    H[:, 0] = x0 + rho * (s - s0) + wx * t
    H[:, 1] = y0 + rho * (c0 - c) + wy * t
    H[:, 2] = z0
    H[:, 3] = phi
    H[:, 4] = v * c + wx
    H[:, 5] = v * s + wy
    H[:, 6] = 0.0
    H[:, 7] = phi
    if not jacobian:
        return H, None
    J = np.zeros((n, 8, 8))
    J[:, 0, 0] = 1.0
    J[:, 0, 3] = rho * (c - c0)
    J[:, 0, 4] = t * c
    J[:, 0, 5] = (s - s0) - w * t * c
    J[:, 0, 6] = t
    J[:, 1, 1] = 1.0
    J[:, 1, 3] = rho * (s - s0)
    J[:, 1, 4] = t * s
    J[:, 1, 5] = (c0 - c) - w * t * s
    J[:, 1, 7] = t
    J[:, 2, 2] = 1.0
    J[:, 3, 3] = 1.0
    J[:, 3, 4] = t / rho
    J[:, 3, 5] = -w * t / rho
    # v_x = v cos φ + w_x, v_y = v sin φ + w_y, with ∂φ/∂(ψ0, v, ρ) = (1, t/ρ, −ω t/ρ)
    J[:, 4, 3] = -v * s
    J[:, 4, 4] = c - v * s * t / rho
    J[:, 4, 5] = v * s * w * t / rho
    J[:, 4, 6] = 1.0
    J[:, 5, 3] = v * c
    J[:, 5, 4] = s + v * c * t / rho
    J[:, 5, 5] = -v * c * w * t / rho
    J[:, 5, 7] = 1.0
    J[:, 7] = J[:, 3]
    return H, J


def kinematics(q, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Position, ground velocity and acceleration, each (N, 3)."""
    _, _, _, _, v, rho, _, _ = (float(a) for a in q)
    H, _ = evaluate(q, t, jacobian=False)
    phi = H[:, 7]
    w = v / rho
    zero = np.zeros_like(phi)
    acc = np.stack([-v * w * np.sin(phi), v * w * np.cos(phi), zero], axis=1)
    return H[:, :3].copy(), np.column_stack([H[:, 4:6], zero]), acc
