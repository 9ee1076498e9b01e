"""Roll–pitch–yaw (ZYX) kinematics for the two RPY-based laws: η = (φ, θ, ψ), Ω = Q(η) η̇.

    Q = [[1, 0, −sθ], [0, cφ, sφ cθ], [0, −sφ, cφ cθ]],  det Q = cθ

Q is singular at θ = ±90°, which is why both RPY laws fail there and the geometric one does not.
"""

from __future__ import annotations

import math

from numba.extending import register_jitable as jitable

from sitl.octocopter.so3 import wrap_angle


@jitable
def euler(R):
    """η of a body→world row-major rotation."""
    return (math.atan2(R[7], R[8]), -math.asin(max(-1.0, min(1.0, R[6]))), math.atan2(R[3], R[0]))


@jitable
def q_mul(eta, x):
    """Q(η) x."""
    sf, cf = math.sin(eta[0]), math.cos(eta[0])
    st, ct = math.sin(eta[1]), math.cos(eta[1])
    return (x[0] - st * x[2], cf * x[1] + sf * ct * x[2], -sf * x[1] + cf * ct * x[2])


@jitable
def q_inv_mul(eta, w):
    """Q(η)⁻¹ w (blows up as cos θ → 0)."""
    sf, cf = math.sin(eta[0]), math.cos(eta[0])
    ct, tt = math.cos(eta[1]), math.tan(eta[1])
    return (w[0] + sf * tt * w[1] + cf * tt * w[2], cf * w[1] - sf * w[2], (sf * w[1] + cf * w[2]) / ct)


@jitable
def q_inv_t_mul(eta, x):
    """Q(η)⁻ᵀ x."""
    sf, cf = math.sin(eta[0]), math.cos(eta[0])
    ct, tt = math.cos(eta[1]), math.tan(eta[1])
    return (x[0], sf * tt * x[0] + cf * x[1] + sf / ct * x[2], cf * tt * x[0] - sf * x[1] + cf / ct * x[2])


@jitable
def qdot_mul(eta, deta, x):
    """Q̇(η, η̇) x."""
    sf, cf = math.sin(eta[0]), math.cos(eta[0])
    st, ct = math.sin(eta[1]), math.cos(eta[1])
    df, dt = deta[0], deta[1]
    return (-ct * dt * x[2],
            -sf * df * x[1] + (cf * ct * df - sf * st * dt) * x[2],
            -cf * df * x[1] + (-sf * ct * df - cf * st * dt) * x[2])


@jitable
def desired_rates(Rd, Wd, dWd):
    """η_d, η̇_d, η̈_d from the desired attitude and its body rate and angular acceleration."""
    ed = euler(Rd)
    ded = q_inv_mul(ed, Wd)
    qd = qdot_mul(ed, ded, ded)
    dded = q_inv_mul(ed, (dWd[0] - qd[0], dWd[1] - qd[1], dWd[2] - qd[2]))
    return ed, ded, dded


@jitable
def angle_error(a, b):
    """a − b with the yaw component wrapped to (−π, π]."""
    return (a[0] - b[0], a[1] - b[1], wrap_angle(a[2] - b[2]))


@jitable
def rotation(eta):
    """R = Rz(ψ) Ry(θ) Rx(φ), row-major."""
    sf, cf = math.sin(eta[0]), math.cos(eta[0])
    st, ct = math.sin(eta[1]), math.cos(eta[1])
    sp, cp = math.sin(eta[2]), math.cos(eta[2])
    return (cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf,
            sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf,
            -st, ct * sf, ct * cf)
