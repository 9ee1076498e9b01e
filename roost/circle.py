"""The aircraft's loiter circle (seed 000, Problem 1a; SPEC §2).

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
    x0, y0, z0, psi0, v, rho = (float(a) for a in q)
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
