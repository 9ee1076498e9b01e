"""The part all three controllers share: the wanted thrust vector and the desired attitude.

F is the force the rotors should produce, world NED; the thrust acts along −b3, so b3_d = −F/|F|.
Its first two time derivatives give the desired body rate Ω_d and angular acceleration Ω̇_d
analytically (Lee, Leok, McClamroch 2010, section IV): nothing is differentiated numerically here.

* Acceleration mode (the guidance's setpoint a, already smooth, see :mod:`.setpoint`):
  F = m (a − g e3) − f̂, Ḟ = m ȧ, F̈ = m ä. No drag compensation: the guidance law plans with the
  point-mass model v̇ = u − C_d v, so the drag is the vehicle's to feel, not to cancel.
* Position mode (p_d and its derivatives up to snap): a_des = a_d − k_p e_p − k_v e_v + C_d v,
  F = m (a_des − g e3); Ḟ and F̈ use the vehicle's model acceleration g e3 − (f/m) b3 − C_d v and its
  derivative, so they need the current attitude and body rate (Lee et al. do the same).
"""

from __future__ import annotations

import math

from numba.extending import register_jitable as jitable

from sitl.octocopter.rigidbody import GRAVITY
from sitl.octocopter.so3 import add, cross, dot, from_columns, scale, sub, unit_derivatives


MIN_LIFT = 0.1  # × m g: the least upward thrust asked for, so b3_d = −F/|F| always exists


@jitable
def _keep_lift(m, F, dF, ddF):
    """Hold the upward (−z) component of F at ≥ MIN_LIFT·m g. A command at or beyond free fall
    (possible only if a scenario's accel_limit ≥ g) would otherwise leave no thrust direction."""
    floor = -MIN_LIFT * m * GRAVITY
    if F[2] <= floor:
        return F, dF, ddF
    return (F[0], F[1], floor), (dF[0], dF[1], 0.0), (ddF[0], ddF[1], 0.0)


@jitable
def thrust_accel(m, a, da, dda, fhat=(0.0, 0.0, 0.0)):
    F = (m * a[0] - fhat[0], m * a[1] - fhat[1], m * (a[2] - GRAVITY) - fhat[2])
    return _keep_lift(m, F, scale(m, da), scale(m, dda))


@jitable
def thrust_position(m, cd, kp, kv, p, v, R, W, ref):
    """(F, Ḟ, F̈) for a position reference ref = (p_d, v_d, a_d, j_d, s_d) (NED, each 3)."""
    pd, vd, ad, jd, sd = ref
    ep, ev = sub(p, pd), sub(v, vd)
    F = (m * (ad[0] - kp[0] * ep[0] - kv[0] * ev[0] + cd * v[0]),
         m * (ad[1] - kp[1] * ep[1] - kv[1] * ev[1] + cd * v[1]),
         m * (ad[2] - kp[2] * ep[2] - kv[2] * ev[2] + cd * v[2]) - m * GRAVITY)
    b1, b2, b3 = (R[0], R[3], R[6]), (R[1], R[4], R[7]), (R[2], R[5], R[8])
    f = -dot(F, b3)
    acc = (0.0 - f / m * b3[0] - cd * v[0], 0.0 - f / m * b3[1] - cd * v[1], GRAVITY - f / m * b3[2] - cd * v[2])
    eacc = sub(acc, ad)
    dF = (m * (jd[0] - kp[0] * ev[0] - kv[0] * eacc[0] + cd * acc[0]),
          m * (jd[1] - kp[1] * ev[1] - kv[1] * eacc[1] + cd * acc[1]),
          m * (jd[2] - kp[2] * ev[2] - kv[2] * eacc[2] + cd * acc[2]))
    db3 = sub(scale(W[1], b1), scale(W[0], b2))  # R Ω̂ e3
    df = -dot(dF, b3) - dot(F, db3)
    jerk = (-(df * b3[0] + f * db3[0]) / m - cd * acc[0], -(df * b3[1] + f * db3[1]) / m - cd * acc[1],
            -(df * b3[2] + f * db3[2]) / m - cd * acc[2])
    ddF = (m * (sd[0] - kp[0] * eacc[0] - kv[0] * (jerk[0] - jd[0]) + cd * jerk[0]),
           m * (sd[1] - kp[1] * eacc[1] - kv[1] * (jerk[1] - jd[1]) + cd * jerk[1]),
           m * (sd[2] - kp[2] * eacc[2] - kv[2] * (jerk[2] - jd[2]) + cd * jerk[2]))
    return _keep_lift(m, F, dF, ddF)


@jitable
def desired_attitude(F, dF, ddF, psi, dpsi, ddpsi):
    """R_d (row-major 9-tuple), Ω_d and Ω̇_d (body, 3-tuples) from the thrust vector and the yaw.

    b3 = −F/|F|, b1c = (cos ψ, sin ψ, 0), b2 = b3 × b1c / |b3 × b1c|, b1 = b2 × b3; then
    Ω̂_d = R_dᵀ Ṙ_d and Ω̇_d from R_dᵀ R̈_d. Singular only when the thrust is zero or horizontal along
    the heading (b3 ∥ b1c).
    """
    b3, db3, ddb3 = unit_derivatives(scale(-1.0, F), scale(-1.0, dF), scale(-1.0, ddF))
    c, s = math.cos(psi), math.sin(psi)
    b1c = (c, s, 0.0)
    t = (-s, c, 0.0)
    db1c = scale(dpsi, t)
    ddb1c = sub(scale(ddpsi, t), scale(dpsi * dpsi, b1c))
    u = cross(b3, b1c)
    du = add(cross(db3, b1c), cross(b3, db1c))
    ddu = add(add(cross(ddb3, b1c), scale(2.0, cross(db3, db1c))), cross(b3, ddb1c))
    b2, db2, ddb2 = unit_derivatives(u, du, ddu)
    b1 = cross(b2, b3)
    db1 = add(cross(db2, b3), cross(b2, db3))
    ddb1 = add(add(cross(ddb2, b3), scale(2.0, cross(db2, db3))), cross(b2, ddb3))
    Rd = from_columns(b1, b2, b3)
    Wd = (dot(b3, db2), dot(b1, db3), dot(b2, db1))
    dWd = (dot(db3, db2) + dot(b3, ddb2), dot(db1, db3) + dot(b1, ddb3), dot(db2, db1) + dot(b2, ddb1))
    return Rd, Wd, dWd
