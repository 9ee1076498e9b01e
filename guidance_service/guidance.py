"""The guidance law (docs/problem.md, Problem 4): feed-forward plus state feedback.

    u = u0(t) + F (X̂ − X_l(t)),   u0 = r̈_l + C_d ṙ_l,   |u| ≤ accel_limit

u0 makes the landing point's own motion a solution of the drone's dynamics (so a drone exactly on
X_l stays on it); F places the error dynamics δẊ = (A + BF) δX. F comes from LQR by default
(``lqr_gain``); ``pole_gain`` places the worked answer's slow poles for comparison. F here is the gain with the
sign of the worked answer's law (A + BF Hurwitz), i.e. F = −K for the usual u = −Kx.

The law runs every control tick: ``law`` and ``saturate3`` compute it on Python floats (numpy's
per-call overhead on 3- and 6-vectors was most of its cost), and ``command`` is that same formula on
arrays.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import solve_continuous_are

from roost.pointmass import PointMass

# The worked answer's poles (its `place(A, -B, poles)`): slow, kept for comparison only.
SLOW_POLES = (-0.1, -0.3, -0.12, -0.18, -0.45, -0.2)


def lqr(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(K, S, E) as python-control's ``lqr``: u = −Kx minimises ∫ xᵀQx + uᵀRu, E the closed-loop poles."""
    S = solve_continuous_are(A, B, Q, R)
    K = np.linalg.solve(R, B.T @ S)
    return K, S, np.linalg.eigvals(A - B @ K)


def lqr_gain(model: PointMass, position_weight: float = 1.0, velocity_weight: float = 1.0,
             accel_weight: float = 1.0) -> np.ndarray:
    """F (3×6) from LQR with Q = diag(q_r I, q_v I), R = r I."""
    Q = np.diag([position_weight] * 3 + [velocity_weight] * 3)
    K, _, _ = lqr(model.A, model.B, Q, accel_weight * np.eye(3))
    return -K


def pole_gain(model: PointMass, poles=SLOW_POLES) -> np.ndarray:
    """F (3×6) placing the eigenvalues of A + BF at ``poles``: axis i gets the pair (poles[2i], poles[2i+1]).

    With three inputs a gain for six poles is not unique, and a general-purpose placer's choice among
    them changes with its version (scipy 1.17's moved the report's slow-pole noise figure from 2.43×
    to 2.13×). The axes are decoupled, so place each pair on its own axis: for ẍ = u − C_d ẋ with
    u = f_r x + f_v ẋ the closed loop's characteristic polynomial is s² + (C_d − f_v) s − f_r, hence
    f_v = p₁ + p₂ + C_d and f_r = −p₁ p₂, the only decoupled gain for that pairing.
    """
    p = np.asarray(poles, dtype=float)
    if p.shape != (6,):
        raise ValueError(f"pole_gain: 6 poles needed, got {p.size}")
    F = np.zeros((3, 6))
    for i in range(3):
        p1, p2 = p[2 * i], p[2 * i + 1]
        F[i, i] = -p1 * p2
        F[i, 3 + i] = p1 + p2 + model.drag
    return F


def feedforward(vel_l: np.ndarray, acc_l: np.ndarray, drag: float) -> np.ndarray:
    """u0 = r̈_l + C_d ṙ_l: the input that keeps the drone on the landing point's trajectory."""
    return np.asarray(acc_l, float) + drag * np.asarray(vel_l, float)


def saturate3(u0: float, u1: float, u2: float, limit: float) -> tuple[float, float, float]:
    """Scale (u0, u1, u2) onto the ball |u| ≤ limit (keeps its direction)."""
    n = math.sqrt(u0 * u0 + u1 * u1 + u2 * u2)
    if n <= limit:
        return u0, u1, u2
    k = limit / n
    return u0 * k, u1 * k, u2 * k


def law(xhat, x_ref, u_ref, F_rows, limit: float) -> tuple[float, float, float]:
    """u = sat(u_ref + F (X̂ − X_ref)) on floats: X̂, X_ref sequences of 6, u_ref of 3, F as its rows."""
    x0, x1, x2, x3, x4, x5 = xhat
    r0, r1, r2, r3, r4, r5 = x_ref
    e0, e1, e2, e3, e4, e5 = x0 - r0, x1 - r1, x2 - r2, x3 - r3, x4 - r4, x5 - r5
    f, g, h = F_rows
    return saturate3(u_ref[0] + (f[0] * e0 + f[1] * e1 + f[2] * e2 + f[3] * e3 + f[4] * e4 + f[5] * e5),
                     u_ref[1] + (g[0] * e0 + g[1] * e1 + g[2] * e2 + g[3] * e3 + g[4] * e4 + g[5] * e5),
                     u_ref[2] + (h[0] * e0 + h[1] * e1 + h[2] * e2 + h[3] * e3 + h[4] * e4 + h[5] * e5), limit)


def command(xhat: np.ndarray, x_ref: np.ndarray, u_ref: np.ndarray, F: np.ndarray, limit: float) -> np.ndarray:
    """u = sat(u_ref + F (X̂ − X_ref)): ``law`` on arrays."""
    return np.array(law(np.asarray(xhat, float).tolist(), np.asarray(x_ref, float).tolist(),
                        np.asarray(u_ref, float).tolist(), np.asarray(F, float).tolist(), limit))
