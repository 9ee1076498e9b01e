"""Plain-float 3-vector, rotation-matrix and quaternion helpers for the 1 kHz loop.

Small numpy arrays cost about a microsecond per operation; the inner loop needs a few hundred of
them per millisecond of sim time, so its maths runs on tuples of floats. Every tuple helper is also
compiled into the onboard loop (:mod:`sitl.octocopter.loop`): ``jitable`` leaves it a plain Python
function when called from Python and lets numba inline it into compiled code. Rotation matrices are
9-tuples in row-major order; quaternions are (w, x, y, z), Hamilton convention, rotating body vectors
into the world frame. The numpy-facing helpers at the end convert for tests and plots.
"""

from __future__ import annotations

import math

import numpy as np
from numba.extending import register_jitable as jitable

TWO_PI = 2.0 * math.pi


@jitable
def add(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


@jitable
def sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


@jitable
def scale(k, a):
    return (k * a[0], k * a[1], k * a[2])


@jitable
def dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@jitable
def cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@jitable
def norm(a):
    return math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


@jitable
def mul(R, a):
    """R a."""
    return (R[0] * a[0] + R[1] * a[1] + R[2] * a[2],
            R[3] * a[0] + R[4] * a[1] + R[5] * a[2],
            R[6] * a[0] + R[7] * a[1] + R[8] * a[2])


@jitable
def tmul(R, a):
    """Rᵀ a."""
    return (R[0] * a[0] + R[3] * a[1] + R[6] * a[2],
            R[1] * a[0] + R[4] * a[1] + R[7] * a[2],
            R[2] * a[0] + R[5] * a[1] + R[8] * a[2])


@jitable
def tmatmul(A, B):
    """Aᵀ B for row-major 9-tuples."""
    a0, a1, a2, a3, a4, a5, a6, a7, a8 = A
    b0, b1, b2, b3, b4, b5, b6, b7, b8 = B
    return (a0 * b0 + a3 * b3 + a6 * b6, a0 * b1 + a3 * b4 + a6 * b7, a0 * b2 + a3 * b5 + a6 * b8,
            a1 * b0 + a4 * b3 + a7 * b6, a1 * b1 + a4 * b4 + a7 * b7, a1 * b2 + a4 * b5 + a7 * b8,
            a2 * b0 + a5 * b3 + a8 * b6, a2 * b1 + a5 * b4 + a8 * b7, a2 * b2 + a5 * b5 + a8 * b8)


@jitable
def from_columns(c1, c2, c3):
    return (c1[0], c2[0], c3[0], c1[1], c2[1], c3[1], c1[2], c2[2], c3[2])


@jitable
def vee_skew(M):
    """(½(M − Mᵀ))^∨ of a row-major 3×3."""
    return (0.5 * (M[7] - M[5]), 0.5 * (M[2] - M[6]), 0.5 * (M[3] - M[1]))


@jitable
def quat_to_rot(q):
    w, x, y, z = q
    return (1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y))


@jitable
def quat_from_yaw(psi):
    return (math.cos(0.5 * psi), 0.0, 0.0, math.sin(0.5 * psi))


@jitable
def normalized(a):
    """(a/|a|, |a|)."""
    n = norm(a)
    return (a[0] / n, a[1] / n, a[2] / n), n


@jitable
def unit_derivatives(u, du, ddu):
    """b = u/|u| and its first two time derivatives from those of u."""
    n = norm(u)
    b = (u[0] / n, u[1] / n, u[2] / n)
    dn = dot(b, du)
    db = ((du[0] - dn * b[0]) / n, (du[1] - dn * b[1]) / n, (du[2] - dn * b[2]) / n)
    ddn = dot(db, du) + dot(b, ddu)
    ddb = ((ddu[0] - ddn * b[0] - 2 * dn * db[0]) / n,
           (ddu[1] - ddn * b[1] - 2 * dn * db[1]) / n,
           (ddu[2] - ddn * b[2] - 2 * dn * db[2]) / n)
    return b, db, ddb


@jitable
def wrap_angle(x):
    """math.remainder(x, 2π), which numba lacks: x − 2πn with n the nearest integer to x/2π (ties
    to even), in (−π, π]. For |x| < 5π the result is exact like math.remainder's: 2πn is exact for
    |n| ≤ 2 and the subtraction is exact by Sterbenz's lemma."""
    return x - round(x / TWO_PI) * TWO_PI


# ---- numpy-facing ---------------------------------------------------------------------------------


def hat(w) -> np.ndarray:
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def vee(M) -> np.ndarray:
    return np.array([M[2, 1], M[0, 2], M[1, 0]])


def as_matrix(R9) -> np.ndarray:
    return np.array(R9, dtype=float).reshape(3, 3)


def attitude_error(R, Rd) -> float:
    """Geodesic angle between two rotations, rad (the attitude error of the docs and tests)."""
    c = (np.trace(np.asarray(Rd).T @ np.asarray(R)) - 1.0) / 2.0
    return float(math.acos(max(-1.0, min(1.0, c))))


def euler_zyx(R) -> np.ndarray:
    """Roll, pitch, yaw (ZYX) of a body→world rotation — for plots only, never for state."""
    R = np.asarray(R)
    return np.array([math.atan2(R[2, 1], R[2, 2]), -math.asin(max(-1.0, min(1.0, R[2, 0]))),
                     math.atan2(R[1, 0], R[0, 0])])
