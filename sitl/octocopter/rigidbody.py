"""Rigid-body equations of motion, world NED / body FRD, integrated by RK4 on SO(3).

State x = (p, v, q, Ω): position and velocity in world NED (m, m/s), the unit quaternion q (w, x, y,
z) rotating body vectors into the world, body rates Ω (rad/s). Inertia is diagonal (the octocopter's
symmetry axes are its body axes). With rotor thrust f along −z_body and rotor torque τ:

    ṗ = v
    v̇ = g e3 − (f/m) R e3 − C_d v + f_ext/m      (C_d: the point-mass model's linear drag, 1/s)
    q̇ = ½ q ⊗ (0, Ω)
    J Ω̇ = τ + τ_ext − Ω × J Ω

Wind enters as the external force f_ext. After each RK4 step q is renormalised, which keeps R on
SO(3) to round-off; no Euler angles are ever part of the state.
"""

from __future__ import annotations

import math

import numpy as np
from numba.extending import register_jitable as jitable

GRAVITY = 9.81  # m/s², the value the problem's numbers use (0.25 kg × 9.81 = 2.45 N)


@jitable
def derivative(s, f, tau, fext, m, J, cd):
    """ẋ for state s (13 floats), thrust f (N), body torque τ (3), world force f_ext (3)."""
    px, py, pz, vx, vy, vz, qw, qx, qy, qz, wx, wy, wz = s
    Jx, Jy, Jz = J
    # Third column of R(q): the body z axis in the world.
    b3x = 2.0 * (qx * qz + qw * qy)
    b3y = 2.0 * (qy * qz - qw * qx)
    b3z = 1.0 - 2.0 * (qx * qx + qy * qy)
    k = f / m
    return (vx, vy, vz,
            -k * b3x - cd * vx + fext[0] / m,
            -k * b3y - cd * vy + fext[1] / m,
            GRAVITY - k * b3z - cd * vz + fext[2] / m,
            -0.5 * (qx * wx + qy * wy + qz * wz),
            0.5 * (qw * wx + qy * wz - qz * wy),
            0.5 * (qw * wy + qz * wx - qx * wz),
            0.5 * (qw * wz + qx * wy - qy * wx),
            (tau[0] - (Jz - Jy) * wy * wz) / Jx,
            (tau[1] - (Jx - Jz) * wz * wx) / Jy,
            (tau[2] - (Jy - Jx) * wx * wy) / Jz)


def rk4_step(s, h, wrench_at, fext, m, J, cd):
    """One RK4 step of length h; ``wrench_at(θ)`` gives (f, τ) at θ ∈ {0, ½, 1} of the step."""
    (f0, t0), (fm, tm), (f1, t1) = wrench_at(0), wrench_at(1), wrench_at(2)
    return list(rk4(tuple(s), h, f0, tuple(t0), fm, tuple(tm), f1, tuple(t1), tuple(fext), m, tuple(J), cd))


@jitable
def _axpy(s, h, k):
    """s + h k for 13-tuples."""
    return (s[0] + h * k[0], s[1] + h * k[1], s[2] + h * k[2], s[3] + h * k[3], s[4] + h * k[4],
            s[5] + h * k[5], s[6] + h * k[6], s[7] + h * k[7], s[8] + h * k[8], s[9] + h * k[9],
            s[10] + h * k[10], s[11] + h * k[11], s[12] + h * k[12])


@jitable
def _rk4_sum(a, h6, b1, b2, b3, b4, i):
    return a[i] + h6 * (b1[i] + 2.0 * (b2[i] + b3[i]) + b4[i])


@jitable
def rk4(s, h, f0, t0, fm, tm, f1, t1, fext, m, J, cd):
    """RK4 step of the 13-tuple s with the wrench (f, τ) given at θ = 0, ½, 1; q renormalised."""
    k1 = derivative(s, f0, t0, fext, m, J, cd)
    k2 = derivative(_axpy(s, 0.5 * h, k1), fm, tm, fext, m, J, cd)
    k3 = derivative(_axpy(s, 0.5 * h, k2), fm, tm, fext, m, J, cd)
    k4 = derivative(_axpy(s, h, k3), f1, t1, fext, m, J, cd)
    h6 = h / 6.0
    qw, qx = _rk4_sum(s, h6, k1, k2, k3, k4, 6), _rk4_sum(s, h6, k1, k2, k3, k4, 7)
    qy, qz = _rk4_sum(s, h6, k1, k2, k3, k4, 8), _rk4_sum(s, h6, k1, k2, k3, k4, 9)
    n = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)  # not x ** 2: libm pow may differ from x·x in the last bit
    return (_rk4_sum(s, h6, k1, k2, k3, k4, 0), _rk4_sum(s, h6, k1, k2, k3, k4, 1),
            _rk4_sum(s, h6, k1, k2, k3, k4, 2), _rk4_sum(s, h6, k1, k2, k3, k4, 3),
            _rk4_sum(s, h6, k1, k2, k3, k4, 4), _rk4_sum(s, h6, k1, k2, k3, k4, 5),
            qw / n, qx / n, qy / n, qz / n,
            _rk4_sum(s, h6, k1, k2, k3, k4, 10), _rk4_sum(s, h6, k1, k2, k3, k4, 11),
            _rk4_sum(s, h6, k1, k2, k3, k4, 12))


def initial_state(p=(0.0, 0.0, 0.0), v=(0.0, 0.0, 0.0), q=(1.0, 0.0, 0.0, 0.0), w=(0.0, 0.0, 0.0)) -> list:
    return [float(x) for x in (*p, *v, *q, *w)]


def angular_momentum_world(s, J) -> np.ndarray:
    """R J Ω: conserved by torque-free motion."""
    from sitl.octocopter.so3 import quat_to_rot, mul
    R = quat_to_rot(s[6:10])
    return np.array(mul(R, (J[0] * s[10], J[1] * s[11], J[2] * s[12])))


def rotational_energy(s, J) -> float:
    return 0.5 * (J[0] * s[10] ** 2 + J[1] * s[11] ** 2 + J[2] * s[12] ** 2)
