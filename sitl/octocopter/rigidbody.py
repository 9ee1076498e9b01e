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

GRAVITY = 9.81  # m/s², the value the problem's numbers use (0.25 kg × 9.81 = 2.45 N)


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
    f0, t0 = wrench_at(0)
    fm, tm = wrench_at(1)
    f1, t1 = wrench_at(2)
    k1 = derivative(s, f0, t0, fext, m, J, cd)
    k2 = derivative([a + 0.5 * h * b for a, b in zip(s, k1)], fm, tm, fext, m, J, cd)
    k3 = derivative([a + 0.5 * h * b for a, b in zip(s, k2)], fm, tm, fext, m, J, cd)
    k4 = derivative([a + h * b for a, b in zip(s, k3)], f1, t1, fext, m, J, cd)
    h6 = h / 6.0
    out = [a + h6 * (b1 + 2.0 * (b2 + b3) + b4) for a, b1, b2, b3, b4 in zip(s, k1, k2, k3, k4)]
    n = math.sqrt(out[6] ** 2 + out[7] ** 2 + out[8] ** 2 + out[9] ** 2)
    out[6] /= n
    out[7] /= n
    out[8] /= n
    out[9] /= n
    return out


def initial_state(p=(0.0, 0.0, 0.0), v=(0.0, 0.0, 0.0), q=(1.0, 0.0, 0.0, 0.0), w=(0.0, 0.0, 0.0)) -> list:
    return [float(x) for x in (*p, *v, *q, *w)]


def angular_momentum_world(s, J) -> np.ndarray:
    """R J Ω: conserved by torque-free motion."""
    from sitl.octocopter.so3 import quat_to_rot, mul
    R = quat_to_rot(s[6:10])
    return np.array(mul(R, (J[0] * s[10], J[1] * s[11], J[2] * s[12])))


def rotational_energy(s, J) -> float:
    return 0.5 * (J[0] * s[10] ** 2 + J[1] * s[11] ** 2 + J[2] * s[12] ** 2)
